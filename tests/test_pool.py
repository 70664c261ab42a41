"""casretarget.base.pool: the BLAS thread limit of the solvers."""

import pytest

from casretarget.base.pool import in_pair, one_blas_thread

threadpoolctl = pytest.importorskip("threadpoolctl")


def _blas_threads() -> list[int]:
    return [i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"]


def test_one_blas_thread_limits_inside_and_restores_after():
    import numpy as np  # noqa: F401 - loads numpy's BLAS

    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        before = _blas_threads()

        @one_blas_thread
        def inside(x):
            return x, _blas_threads()

        value, during = inside(3)
        assert value == 3 and during and set(during) == {1}
        assert _blas_threads() == before  # the caller's setting is back


def test_solvers_run_with_one_blas_thread():
    from casretarget.smoothing.interior import solve_interior_point
    from casretarget.smoothing.penalty import solve_penalty, solve_penalty_gn

    for fn in (solve_interior_point, solve_penalty, solve_penalty_gn):
        assert getattr(fn, "__wrapped__", None) is not None, fn.__name__


def test_in_pair_runs_the_first_on_another_thread_and_waits_for_it():
    """Both results in order; the first on a worker thread only when asked; the worker's
    work is finished before an error of the second propagates."""
    import threading
    import time

    here = threading.get_ident()
    (a, ta), (b, tb) = in_pair(lambda: (1, threading.get_ident()),
                               lambda: (2, threading.get_ident()), True)  # fmt: skip
    assert (a, b) == (1, 2) and ta != here and tb == here
    (_, ta), _ = in_pair(lambda: (1, threading.get_ident()), lambda: 2, False)
    assert ta == here
    done = []

    def slow():
        time.sleep(0.05)
        done.append(True)

    def boom():
        raise ValueError("second")

    with pytest.raises(ValueError, match="second"):
        in_pair(slow, boom, True)
    assert done == [True]
