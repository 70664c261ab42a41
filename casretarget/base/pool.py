"""A process pool for independent solves (``spawn``, one BLAS/OpenMP thread per worker).

Used by :mod:`casretarget.batch` (one problem per task) and by the FPCA pipeline (one input
motion per task). Why processes and not threads: a solve holds the GIL in Python between its
linear-algebra calls, and CasADi's thread maps were measured slower than a serial map
(``casretarget.smoothing.interior``). Why one thread per worker: two workers with two
OpenBLAS threads each on two cores spin and inflate the CPU time.
"""

from __future__ import annotations

import contextlib
import functools
import os
import signal
from collections.abc import Callable, Iterable
from typing import Any

__all__ = ["cpu_count", "in_pair", "one_blas_thread", "run_pool"]


def one_blas_thread(fn: Callable) -> Callable:
    """Run ``fn`` with numpy's BLAS limited to one thread (threadpoolctl), whatever the
    environment said when numpy was loaded (``casretarget/__init__.py``'s
    ``OMP_NUM_THREADS=1`` comes too late for a script that imports numpy first).

    Measured on the G1 squat's interior point, same process, alternating, another job on the
    second core: 4.62 / 5.32 s with OpenBLAS's two threads, 4.16 / 4.33 s with one (CPU
    3.16 / 3.64 -> 2.93 / 3.10 s); the fronts' ``trsm`` / ``syrk`` on 41..300-column
    panels are too small to split.
    """

    @functools.wraps(fn)
    def wrapped(*args: Any, **kwargs: Any) -> Any:
        controller = _blas_controller()
        if controller is None:  # pragma: no cover - a dependency; tolerated when absent
            return fn(*args, **kwargs)
        with controller.limit(limits=1, user_api="blas"):
            return fn(*args, **kwargs)

    return wrapped


_CONTROLLER: list = []


def _blas_controller():
    """threadpoolctl's controller of the loaded BLAS libraries, made once per process (and
    again when more libraries are loaded). Why: ``threadpool_limits`` scans every loaded
    library on each call, 26 ms per solve (237 paths resolved, G1 squat)."""
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:  # pragma: no cover - a dependency; tolerated when absent
        return None
    import sys

    n_modules = len(sys.modules)
    if not _CONTROLLER or _CONTROLLER[0] != n_modules:
        _CONTROLLER[:] = [n_modules, ThreadpoolController()]
    return _CONTROLLER[1]


def cpu_count() -> int:
    """CPUs this process may run on (the affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - macOS, Windows
        return os.cpu_count() or 1


_PAIR: list = []  # the one worker thread of in_pair, made on first use


def in_pair(first: Callable[[], Any], second: Callable[[], Any], parallel: bool) -> tuple:
    """``(first(), second())``: ``first`` on a worker thread while ``second`` runs here when
    ``parallel``, else one after the other.

    For numpy / scipy work that releases the GIL (large ufuncs, batched ``matmul``, sparse
    products): the interior point's halves of one iteration's per-sample work. Why a thread
    and not the process pool: the operands are the solver's own 10-50 MB buffers, which a
    process would have to copy every call.
    """
    if not parallel:
        return first(), second()
    if not _PAIR:
        from concurrent.futures import ThreadPoolExecutor

        _PAIR.append(ThreadPoolExecutor(1, thread_name_prefix="casretarget-pair"))
    fut = _PAIR[0].submit(first)
    try:
        b = second()
    finally:
        a = fut.result()  # waited for even when ``second`` raised: no work left running
    return a, b


def _init_worker() -> None:  # pragma: no cover - runs in worker processes
    """Worker set-up: one thread per solve; Ctrl-C is the parent's to handle (it kills the
    workers: a worker told to stop would let CasADi's Ipopt finish the solve as a failed
    one and write it, so none is told)."""
    os.environ["OMP_NUM_THREADS"] = "1"
    os.environ["CASRETARGET_THREADS"] = "1"  # the map kernel's second thread: not per worker
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_pool(
    fn: Callable[[Any], Any], tasks: Iterable[Any], jobs: int, on_result: Callable[[Any, Any], None]
) -> None:
    """Run ``fn(task)`` for every task in ``jobs`` spawned worker processes.

    Args:
        fn: A module-level (picklable) function.
        tasks: Its picklable arguments.
        jobs: Worker processes.
        on_result: Called in this process as ``on_result(task, result)`` in the order the
            tasks finish; an exception raised by ``fn`` is raised here, after the pool is
            stopped.

    Raises:
        Whatever ``fn`` or ``on_result`` raised, or KeyboardInterrupt: the queued tasks are
        cancelled and the running workers killed first (nothing more is written).
    """
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    # inherited by the spawned workers before any import (numpy reads them when it loads)
    os.environ["OMP_NUM_THREADS"] = "1"
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    ex = ProcessPoolExecutor(
        max_workers=jobs, mp_context=mp.get_context("spawn"), initializer=_init_worker
    )
    try:
        pending = {ex.submit(fn, t): t for t in tasks}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                on_result(pending.pop(f), f.result())
    except BaseException:
        stop_pool(ex)
        raise
    ex.shutdown(wait=True)


def stop_pool(ex) -> None:
    """Cancel queued tasks and kill the running workers (SIGKILL: nothing more is written)."""
    procs = list(getattr(ex, "_processes", {}).values())
    ex.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        with contextlib.suppress(Exception):
            p.kill()
    for p in procs:
        p.join(5.0)
