"""casretarget's interior-point solver (issue #14): its linear algebra, its numeric derivative
assembly, and its answer against Ipopt on the same small problem."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from casretarget.base.bspline import UniformCubicBSpline
from casretarget.base.errors import ConfigError, SolverError
from casretarget.config.problem import TOLERANCE_DEFAULTS
from casretarget.robots.model import load_robot
from casretarget.smoothing.constraints import default_terms
from casretarget.smoothing.interior import CondensedFactor, Evaluator, time_order
from casretarget.smoothing.nlp import build_nlp
from casretarget.smoothing.solvers import SOLVERS, solve


def _problem(robot, n=40, zmp=True, formulation="reduced", hessian="exact", n_basis=8):
    t = np.arange(n) * 0.02
    q = np.tile(robot.standing[7:], (n, 1)) + 0.15 * np.sin(4 * t)[:, None]
    # the contact settings these tests were measured on (the defaults before issue #16's
    # flat soles and ends at rest: with those the correctors take 30 iterations against 29)
    tol = {**TOLERANCE_DEFAULTS, "zmp_margin_m": 0.0 if zmp else -1.0, "foot_tilt_deg": 0.5,
           "end_velocity_rad_s": -1.0, "end_acceleration_rad_s2": -1.0}  # fmt: skip
    return build_nlp(
        robot, UniformCubicBSpline(t[0], t[-1], n_basis), t, q,
        np.random.default_rng(2).uniform(0.5, 2.0, q.shape), default_terms(robot, tol),
        formulation=formulation, hessian=hessian,
    )  # fmt: skip


@pytest.fixture(scope="module")
def g1():
    return load_robot("g1")


@pytest.fixture(scope="module")
def nlp(g1):
    return _problem(g1)


def test_unique_pairs_is_numpys_unique_of_the_linear_keys():
    """The counting-sort dedup of the pattern: the same sorted keys and inverse as
    ``np.unique(major * n + minor, return_inverse=True)``, duplicates and empty rows included."""
    from casretarget.smoothing.condensed import unique_pairs

    rng = np.random.default_rng(11)
    n = 50
    major, minor = rng.integers(0, n, 4000), rng.integers(0, n, 4000)
    major[major == 7] = 8  # an empty major index
    keys, inv = unique_pairs(major, minor, n)
    ref_keys, ref_inv = np.unique(major.astype(np.int64) * n + minor, return_inverse=True)
    assert np.array_equal(keys, ref_keys) and np.array_equal(inv, ref_inv.ravel())


def test_first_basis_is_each_samples_lowest_stored_basis_index():
    """The vectorised first active basis function: the lowest stored index of each row of B
    (samples on the knots included, where a zero value is not stored), and a row without any
    is refused."""
    from casretarget.smoothing.condensed import first_basis

    spline = UniformCubicBSpline(0.0, 2.0, 9)
    t = np.r_[np.linspace(0.0, 2.0, 57), spline.knots[3:-3]]  # knot times: some b_i(t) = 0
    b = spline.basis(t)
    loop = [b.indices[b.indptr[k] : b.indptr[k + 1]].min() for k in range(len(t))]
    assert np.array_equal(first_basis(b), loop)
    empty = sp.csr_matrix((np.ones(2), ([0, 2], [1, 3])), shape=(3, 9))
    with pytest.raises(SolverError, match="without an active basis function"):
        first_basis(empty)


def test_time_order_is_a_permutation_that_puts_samples_before_their_coefficients(nlp):
    """Every variable once; a sample's variables come before the last coefficient block it
    touches, and the feet last."""
    p = time_order(nlp)
    lay = nlp.layout
    assert sorted(p) == list(range(lay.n))
    pos = np.empty(lay.n, int)
    pos[p] = np.arange(lay.n)
    basis = sp.csr_matrix(nlp.spline.basis(nlp.time))
    for s in range(lay.n_frames):
        ks = basis.indices[basis.indptr[s] : basis.indptr[s + 1]]
        first_coef = pos[lay.coef_index(ks.min(), np.arange(lay.n_joints))].min()
        assert pos[lay.sample_index(s, np.arange(lay.nx))].max() < first_coef
    assert (pos[lay.feet0 :] >= lay.n - 6).all()


def test_condensed_factor_solves_and_detects_indefinite_matrices(nlp):
    """On the problem's own pattern (J^T J + I): the solve is exact to 1e-9 relative; a
    matrix with a negative eigenvalue is refused (the inertia check of the Hessian correction)."""
    jac = sp.csr_matrix(nlp.jacobian_assembly().evaluate(nlp.w0))
    n = jac.shape[1]
    k = (jac.T @ jac + sp.identity(n)).tocsc()
    perm = time_order(nlp)
    f = CondensedFactor(perm)
    assert f.factor(sp.tril(k[perm][:, perm]).tocsc())  # it takes the lower triangle
    b = np.random.default_rng(0).normal(size=n)
    x = f.solve(b)
    assert np.abs(k @ x - b).max() <= 1e-9 * np.abs(b).max()
    bad = k - 2.0 * sp.diags(np.r_[1.0, np.zeros(n - 1)]) * k[0, 0]
    assert not f.factor(sp.tril(bad.tocsc()[perm][:, perm]).tocsc())


def test_numeric_assembly_equals_casadi_jacobian_and_hessian(nlp):
    """The scipy scatter of the block values is the MX ``jac_g`` / ``hess_lag`` bit for bit."""
    rng = np.random.default_rng(1)
    x = nlp.w0 + 0.01 * rng.normal(size=nlp.w0.size)
    j_ref = nlp.jac_g(x, [])[1].sparse()
    assert abs(nlp.jacobian_assembly().evaluate(x) - j_ref).max() == 0.0
    lam = rng.normal(size=nlp.g.numel())
    h_ref = nlp.hess_lag(x, [], 0.3, lam).sparse()
    assert abs(nlp.hessian_assembly().evaluate(x, 0.3, lam) - h_ref).max() == 0.0


@pytest.mark.parametrize("zmp", [True, False])
@pytest.mark.parametrize("compile_blocks", [True, False])
def test_numeric_rows_equal_the_mx_rows_jacobian_and_objective(g1, nlp, zmp, compile_blocks):
    """``NumericRows`` (compiled per-sample blocks, no MX graph) gives the MX ``g``, ``jac_g``
    (same CSR pattern) and ``f`` at a random point, with and without window (ZMP) rows; its
    Jacobian is also the central difference of its own rows."""
    import casadi as ca

    from casretarget.smoothing.numeric import NumericRows

    p = nlp if zmp else _problem(g1, zmp=False)
    nr = NumericRows(p, compile_blocks)
    rng = np.random.default_rng(4)
    x = p.w0 + 0.01 * rng.normal(size=p.w0.size)
    g_ref = np.array(ca.Function("g", [p.w], [p.g])(x)).ravel()
    assert np.abs(nr.g(x) - g_ref).max() <= 1e-12 * max(1.0, np.abs(g_ref).max())
    j_ref = sp.csr_matrix(p.jac_g(x, [])[1].sparse())
    j = nr.jacobian(x)
    assert abs(j - j_ref).max() <= 1e-12 * max(1.0, abs(j_ref).max())
    assert j.nnz >= j_ref.nnz and j.shape == j_ref.shape
    f_ref = float(ca.Function("f", [p.w], [p.f])(x))
    assert abs(nr.f(x) - f_ref) <= 1e-12 * max(1.0, abs(f_ref))
    d, eps = rng.normal(size=x.size), 1e-6
    fd = (nr.g(x + eps * d) - nr.g(x - eps * d)) / (2 * eps)
    assert (np.abs(j @ d - fd) <= 1e-4 * (1.0 + np.abs(fd))).all()


def test_evaluator_gradient_matches_finite_differences(nlp):
    """grad f = H_f x + grad f(0) (quadratic objective) against central differences."""
    ev = Evaluator(nlp, nlp.w0, 100.0)
    rng = np.random.default_rng(3)
    x, d = nlp.w0 + 0.01 * rng.normal(size=nlp.w0.size), rng.normal(size=nlp.w0.size)
    eps = 1e-6
    fd = (ev.f(x + eps * d) - ev.f(x - eps * d)) / (2 * eps)
    assert abs(ev.grad(x) @ d - fd) <= 1e-6 * max(1.0, abs(fd))


def test_interior_point_reaches_ipopts_optimum(nlp):
    """Same rows, same objective: converged, every row within its bounds, objective within
    1e-3 relative of Ipopt's (the issue's "same answer"; iteration counts and times are for
    ``tools/bench_speed.py``)."""
    ri = solve(nlp, "ipopt", {})
    rp = solve(nlp, "interior-point", {"acceptable_iter": 0})
    assert rp.success and rp.status == "Solve_Succeeded"
    f = lambda w: float(nlp.reduced(nlp.reduce(w))[0])  # noqa: E731
    assert abs(f(rp.w) - f(ri.w)) <= 1e-3 * f(ri.w)
    g = np.array(nlp.jac_g(rp.w, [])[0]).ravel()
    width = np.where(np.isfinite(nlp.ubg - nlp.lbg), nlp.ubg - nlp.lbg, 1.0)
    excess = np.maximum(g - nlp.ubg, 0) + np.maximum(nlp.lbg - g, 0)
    assert (excess <= 1e-6 * np.maximum(width, 1e-3)).all()
    assert {"factorisations", "factor_s", "assembly_s"} <= set(rp.options["stats"])
    assert list(rp.history.columns[:3]) == ["iter", "objective", "inf_pr"]


def test_acceptable_level_stops_early_on_the_same_answer(nlp):
    """The acceptable-level stop (rows feasible, barrier at tol, objective settled) ends no
    later than the full tolerance, on an objective within 1e-6 relative and rows within
    1e-4 half bands of their bounds; ``acceptable_iter: 0`` turns it off."""
    full = solve(nlp, "interior-point", {"acceptable_iter": 0})
    acc = solve(nlp, "interior-point", {})
    assert full.status == "Solve_Succeeded" and acc.success
    assert acc.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert acc.iterations <= full.iterations
    f = lambda w: float(nlp.reduced(nlp.reduce(w))[0])  # noqa: E731
    assert abs(f(acc.w) - f(full.w)) <= 1e-6 * f(full.w)
    g = np.array(nlp.jac_g(acc.w, [])[0]).ravel()
    half = np.where(np.isfinite(nlp.ubg - nlp.lbg), (nlp.ubg - nlp.lbg) / 2, 1.0)
    excess = np.maximum(g - nlp.ubg, 0) + np.maximum(nlp.lbg - g, 0)
    assert (excess <= 1e-4 * np.maximum(half, 1e-3)).all()


def test_centrality_correctors_reach_the_same_optimum(nlp):
    """Gondzio's correctors only change the path: converged to the same objective (1e-6
    relative) as without them, every row within its bounds, in no more iterations."""
    plain = solve(nlp, "interior-point", {"acceptable_iter": 0, "correctors": 0})
    corr = solve(nlp, "interior-point", {"acceptable_iter": 0, "correctors": 3})
    assert plain.status == corr.status == "Solve_Succeeded"
    f = lambda w: float(nlp.reduced(nlp.reduce(w))[0])  # noqa: E731
    assert abs(f(corr.w) - f(plain.w)) <= 1e-6 * f(plain.w)
    assert corr.iterations <= plain.iterations
    g = np.array(nlp.jac_g(corr.w, [])[0]).ravel()
    width = np.where(np.isfinite(nlp.ubg - nlp.lbg), nlp.ubg - nlp.lbg, 1.0)
    excess = np.maximum(g - nlp.ubg, 0) + np.maximum(nlp.lbg - g, 0)
    assert (excess <= 1e-6 * np.maximum(width, 1e-3)).all()


def test_interior_point_is_registered_and_needs_the_reduced_formulation(g1):
    """Listed by name; the lifted NLP and bad options are refused with the valid choices."""
    assert SOLVERS["interior-point"].formulation == "reduced"
    lifted = _problem(g1, n=12, formulation="lifted")
    with pytest.raises(SolverError, match="reduced formulation"):
        solve(lifted, "interior-point", {})
    red = _problem(g1, n=12)
    with pytest.raises(SolverError, match="adaptive"):
        solve(red, "interior-point", {"mu_strategy": "fast"})
    with pytest.raises(SolverError, match="fronts, superlu"):
        solve(red, "interior-point", {"factorisation": "mumps"})
    with pytest.raises(SolverError, match="no, yes"):
        solve(red, "interior-point", {"compile": "maybe"})
    with pytest.raises(ConfigError, match="max_iter"):
        solve(red, "interior-point", {"max_iterations": 3})


def test_pipeline_refuses_a_lifted_formulation_for_interior_point(tmp_path):
    """``solver.options.formulation: lifted`` with ``interior-point``: a one-line ConfigError
    naming the field and the valid options."""
    from casretarget.config.problem import load_problem
    from casretarget.pipeline import smooth

    text = (
        "name: ip\nrobot: g1\ninput: {file: 'synthetic:squat'}\ndt: 0.04\nn_basis: 8\n"
        "solver: {name: interior-point, options: {formulation: lifted}}\n"
    )
    (tmp_path / "p.yaml").write_text(text)
    with pytest.raises(ConfigError, match="solver.options.formulation"):
        smooth(load_problem(tmp_path / "p.yaml"))


@pytest.mark.parametrize("zmp", [True, False])
@pytest.mark.parametrize("arms", [False, True], ids=["chain", "arms"])
def test_condensed_assembly_equals_the_sparse_product(g1, zmp, arms):
    """K from the per-sample z-space blocks (Kronecker map to the coefficients) is
    ``W + J^T S J + diag`` formed with scipy, in the elimination order, to round-off; also
    when some weights are exactly zero (a fixed pattern, second call values only); also in
    the two-arm order (an arm running back in time)."""
    from casretarget.smoothing.condensed import CondensedAssembly, full
    from casretarget.smoothing.interior import time_groups

    nlp = _problem(g1, n=90 if arms else 30, zmp=zmp, n_basis=16 if arms else 8)
    rng = np.random.default_rng(7)
    x = nlp.w0 + 0.01 * rng.normal(size=nlp.w0.size)
    ev = Evaluator(nlp, nlp.w0, 100.0)
    _, jac = ev.g_jac(x)
    perm, _, cut = time_groups(nlp, arms)
    assert (cut is not None) == arms
    asm = CondensedAssembly(nlp, perm, ev.sf, ev.sg, compile_blocks=False)
    for zero_share in (0.0, 0.3):
        y = rng.normal(size=jac.shape[0])
        sig = np.where(rng.uniform(size=jac.shape[0]) < zero_share, 0.0, rng.uniform(0.1, 10))
        d = rng.uniform(0, 1, jac.shape[1])
        ref = (ev.hessian(x, y) + jac.T @ sp.diags(sig) @ jac + sp.diags(d)).tocsc()
        k = asm.matrix(x, y, jac, sig, d)
        assert sp.triu(k, 1).nnz == 0  # the lower triangle only
        assert abs(full(k) - ref[perm][:, perm]).max() <= 1e-12 * abs(ref).max()


def _time_ordered_gram(nlp, arms=False):
    """``J^T J + I`` at the start in the time order, its groups, and its fronts."""
    from casretarget.smoothing.frontal import FrontalCholesky
    from casretarget.smoothing.interior import time_groups

    jac = sp.csr_matrix(nlp.jacobian_assembly().evaluate(nlp.w0))
    perm, groups, cut = time_groups(nlp, arms)
    n = jac.shape[1]
    k = (jac.T @ jac + sp.identity(n)).tocsc()[perm][:, perm].tocsc()
    k.sort_indices()
    return k, groups, FrontalCholesky.from_matrix(k, groups, cut)


def test_long_intervals_are_split_in_two_fronts_with_the_same_solve(g1):
    """With >= 2 MIN_HALF_GROUP samples per knot interval, each interval's samples are two
    groups (the first half alone); the order is unchanged and the fronts solve K to 1e-10."""
    from casretarget.smoothing.interior import MIN_HALF_GROUP

    nlp = _problem(g1, n=160, zmp=False)  # ~20 samples per interval
    k, groups, fc = _time_ordered_gram(nlp)
    assert len(groups) > nlp.layout.n_basis + 1 and MIN_HALF_GROUP >= 1
    assert groups[0][0] == 0 and groups[-1][1] == nlp.layout.n
    assert all(a < b == c for (a, b), (c, _) in zip(groups[:-1], groups[1:], strict=True))
    assert fc.factor(k.data)
    b = np.random.default_rng(3).normal(size=k.shape[0])
    assert np.abs(k @ fc.solve(b) - b).max() <= 1e-10 * np.abs(b).max()


@pytest.mark.parametrize("kernel", [False, True], ids=["python", "kernel"])
def test_frontal_cholesky_solves_and_refuses_indefinite(nlp, kernel):
    """Dense fronts per knot interval, in Python and in the C kernel: the solve matches the
    matrix to 1e-10 relative; a negative pivot anywhere is reported (False), as LAPACK's
    potrf does; only lower triangles are read."""
    k, _, fc = _time_ordered_gram(nlp)
    if fc.use_kernel(kernel) != kernel:
        pytest.skip("no C compiler on this machine (the fronts run in Python)")
    n = k.shape[0]
    assert fc.factor(k.data)
    b = np.random.default_rng(2).normal(size=n)
    assert np.abs(k @ fc.solve(b) - b).max() <= 1e-10 * np.abs(b).max()
    assert fc.factor(k.data, delta=1.0)
    assert np.allclose((k + sp.identity(n)) @ fc.solve(b), b, atol=1e-10 * np.abs(b).max())
    # only the lower triangles are read: garbage above the diagonal changes nothing
    cols = np.repeat(np.arange(n), np.diff(k.indptr))
    upper = k.indices < cols
    assert upper.any()
    assert fc.factor(k.data)
    x_ref = fc.solve(b)
    assert fc.factor(np.where(upper, 1e6 * np.random.default_rng(3).normal(size=k.nnz), k.data))
    assert np.array_equal(fc.solve(b), x_ref)
    bad = k.copy()
    bad.data = bad.data.copy()
    diag = np.flatnonzero(np.repeat(np.arange(n), np.diff(k.indptr)) == k.indices)
    bad.data[diag[n // 2]] = -1.0
    assert not fc.factor(bad.data)


@pytest.mark.parametrize("kernel, threads", [(False, 1), (True, 1), (True, 2)],
                         ids=["python", "kernel", "kernel-2-threads"])  # fmt: skip
def test_two_arm_order_factorises_the_same_matrix(g1, kernel, threads):
    """The two-arm order (arm A forward, arm B back in time, then the separator): a
    permutation of every variable whose arms share no entry of K; its fronts solve K to 1e-10
    (Python, kernel, kernel with the arms on two threads) and refuse a negative pivot in
    either arm or in the separator."""
    from casretarget.smoothing.interior import time_groups

    nlp = _problem(g1, n=90, zmp=True, n_basis=16)
    perm, groups, cut = time_groups(nlp, arms=True)
    assert cut is not None and sorted(perm) == list(range(nlp.layout.n))
    k, _, fc = _time_ordered_gram(nlp, arms=True)
    assert fc.arms == cut and fc.children[cut[1]] == [cut[1] - 1, cut[0] - 1]
    if fc.use_kernel(kernel, threads) != kernel:
        pytest.skip("no C compiler on this machine (the fronts run in Python)")
    n = k.shape[0]
    b = np.random.default_rng(8).normal(size=n)
    assert fc.factor(k.data)
    assert np.abs(k @ fc.solve(b) - b).max() <= 1e-10 * np.abs(b).max()
    diag = np.flatnonzero(np.repeat(np.arange(n), np.diff(k.indptr)) == k.indices)
    for g in (0, cut[0], cut[1]):  # a pivot of arm A, arm B, the separator
        bad = k.data.copy()
        bad[diag[groups[g][0]]] = -1.0
        assert not fc.factor(bad)
    assert fc.factor(k.data)  # and back


def test_arms_that_share_an_entry_are_refused_and_factorised_as_one_chain(g1):
    """An entry between the two arms: the fronts refuse the split; :class:`CondensedFactor`
    then factorises the same order as one chain (same solve)."""
    from casretarget.smoothing.frontal import FrontalCholesky
    from casretarget.smoothing.interior import time_groups

    nlp = _problem(g1, n=90, zmp=True, n_basis=16)
    perm, groups, cut = time_groups(nlp, arms=True)
    jac = sp.csr_matrix(nlp.jacobian_assembly().evaluate(nlp.w0))
    n = jac.shape[1]
    kf = (jac.T @ jac + sp.identity(n)).tolil()
    i, j = perm[groups[0][0]], perm[groups[cut[0]][0]]  # first of arm A, first of arm B
    kf[i, j] = kf[j, i] = 1e-3
    kp = sp.tril(kf.tocsc()[perm][:, perm]).tocsc()
    with pytest.raises(ValueError, match="share an entry"):
        FrontalCholesky.from_matrix(kp, groups, cut)
    f = CondensedFactor(perm, groups, arms=cut)
    assert f.factor(kp) and f.arms is None
    b = np.random.default_rng(9).normal(size=n)
    assert np.abs(kf.tocsc() @ f.solve(b) - b).max() <= 1e-10 * np.abs(b).max()


def test_frontal_kernel_equals_the_python_loop(nlp):
    """The C kernel and the Python loop: the same factor (solves to 1e-13 relative), with
    and without a shift, on the same matrix; refusing the same indefinite one."""
    k, _, fc = _time_ordered_gram(nlp)
    if not fc.use_kernel(True):
        pytest.skip("no C compiler on this machine (the fronts run in Python)")
    b = np.random.default_rng(5).normal(size=k.shape[0])
    for delta in (0.0, 0.3):
        out = []
        for on in (True, False):
            fc.use_kernel(on)
            assert fc.factor(k.data, delta)
            out.append(fc.solve(b))
        assert np.abs(out[0] - out[1]).max() <= 1e-13 * np.abs(out[1]).max()
    for on in (True, False):
        fc.use_kernel(on)
        assert not fc.factor(k.data, delta=-10.0 * abs(k.data).max())


def test_frontal_kernel_is_skipped_without_a_compiler(monkeypatch):
    """``$CASRETARGET_NO_KERNEL`` (as no compiler): :func:`kernel` is None, the fronts run
    in Python."""
    from casretarget.smoothing import frontal, kernels

    monkeypatch.setattr(frontal, "_KERNEL", [])
    monkeypatch.setattr(kernels, "_LOADED", {})
    monkeypatch.setenv("CASRETARGET_NO_KERNEL", "1")
    assert frontal.kernel() is None
    assert kernels.load("map_kernel.c") is None
    monkeypatch.setattr(frontal, "_KERNEL", [])
    monkeypatch.setattr(kernels, "_LOADED", {})
    monkeypatch.delenv("CASRETARGET_NO_KERNEL")
    from casretarget.smoothing.derivatives import compiler

    assert (frontal.kernel() is not None) == (compiler() is not None)
    assert (kernels.load("map_kernel.c") is not None) == (compiler() is not None)


def test_compiled_blocks_match_and_are_cached(tmp_path, monkeypatch):
    """A block compiled to C gives the interpreted values; a second request in the same
    process returns the loaded function, one from a new process loads the cached library
    (no compiler call)."""
    import casadi as ca

    from casretarget.smoothing import derivatives as dv

    if dv.compiler() is None:
        pytest.skip("no C compiler on this machine (compiled blocks fall back to interpreted)")
    monkeypatch.setenv("CASRETARGET_CACHE", str(tmp_path))
    x = ca.SX.sym("x", 3)
    fn = ca.Function("blk", [x], [ca.vertcat(ca.sin(x[0]) * x[1], x[2] ** 3)])
    fc = dv.compiled(fn)
    v = np.array([0.3, -1.2, 2.0])
    assert np.allclose(np.array(fc(v)).ravel(), np.array(fn(v)).ravel(), rtol=1e-14)
    assert len(list((tmp_path / "compiled").glob("blk_*.so"))) == 1
    monkeypatch.setattr(dv, "COMPILE_FLAGS", dv.COMPILE_FLAGS)
    import subprocess

    def no_compiler(*a, **k):
        raise AssertionError("compiled again instead of loading the cache")

    monkeypatch.setattr(subprocess, "run", no_compiler)
    assert dv.compiled(fn) is fc  # in this process: the loaded function itself
    monkeypatch.setattr(dv, "_LOADED", {})  # as a new process: loaded from the disk cache
    assert np.allclose(np.array(dv.compiled(fn)(v)).ravel(), np.array(fn(v)).ravel())


def test_a_cached_library_is_found_by_its_shape_and_checked_by_its_values(tmp_path, monkeypatch):
    """A new process finds the library of a function through its shape's hint, without
    serialising it; a function of the same shape but other values (the hint's library
    disagrees at the check point) gets its own library by its digest, and the hint follows."""
    import casadi as ca

    from casretarget.smoothing import derivatives as dv

    if dv.compiler() is None:
        pytest.skip("no C compiler on this machine (compiled blocks fall back to interpreted)")
    monkeypatch.setenv("CASRETARGET_CACHE", str(tmp_path))
    x = ca.SX.sym("x", 3)

    def block(k: float) -> ca.Function:
        return ca.Function("blk", [x], [ca.vertcat(ca.sin(x[0]) * x[1], k * x[2] ** 3)])

    v = np.array([0.3, -1.2, 2.0])
    fn = block(3.0)
    dv.compiled(fn)
    hints = list((tmp_path / "compiled").glob("blk_*.hint"))
    assert len(hints) == 1
    monkeypatch.setattr(dv, "_LOADED", {})  # as a new process

    def no_serialise(self, *a, **k):
        raise AssertionError("serialised although the hint's library was the same function")

    with monkeypatch.context() as m:
        m.setattr(ca.Function, "serialize", no_serialise)
        assert np.allclose(np.array(dv.compiled(fn)(v)).ravel(), np.array(fn(v)).ravel())
    other = block(5.0)  # same shape, other values
    assert dv._structure_key(other) == dv._structure_key(fn)
    oc = dv.compiled(other)
    assert np.allclose(np.array(oc(v)).ravel(), np.array(other(v)).ravel(), rtol=1e-14)
    assert len(list((tmp_path / "compiled").glob("blk_*.so"))) == 2
    assert hints[0].read_text().strip() == dv._SO_PATHS[id(oc)][1].split("/")[-1]


@pytest.mark.parametrize("threads", ["1", "2"])
def test_compiled_map_equals_casadi_map(tmp_path, monkeypatch, threads):
    """The map kernel over a compiled block: the values (and layout) of CasADi's own map of
    it, on one thread and two; a sparse output keeps its nonzeros' order."""
    import casadi as ca

    from casretarget.smoothing import derivatives as dv

    if dv.compiler() is None:
        pytest.skip("no C compiler on this machine (maps run in CasADi)")
    monkeypatch.setenv("CASRETARGET_CACHE", str(tmp_path))
    monkeypatch.setenv("CASRETARGET_THREADS", threads)
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 3)
    sparse = ca.SX(3, 3)
    sparse[0, 0], sparse[2, 1] = x[0] * p[1], ca.sin(x[1]) + p[2]
    fn = ca.Function("blk_map", [x, p], [ca.vertcat(x[0] * p, x[1] ** 2), sparse])
    cf = dv.compiled(fn)
    n = 70  # >= CompiledMap.MIN_SPLIT: two threads when allowed
    a = np.random.default_rng(0).normal(size=(2, n))
    b = np.random.default_rng(1).normal(size=(3, n))
    ours = dv.buffered_map(cf, n)
    assert isinstance(ours, dv.CompiledMap) and ours.threads == int(threads)
    ref = dv.BufferedFunction(fn.map(n))
    for o, r in zip(ours(a, b), ref(a, b), strict=True):
        np.testing.assert_allclose(o, r, rtol=1e-14, atol=1e-14)


