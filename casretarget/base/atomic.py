"""Atomic outputs: a file or a whole result folder is replaced completely or not at all.

A result folder is built in a temporary sibling folder (``.<name>.<random>.tmp``) and only
renamed to its final name when everything in it has been written; a run that fails or is
interrupted before that removes the temporary folder and leaves the previous result as it
was. The swap is two renames (old folder aside, new folder in place, then the old one is
deleted); if the process is killed between the two, the previous result survives as
``.<name>.<random>.old`` next to it.

The folder is replaced as a whole: files a previous run left that this run does not write
disappear (they would describe another run). To avoid deleting anything else, an existing
non-empty folder is only replaced if it holds the marker file (``report.json`` for runs).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import uuid
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from casretarget.base.errors import ConfigError

RUN_MARKER = "report.json"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder + rename.

    Readers see either the old or the new content, never a partial file.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        tmp.write_text(text)
        tmp.replace(path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def check_replaceable(target: str | Path, marker: str = RUN_MARKER) -> None:
    """Check that :func:`replace_dir` may replace ``target`` (call before long work).

    Args:
        target: The result folder.
        marker: File that identifies a folder this program wrote.

    Raises:
        ConfigError: ``target`` is a file, or a non-empty folder without ``marker``.
    """
    target = Path(os.path.abspath(target))
    if not target.exists():
        return
    if not target.is_dir():
        raise ConfigError(f"output {target} exists and is not a folder")
    if (target / marker).is_file():
        return
    if any(target.iterdir()):
        raise ConfigError(
            f"output {target} is a non-empty folder without {marker}, so not a casretarget "
            "result: refusing to replace it; choose a new or empty output folder"
        )


def _swap(new: Path, target: Path) -> None:
    if not target.exists():
        os.rename(new, target)
        return
    old = target.with_name(f".{target.name}.{uuid.uuid4().hex[:8]}.old")
    os.rename(target, old)
    try:
        os.rename(new, target)
    except BaseException:
        os.rename(old, target)  # put the previous result back
        raise
    shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def replace_dir(target: str | Path, marker: str = RUN_MARKER) -> Iterator[Path]:
    """Build a folder in a temporary sibling; on success it replaces ``target``.

    Usage::

        with replace_dir(out) as tmp:
            write_everything(tmp)
        # out now holds exactly what was written to tmp; on an exception out is untouched

    Args:
        target: The final folder.
        marker: See :func:`check_replaceable`.

    Yields:
        The temporary folder to write into.

    Raises:
        ConfigError: ``target`` may not be replaced (:func:`check_replaceable`).
    """
    target = Path(os.path.abspath(target))  # also for "." (the name is needed)
    check_replaceable(target, marker)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
    try:
        os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes it private; results are not
        yield tmp
        _swap(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def tidy_after_kill(target: str | Path) -> None:
    """Tidy up after a process killed inside :func:`replace_dir` (a pool worker stopped by
    Ctrl-C): remove the temporary siblings of ``target``, and put a previous result back if
    the kill fell between the two renames of the swap (it is then the only ``.<name>.*.old``).
    """
    d = Path(os.path.abspath(target))
    if not d.parent.is_dir():
        return
    for tmp in d.parent.glob(f".{d.name}.*.tmp"):
        shutil.rmtree(tmp, ignore_errors=True)
    old = sorted(d.parent.glob(f".{d.name}.*.old"))
    if not d.exists() and len(old) == 1:
        os.rename(old[0], d)


def jsonable(x):
    """``x`` with numpy scalars/arrays turned into plain Python for :func:`json.dumps`.

    Non-finite floats become ``None`` (JSON has no NaN).
    """
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if not np.isfinite(x) else float(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    return x
