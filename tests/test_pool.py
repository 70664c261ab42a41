"""casretarget.base.pool: the BLAS thread limit of the solvers."""

import pytest

from casretarget.base.pool import one_blas_thread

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