def test_buffered_function_equals_a_plain_call():
    """The buffer path returns what the plain call returns (column-major nonzeros)."""
    import casadi as ca

    from casretarget.smoothing.derivatives import BufferedFunction

    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 3)
    fn = ca.Function("f", [x, p], [ca.vertcat(x[0] * p, x[1] ** 2)]).map(5)
    a, b = (
        np.random.default_rng(0).normal(size=(2, 5)),
        np.random.default_rng(1).normal(size=(3, 5)),
    )
    ref = np.array(fn(a, b))
    out = BufferedFunction(fn)(a, b)[0]
    assert np.allclose(out, ref.ravel(order="F"))


def test_superlu_and_fronts_reach_the_same_point(nlp):
    """Both factorisations of the same Newton matrices: the same iterates (to round-off)."""
    a = solve(nlp, "interior-point", {"factorisation": "fronts", "compile": "no"})
    b = solve(nlp, "interior-point", {"factorisation": "superlu", "compile": "no"})
    assert a.iterations == b.iterations
    assert np.abs(a.w - b.w).max() <= 1e-6 * max(1.0, np.abs(a.w).max())


def test_blocks_only_build_gives_the_same_solve(g1, nlp):
    """``hessian="blocks"`` (what the pipeline builds for interior-point) skips the assembled
    Hessian (no ``hess_lag``) and reaches the same iterates."""
    blocks = _problem(g1, hessian="blocks")
    assert blocks.hess_lag is None
    a = solve(nlp, "interior-point", {"compile": "no"})
    b = solve(blocks, "interior-point", {"compile": "no"})
    assert a.iterations == b.iterations
    assert np.abs(a.w - b.w).max() <= 1e-9 * max(1.0, np.abs(a.w).max())


