"""Reading the YAML files casretarget is configured with (problems, robots, joint maps)."""

from __future__ import annotations

from pathlib import Path

import yaml

from casretarget.base.errors import ConfigError


def _yaml_message(p: Path, e: yaml.YAMLError) -> str:
    """``<file>:<line>:<column>: invalid YAML: <problem>`` on one line."""
    mark = getattr(e, "problem_mark", None) or getattr(e, "context_mark", None)
    where = f"{p}:{mark.line + 1}:{mark.column + 1}" if mark is not None else str(p)
    problem = getattr(e, "problem", None) or getattr(e, "context", None) or str(e)
    context = getattr(e, "context", None)
    text = f"{context}: {problem}" if context and context != problem else str(problem)
    return f"{where}: invalid YAML: {' '.join(text.split())}"


def read_yaml(path: str | Path, what: str):
    """Parse a YAML file, with one-line errors that name the file (and line).

    Args:
        path: The file.
        what: What it is, for the message (e.g. ``"problem file"``).

    Raises:
        ConfigError: The file does not exist, cannot be read, is not UTF-8 text or is not
            valid YAML.
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{what} {p} does not exist")
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(f"{p}: not a UTF-8 text file (byte {e.start})") from None
    except OSError as e:
        raise ConfigError(f"{p}: cannot read {what}: {e.strerror or e}") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ConfigError(_yaml_message(p, e)) from None
    except (RecursionError, ValueError, TypeError, OverflowError) as e:
        # PyYAML's constructors can raise these for pathological input (deep nesting,
        # impossible timestamps such as 2001-13-01).
        raise ConfigError(f"{p}: invalid YAML: {type(e).__name__}: {e}") from None
