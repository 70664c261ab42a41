"""Where the real motion-capture recordings live (never copied into the repository).

The recordings are shared between projects in ``../shared/data/mocap`` next to the repository
root (see ``SOURCES.md`` there). Code and tests find them through :func:`mocap_dir`.
"""

from __future__ import annotations

import os
from pathlib import Path

ENV_VAR = "CASRETARGET_MOCAP_DIR"
REPO_ROOT = Path(__file__).resolve().parents[2]


def candidate_mocap_dirs() -> list[Path]:
    """Folders searched by :func:`mocap_dir`, in order of priority.

    If ``CASRETARGET_MOCAP_DIR`` is set it is the only candidate (a wrong value is not
    silently replaced by another folder).
    """
    env = os.environ.get(ENV_VAR)
    if env:
        return [Path(env).expanduser()]
    return [
        REPO_ROOT.parent / "shared" / "data" / "mocap",
        Path.cwd().parent / "shared" / "data" / "mocap",
    ]


def mocap_dir() -> Path | None:
    """Folder of the real recordings, or ``None`` when it is absent.

    Order: the environment variable ``CASRETARGET_MOCAP_DIR`` (if set, it is the only
    candidate, so a wrong value is not silently replaced by another folder), then
    ``<repo root>/../shared/data/mocap`` (repo root = parent of the ``casretarget`` package
    folder), then ``<cwd>/../shared/data/mocap``.

    Returns:
        The folder [path], or ``None`` if no candidate is an existing directory.
    """
    for p in candidate_mocap_dirs():
        if p.is_dir():
            return p.resolve()
    return None


def resolve_input_path(spec: str, problem_path: Path | None = None) -> Path:
    """Path of a problem's input file.

    ``mocap:<rel>`` is ``<rel>`` inside :func:`mocap_dir`; any other relative path is
    relative to the problem file's folder.

    Args:
        spec: The ``input.file`` value.
        problem_path: The problem file, if any.

    Returns:
        The existing file [path].

    Raises:
        DataError: The recordings folder is absent (for ``mocap:``) or the file does not exist.
    """
    from casretarget.base.errors import DataError

    if spec.startswith("mocap:"):
        d = mocap_dir()
        if d is None:
            raise DataError(
                f"input {spec!r} needs the shared recordings folder ../shared/data/mocap "
                f"(or set {ENV_VAR}); it was not found"
            )
        p = d / spec.removeprefix("mocap:")
    else:
        p = Path(spec)
        if not p.is_absolute() and problem_path is not None:
            p = Path(problem_path).parent / p
    if not p.is_file():
        raise DataError(f"motion file {p} does not exist")
    return p
