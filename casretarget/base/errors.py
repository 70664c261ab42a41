"""One exception tree for everything casretarget raises on purpose.

Every error a user can cause (bad file, bad field, unknown joint, infeasible problem) is a
:class:`CasretargetError`; the CLI prints its one-line message and exits with status 2
instead of a traceback (``--debug`` shows the traceback). Recoverable problems in the input
(a column with no samples, a header that contradicts the data) are a
:class:`CasretargetWarning` issued with :func:`warnings.warn` and recorded in the report.
"""

from __future__ import annotations

from collections.abc import Iterable


class CasretargetError(Exception):
    """Base class of every error casretarget raises on purpose."""


class ConfigError(CasretargetError):
    """A problem file, robot config or joint map is malformed (names the file and field)."""


class DataError(CasretargetError):
    """A motion file cannot be read (names the file and line)."""


class RobotError(CasretargetError):
    """A robot model cannot be built or a joint/frame name is unknown."""


class SolverError(CasretargetError):
    """A solver cannot be set up or failed in a way the user must know about."""


class InfeasibleError(SolverError):
    """The constraints cannot be met within their tolerances (names which and where)."""


class CasretargetWarning(UserWarning):
    """Base class of the warnings casretarget issues (input it could recover from)."""


class DataWarning(CasretargetWarning):
    """A motion file has a recoverable problem (samples masked, header inconsistent)."""


def unknown_name(kind: str, name: str, valid: Iterable[str], where: str = "") -> str:
    """Format an 'unknown name' message that lists the valid choices.

    Args:
        kind: What the name is, e.g. ``"joint"``.
        name: The name that was given.
        valid: The names that would have been accepted.
        where: Optional context, e.g. the file and field.

    Returns:
        A one-line message such as ``unknown joint 'x' (valid: a, b, c)``.
    """
    valid = sorted(valid)
    shown = ", ".join(valid[:60]) + (" ..." if len(valid) > 60 else "")
    prefix = f"{where}: " if where else ""
    return f"{prefix}unknown {kind} {name!r} (valid: {shown})"
