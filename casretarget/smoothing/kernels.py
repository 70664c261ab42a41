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

__all__ = ["build_library", "cache_dir", "compiler", "load"]

FLAGS = ("-O2", "-fPIC", "-shared", "-pthread")
_LOADED: dict[str, ctypes.CDLL | None] = {}


def compiler() -> str | None:
    """The C compiler used for compiled blocks and kernels (``$CC``, else gcc or cc on the
    PATH)."""
    import shutil

    for name in (os.environ.get("CC"), "gcc", "cc"):
        if name and shutil.which(name):
            return name
    return None


def cache_dir() -> Path:
    """Where compiled code is kept: ``$CASRETARGET_CACHE`` or ``~/.cache/casretarget``."""
    root = os.environ.get("CASRETARGET_CACHE") or Path.home() / ".cache" / "casretarget"
    return Path(root) / "compiled"


def build_library(so: Path, flags, write_source, libs=()) -> bool:
    """Compile a shared library into ``so`` unless it exists: ``write_source(tmp_dir)``
    writes the C file(s) into a temporary folder of the cache and returns the path to
    compile; replaced atomically (a concurrent run sees all of it or nothing). False when
    there is no compiler or compiling failed."""
    cc = compiler()
    if cc is None:
        return False
    if so.exists():
        return True
    try:
        so.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=so.parent) as tmp:
            out = os.path.join(tmp, "lib.so")
            src = write_source(tmp)
            subprocess.run([cc, *flags, str(src), "-o", out, *libs], check=True,
                           capture_output=True)  # fmt: skip
            os.replace(out, so)
    except (OSError, subprocess.CalledProcessError):
        return False
    return True


def _build(source: Path) -> Path | None:
    """The compiled library of the kernel ``source`` (built once; None when it cannot be)."""
    if os.environ.get("CASRETARGET_NO_KERNEL"):
        return None
    key = hashlib.sha1(source.read_bytes() + " ".join(FLAGS).encode()).hexdigest()[:20]
    so = cache_dir() / f"{source.stem}_{key}.so"
    return so if build_library(so, FLAGS, lambda tmp: source) else None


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
