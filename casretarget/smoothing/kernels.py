"""casretarget's own small C kernels: compiled once with the machine's C compiler, kept in the
compiled-block cache under a digest of their source and flags, loaded with ``ctypes``.

* ``frontal_kernel.c``: the frontal Cholesky's numeric loops
  (:mod:`casretarget.smoothing.frontal`);
* ``map_kernel.c``: a compiled per-sample block evaluated over the samples, on two threads
  (:class:`casretarget.smoothing.derivatives.CompiledMap`).

No compiler, a failed compile or ``$CASRETARGET_NO_KERNEL``: :func:`load` returns None and
the callers run the same operations from Python / CasADi.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import tempfile
from pathlib import Path

__all__ = ["load"]

FLAGS = ("-O2", "-fPIC", "-shared", "-pthread")
_LOADED: dict[str, ctypes.CDLL | None] = {}


def _build(source: Path) -> Path | None:
    """The compiled library of ``source`` (built once; None when it cannot be)."""
    from casretarget.smoothing.derivatives import cache_dir, compiler

    cc = compiler()
    if cc is None or os.environ.get("CASRETARGET_NO_KERNEL"):
        return None
    key = hashlib.sha1(source.read_bytes() + " ".join(FLAGS).encode()).hexdigest()[:20]
    d = cache_dir()
    so = d / f"{source.stem}_{key}.so"
    if so.exists():
        return so
    try:
        d.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=d) as tmp:
            out = os.path.join(tmp, "lib.so")
            subprocess.run([cc, *FLAGS, str(source), "-o", out], check=True, capture_output=True)
            os.replace(out, so)  # atomic: a concurrent run sees all of it or nothing
    except (OSError, subprocess.CalledProcessError):
        return None
    return so


def load(name: str) -> ctypes.CDLL | None:
    """The kernel ``name`` (a C file of this package) as a ``ctypes`` library, once per
    process; None without a compiler, when compiling failed or with
    ``$CASRETARGET_NO_KERNEL`` set."""
    if name not in _LOADED:
        so = _build(Path(__file__).with_name(name))
        try:
            _LOADED[name] = ctypes.CDLL(str(so)) if so is not None else None
        except OSError:
            _LOADED[name] = None
    return _LOADED[name]


def forget() -> None:
    """Drop the loaded kernels (tests: as a new process would see them)."""
    _LOADED.clear()