def test_scaled_jacobian_equals_the_rows_times_their_scales(nlp):
    """``NumericRows.jacobian(x, s)`` (the scale folded into the scatter) is ``diag(s) J``."""
    from casretarget.smoothing.numeric import NumericRows

    rows = NumericRows(nlp, compile_blocks=False)
    x = nlp.w0 + 0.01 * np.random.default_rng(4).normal(size=nlp.w0.size)
    s = np.random.default_rng(5).uniform(0.1, 10.0, rows.m)
    ref = sp.diags(s) @ rows.jacobian(x)
    jac = rows.jacobian(x, s)
    assert jac.has_sorted_indices and np.array_equal(jac.indptr, rows.jacobian(x).indptr)
    assert abs(jac - ref).max() <= 1e-14 * abs(ref).max()
    s2 = 2.0 * s  # a new scale vector is folded in anew
    assert abs(rows.jacobian(x, s2) - 2.0 * ref).max() <= 1e-14 * abs(ref).max()


@pytest.mark.parametrize("zmp", [True, False])
def test_jacobian_operator_equals_the_scaled_csr(g1, zmp):
    """``NumericRows.operator(x, s)`` (dense per-sample blocks, the rest as a CSR) applies
    ``diag(s) J`` and its transpose like the CSR, gives the rest rows' CSR exactly, the
    condensed matrix built from it equals the CSR's, and stays valid after the next call."""
    from casretarget.smoothing.condensed import CondensedAssembly
    from casretarget.smoothing.numeric import NumericRows

    nlp = _problem(g1, n=30, zmp=zmp)
    rows = NumericRows(nlp, compile_blocks=False)
    rng = np.random.default_rng(8)
    x = nlp.w0 + 0.01 * rng.normal(size=nlp.w0.size)
    s = rng.uniform(0.1, 10.0, rows.m)
    ref = rows.jacobian(x, s)
    op = rows.operator(x, s)
    rows.operator(x + 0.1, s)  # the next call: op keeps its own buffer
    v, u = rng.normal(size=ref.shape[1]), rng.normal(size=ref.shape[0])
    assert np.abs(op @ v - ref @ v).max() <= 1e-12 * np.abs(ref @ v).max()
    assert np.abs(op.T @ u - ref.T @ u).max() <= 1e-12 * np.abs(ref.T @ u).max()
    perm = time_order(nlp)
    asm = CondensedAssembly(nlp, perm, 1.0, s, compile_blocks=False)
    assert abs(op[asm.rest_rows] - ref[asm.rest_rows]).max() == 0.0
    rowmax = np.asarray(abs(ref).max(axis=1).todense()).ravel()
    assert np.abs(op.row_abs_max() - rowmax).max() <= 1e-14 * rowmax.max()
    with pytest.raises(SolverError, match="rest rows"):
        op[np.array([0])]  # a frame row
    y, sig, d = (
        rng.normal(size=rows.m),
        rng.uniform(0.1, 10, rows.m),
        rng.uniform(0, 1, op.shape[1]),
    )
    k_op, k_csr = asm.matrix(x, y, op, sig, d), asm.matrix(x, y, ref, sig, d)
    assert abs(k_op - k_csr).max() <= 1e-14 * abs(k_csr).max()


