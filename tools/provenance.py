"""Provenance stamps for benchmark outputs: which code, command, date and machine made a file.

Every tool in ``tools/`` calls :func:`stamp` for each file it writes; the stamp is a sidecar
``<file>.meta.json`` next to it::

    {"file": "solvers.csv", "commit": "<40 hex>", "dirty": false,
     "command": "python tools/bench_solvers.py --quick", "date_utc": "2026-12-16T18:02:11Z",
     "machine": {"nproc": 2, "cpu_count": 2, "platform": "...", "python": "3.11.2"},
     "packages": {"casadi": "3.7.2", ...}, "sha256": "<of the file>", "stale": null}

``dirty`` is true when tracked files under ``casretarget/``, ``tools/`` or ``problems/``
differ from the commit (the numbers then come from uncommitted code). ``sha256`` ties the
stamp to the file's bytes: a file edited or regenerated without its stamp no longer matches
(:func:`check`). Tools that only print (``bench_kinematics`` ...) print :func:`header` first.

Files made before the stamps existed are marked with ``python tools/provenance.py stale FILE
--reason ...`` (commit = the last commit that changed the file, ``stale`` = the reason), so a
reader knows not to trust them until they are regenerated.

Usage::

    python tools/provenance.py check results/bench/*.csv     # stamp present and matching?
    python tools/provenance.py stale results/bench/scaling.csv --reason "predates ..." \\
        --command "python tools/bench_solvers.py"
"""

from __future__ import annotations

import argparse
import datetime as dt
import hashlib
import importlib.metadata
import json
import os
import platform
import shlex
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SUFFIX = ".meta.json"
PACKAGES = ("casretarget", "casadi", "pin", "mujoco", "numpy", "scipy", "mink", "rerun-sdk")
CODE_DIRS = ("casretarget", "tools", "problems")


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(
            ["git", "-C", str(ROOT), *args], capture_output=True, text=True, timeout=30
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def commit() -> str:
    """The checked-out commit (40 hex digits) or ``"unknown"`` outside a git checkout."""
    return _git("rev-parse", "HEAD") or "unknown"


def dirty() -> bool | None:
    """Whether tracked code differs from :func:`commit` (``None`` if git is unavailable)."""
    out = _git("status", "--porcelain", "--untracked-files=no", "--", *CODE_DIRS)
    return None if out is None else bool(out)


def command(tool: str | Path, argv: list[str] | None) -> str:
    """The exact command line: ``python <tool relative to the repo> <argv>``.

    Args:
        tool: The tool's file (``__file__``).
        argv: Its arguments (``sys.argv[1:]`` when ``None``).
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    tool = Path(tool).resolve()
    rel = tool.relative_to(ROOT) if tool.is_relative_to(ROOT) else tool
    return shlex.join(["python", rel.as_posix(), *map(str, argv)])


def machine() -> dict:
    """Cores usable by this process (``nproc``), all cores, platform, Python version."""
    nproc = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {
        "nproc": nproc,
        "cpu_count": os.cpu_count(),
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "python": platform.python_version(),
    }


def packages() -> dict:
    """Installed versions of the packages that decide the numbers."""
    out: dict[str, str | None] = {}
    for name in PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    return out


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def sidecar(path: str | Path) -> Path:
    """The stamp file of ``path``: ``<path>.meta.json``."""
    path = Path(path)
    return path.with_name(path.name + SUFFIX)


def _write(path: Path, meta: dict) -> Path:
    side = sidecar(path)
    tmp = side.with_name(f".{side.name}.tmp")
    tmp.write_text(json.dumps(meta, indent=2) + "\n")
    tmp.replace(side)
    return side


def record(tool: str | Path, argv: list[str] | None = None, **extra) -> dict:
    """The stamp content for a tool run (without the file's name and digest)."""
    return {
        "commit": commit(),
        "dirty": dirty(),
        "command": command(tool, argv),
        "date_utc": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "machine": machine(),
        "packages": packages(),
        "stale": None,
        **extra,
    }


def stamp(path: str | Path, tool: str | Path, argv: list[str] | None = None, **extra) -> Path:
    """Write ``<path>.meta.json`` for a file a tool just wrote.

    Args:
        path: The output file (must exist).
        tool: The tool's ``__file__``.
        argv: The tool's arguments (default ``sys.argv[1:]``).
        **extra: More JSON-serialisable entries (e.g. caps and options used).

    Returns:
        The sidecar's path.
    """
    path = Path(path)
    meta = {"file": path.name, **record(tool, argv, **extra), "sha256": sha256(path)}
    return _write(path, meta)


def header(tool: str | Path, argv: list[str] | None = None) -> str:
    """One comment line with the stamp, for tools whose output is printed."""
    r = record(tool, argv)
    return (
        f"# provenance: commit {r['commit'][:12]}{' (dirty)' if r['dirty'] else ''}, "
        f"command {r['command']!r}, {r['date_utc']}, nproc {r['machine']['nproc']}"
    )


def mark_stale(path: str | Path, reason: str, cmd: str) -> Path:
    """Stamp a file made before the stamps existed: last commit that changed it, ``stale``."""
    path = Path(path).resolve()
    rel = path.relative_to(ROOT).as_posix() if path.is_relative_to(ROOT) else str(path)
    made = _git("log", "-1", "--format=%H %cI", "--", rel) or "unknown unknown"
    sha, date = made.split(" ", 1)
    meta = {
        "file": path.name,
        "commit": sha,
        "dirty": None,
        "command": cmd,
        "date_utc": date,
        "machine": None,
        "packages": None,
        "stale": reason,
        "sha256": sha256(path),
    }
    return _write(path, meta)


def check(path: str | Path) -> str | None:
    """Why the stamp of ``path`` is missing or does not match (``None``: fine)."""
    side = sidecar(path)
    if not side.is_file():
        return f"{path}: no {side.name}"
    meta = json.loads(side.read_text())
    for key in ("commit", "command", "date_utc", "sha256"):
        if not meta.get(key):
            return f"{side}: no {key!r}"
    if meta["sha256"] != sha256(Path(path)):
        return f"{path}: changed since it was stamped"
    if meta.get("stale"):
        return f"{path}: stale: {meta['stale']}"
    return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("check", help="report files whose stamp is missing, stale or outdated")
    c.add_argument("files", nargs="+", type=Path)
    s = sub.add_parser("stale", help="stamp files made before the stamps existed as stale")
    s.add_argument("files", nargs="+", type=Path)
    s.add_argument("--reason", required=True)
    s.add_argument("--command", required=True, help="the command that made the file")
    a = ap.parse_args(argv)
    if a.cmd == "stale":
        for f in a.files:
            print(f"stamped {mark_stale(f, a.reason, a.command)}")
        return 0
    problems = [p for f in a.files if not f.name.endswith(SUFFIX) if (p := check(f))]
    print("\n".join(problems) if problems else f"{len(a.files)} files stamped and current")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