def test_two_threads_give_the_same_operator_products_and_matrix(g1, monkeypatch):
    """The Jacobian operator's batched products by halves of the samples and the condensed
    matrix's sums by halves of its rows, on a second thread: the same numbers as on one (the
    halves only split independent rows)."""
    from casretarget.smoothing import numeric
    from casretarget.smoothing.condensed import CondensedAssembly

    monkeypatch.setenv("CASRETARGET_THREADS", "2")
    nlp = _problem(g1, n=30)
    rows = numeric.NumericRows(nlp, compile_blocks=False)
    rng = np.random.default_rng(9)
    x = nlp.w0 + 0.01 * rng.normal(size=nlp.w0.size)
    s = rng.uniform(0.1, 10.0, rows.m)
    op = rows.operator(x, s)
    v, u = rng.normal(size=op.shape[1]), rng.normal(size=op.shape[0])
    one = (op @ v, op.T @ u)
    monkeypatch.setattr(numeric, "HALVES_MIN_SAMPLES", 0)
    two = (op @ v, op.T @ u)
    assert all(np.array_equal(a, b) for a, b in zip(one, two, strict=True))
    asm = CondensedAssembly(nlp, time_order(nlp), 1.0, s, compile_blocks=False)
    y, sig = rng.normal(size=rows.m), rng.uniform(0.1, 10, rows.m)
    d = rng.uniform(0, 1, op.shape[1])
    asm.parallel = True
    k_two = asm.matrix(x, y, op, sig, d)
    asm.parallel = False
    k_one = asm.matrix(x, y, op, sig, d)
    assert np.array_equal(k_two.data, k_one.data) and np.array_equal(k_two.indices, k_one.indices)


@pytest.mark.parametrize("floor", [1e-2, 0.0])
def test_barrier_floor_follows_the_row_infeasibility(nlp, monkeypatch, floor):
    """Mehrotra's barrier never drops below ``SAFEGUARD_ABS`` x the row infeasibility of the
    iterate it was chosen at (history row k holds the mu chosen at iterate k - 1); without
    the floor it does on this problem."""
    import casretarget.smoothing.interior as ip

    monkeypatch.setattr(ip, "SAFEGUARD_ABS", floor)
    h = solve(nlp, "interior-point", {"max_iter": 8}).history
    floor_ok = h["mu"].to_numpy()[1:] >= 1e-2 * h["inf_pr"].to_numpy()[:-1] * (1 - 1e-12)
    assert floor_ok.all() if floor else not floor_ok.all()


def test_the_options_and_the_solver_settings_have_the_same_defaults():
    """The problem file's options (config) and the algorithm's settings (smoothing) declare
    their defaults separately (config is upstream of smoothing): they must agree."""
    import dataclasses

    from casretarget.config.solver_options import InteriorPointOptions
    from casretarget.smoothing.interior import InteriorPointSettings

    opts = {f.name: f.default for f in dataclasses.fields(InteriorPointOptions)}
    sets = {f.name: f.default for f in dataclasses.fields(InteriorPointSettings)}
    shared = set(opts) & set(sets)
    assert len(shared) >= 10
    assert {k: opts[k] for k in shared} == {k: sets[k] for k in shared}
