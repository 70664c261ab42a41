"""Mutation testing of core modules with mutmut: how many small code changes do the tests catch?

For each module, a scratch copy of the repository (tracked files, no results) gets a
``[mutmut]`` section that mutates only that module and runs only its test files; mutmut then
applies each mutant (an operator, constant or condition changed, a call argument dropped, ...)
and runs the tests that reach the mutated function. A mutant is *killed* when a test fails,
*survived* when all pass (a hole in the tests, or an equivalent mutant), *timeout* when the
tests hang. Writes ``results/bench/mutation.csv`` (module, mutants, killed, survived, timeout,
other, survived_pct, equivalent, unjustified) and ``results/bench/mutation.md`` (the table,
then each survivor with its diff and, if listed in :data:`EQUIVALENT`, why it cannot be
caught), each with a provenance sidecar (``tools/provenance.py``).

Too slow for CI (minutes per module, all tests of the module per mutant); run by hand, niced,
on a quiet machine::

    nice -n 19 python tools/mutation.py                       # the default modules
    nice -n 19 python tools/mutation.py base/bspline.py       # one module
    python tools/mutation.py --list                           # modules and their tests
    python tools/mutation.py --rewrite     # report again from mutation.json (new EQUIVALENT)

Target (issue #19): at most 10 % surviving mutants per module, each survivor killed by a new
test or listed in :data:`EQUIVALENT` with the reason.
"""

from __future__ import annotations

import argparse
import ast
import csv
import difflib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # tools/provenance.py
import provenance  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MUTMUT = Path(sys.executable).with_name("mutmut")
#: module (relative to casretarget/) -> the test files that check it (fast ones only).
MODULE_TESTS = {
    "base/bspline.py": ["tests/test_bspline.py"],
    "base/atomic.py": ["tests/test_atomic.py"],
    "base/geometry.py": ["tests/test_geometry.py"],
    "robots/symbolic.py": ["tests/test_symbolic.py", "tests/test_symbolic_dynamics.py"],
    "io/readers.py": ["tests/test_readers.py"],
    "smoothing/constraints.py": ["tests/test_terms.py", "tests/test_terms_measures.py"],
    "fpca/analysis.py": ["tests/test_fpca.py", "tests/test_fpca_analysis.py"],
    "check/evaluation.py": ["tests/test_evaluation.py"],
    "check/metrics.py": ["tests/test_sim_metrics.py"],
}
DEFAULT_MODULES = list(MODULE_TESTS)
#: mutmut mutant name -> why no test can tell it from the original (listed in mutation.md).
_B = "casretarget.base.bspline.x"
_S = _B + "ǁUniformCubicBSplineǁ"
_KNOT3 = (
    "changes only the third derivative exactly on a knot, where it jumps (no one-sided value "
    "is 'right'; deriv 0..2 agree there by C2 continuity, and nothing samples deriv 3 on knots)"
)
_DTYPE = "dtype=float dropped: the inputs are already float arrays, or become float at once"
_ZERO = "adds or subtracts 0.0 (the code writes `- 0.0` for readability)"
_A = "casretarget.base.atomic.x"
_G = "casretarget.base.geometry.x"
_SUFFIX = (
    "length of the random part of a temporary name (8 or 9 hex digits): only uniqueness matters"
)
_K = "casretarget.robots.symbolic.x"
_KS = _K + "ǁSymbolicKinematicsǁ"
_UNIVERSE = (
    "adds joint 0 (the universe: zero inertia, zero velocity) to a sum or a dict entry that "
    "is never read"
)
_R = "casretarget.io.readers.x"
_STACK = (
    "not equivalent, but untestable here: the warning's stacklevel (which caller line it "
    "names) differs under mutmut's trampolines, which add stack frames, so no test can "
    "expect the same line under mutmut and under plain pytest"
)
_NEG = "reshape(..., -2): NumPy treats any negative size as 'infer'"
_NROWS = (
    "fallback key of nRows: used only when no header key is 'nrows' in any case, and then no "
    "spelling of it is in the header either, so get() returns '' all the same"
)
_NOTHING = (
    "'nothing' is unreachable: the name line is not blank, so splitting it leaves at least one "
    "non-empty name"
)
_STRICT = "zip(..., strict=True) or not: `big` has one entry per rotational name, lengths match"
_CELLS = " (every cell went through float() or is np.nan)"
_NOT_DIGITS = "a missing key read as 'XXXX' instead of '': neither is digits, both are ignored"
_T = "casretarget.smoothing.constraints.x"
_SLACK = "default of `slack` changed in a within() that never reads slack (hard limits, 1 %)"
_ONES = "x / np.ones(n) instead of x * np.ones(n): dividing by one is multiplying by one"
_LIMITS = (
    _DTYPE + " (limits are effort limits, floats; int limits would become float times the "
    "float ratio, or in np.where(..., np.inf))"
)
_UNDEFINED = (
    "mv.get('zmp_undefined_samples', None) instead of 0 when the key is absent: "
    "`not None` and `not 0` are both True"
)
_PLACEHOLDER = "placeholder where the ZMP is undefined (ok False): replaced by NaN just below"
_E = "casretarget.check.evaluation.x_"
_NO_GRAVITY = (
    "the gravity array's width when no joint is contact-free: G1 and TALOS have such joints "
    "(need_gravity is True), and without them the static-torque measure never reads it"
)
_COM = (
    "pinocchio.centerOfMass without q uses the kinematics framesForwardKinematics just "
    "computed for the same q"
)
EQUIVALENT: dict[str, str] = {
    _E + "sample_trajectory__mutmut_24": _NO_GRAVITY,
    _E + "sample_trajectory__mutmut_25": _NO_GRAVITY,
    _E + "sample_trajectory__mutmut_44": _COM,
    _E + "sample_trajectory__mutmut_47": _COM,
    _E + "max_violation__mutmut_10": "every term's violation() reads only the residual table, "
    "never the robot",
    _T + "ǁConstraintTermǁwithin__mutmut_1": "the base within() returns {} and ignores slack",
    _T + "ǁZmpInSupportǁwithin__mutmut_1": _SLACK,
    _T + "ǁComInSupportǁwithin__mutmut_1": _SLACK,
    _T + "ǁStaticTorqueLimitsǁwithin__mutmut_1": _SLACK,
    _T + "ǁLegTorqueLimitsǁwithin__mutmut_1": _SLACK,
    _T + "ǁJointLimitsǁwithin__mutmut_1": _SLACK,
    _T + "ǁJointVelocityLimitsǁwithin__mutmut_1": _SLACK,
    _T + "ǁFootOnGroundǁframe__mutmut_10": _ONES,
    _T + "ǁFootOnGroundǁframe__mutmut_14": _ONES,
    _T + "ǁFootFlatǁframe__mutmut_19": _ONES,
    _T + "ǁFootFlatǁframe__mutmut_23": _ONES,
    _T + "ǁZmpInSupportǁwindow__mutmut_35": _ONES,
    _T + "ǁZmpInSupportǁwindow__mutmut_38": _ONES,
    _T + "ǁComInSupportǁframe__mutmut_18": _ONES,
    _T + "ǁComInSupportǁframe__mutmut_21": _ONES,
    _T + "ǁComInSupportǁframe__mutmut_17": "ctx.com[0:3] instead of [0:2]: edge_distances "
    "reads p[0] and p[1] only",
    _T + "ǁZmpInSupportǁmeasure__mutmut_45": "com[:, 2:4] is com[:, 2:3]: the CoM has 3 columns",
    _T + "ǁZmpInSupportǁmeasure__mutmut_53": _PLACEHOLDER,
    _T + "ǁZmpInSupportǁmeasure__mutmut_68": _PLACEHOLDER + " (None stored into the float "
    "margin array is NaN)",
    _T + "ǁZmpInSupportǁwithin__mutmut_4": _UNDEFINED,
    _T + "ǁZmpInSupportǁwithin__mutmut_6": _UNDEFINED,
    _T + "ǁStaticTorqueLimitsǁfrom_tolerances__mutmut_8": "without a robot `free` is [] and the "
    "comprehension over it is [] without touching the robot",
    _T + "ǁStaticTorqueLimitsǁframe__mutmut_6": _LIMITS,
    _T + "ǁStaticTorqueLimitsǁframe__mutmut_8": _LIMITS,
    _T + "ǁLegTorqueLimitsǁframe__mutmut_8": _LIMITS,
    _T + "ǁLegTorqueLimitsǁframe__mutmut_10": _LIMITS,
    _T + "ǁLegTorqueLimitsǁmeasure__mutmut_12": _LIMITS,
    _T + "ǁLegTorqueLimitsǁmeasure__mutmut_14": _LIMITS,
    _K + "__unaligned_axis__mutmut_2": _DTYPE + " (Pinocchio's axis is a float64 array)",
    _K + "__unaligned_axis__mutmut_4": _DTYPE + " (Pinocchio's axis is a float64 array)",
    _KS + "__init____mutmut_27": "the loop then skips j = 1, whose parent is the universe: "
    "only the universe's subtree mass changes, and it is never read (total_mass is joint 1's)",
    _KS + "trace__mutmut_7": "stops the ancestor walk before the root, which the next lines "
    "remove from the needed set anyway (its placement is the base pose)",
    _KS + "_body_motions__mutmut_10": "vel[0] (the universe) is never read: the root's "
    "velocity is set from v[0:6] directly",
    _KS + "_body_motions__mutmut_12": "vel[0] (the universe) is never read",
    _KS + "_body_motions__mutmut_14": "vel[0] (the universe) is never read",
    _KS + "_body_motions__mutmut_21": "place[1] (the root) is never read: the backward pass "
    "stops at the root, whose wrench is returned in its own frame",
    _KS + "_body_forces__mutmut_4": _UNIVERSE,
    _KS + "centroidal__mutmut_27": _UNIVERSE,
    _KS + "rnea__mutmut_24": "placeholders of tau: every joint entry is assigned before use "
    "and the base entries are not returned (the root's wrench is)",
    _KS + "centroidal__mutmut_8": "gravity=None is falsy like gravity=False",
    _KS + "forward__mutmut_11": "quat_to_rot reads the first four entries only",
    _R + "ǁ_Warningsǁ__call____mutmut_8": _STACK,
    _R + "ǁ_Warningsǁ__call____mutmut_9": _STACK,
    _KS + "static_torques__mutmut_48": "ca.repmat(x, 6) is ca.repmat(x, 6, 1): the column "
    "count defaults to 1",
    _KS + "function__mutmut_8": "the SX symbol's own name is internal: the function's input "
    "is named 'q' by name_in, which the test checks",
    _KS + "function__mutmut_9": "the SX symbol's own name is internal: the function's input "
    "is named 'q' by name_in, which the test checks",
    _A + "__umask__mutmut_3": "os.umask(1) instead of os.umask(0) to read the mask: the "
    "returned old mask is the same and it is restored on the next line",
    _A + "_atomic_write_text__mutmut_5": _SUFFIX,
    _A + "__swap__mutmut_8": _SUFFIX,
    _G + "_convex_hull__mutmut_6": _DTYPE + " (each coordinate goes through float())",
    _G + "_convex_hull__mutmut_8": _DTYPE + " (each coordinate goes through float())",
    _G + "_convex_hull__mutmut_9": "two distinct points through the monotone chain give the "
    "same two points (lower[:-1] + upper[:-1] = [p0, p1])",
    _G + "_convex_hull__mutmut_16": _DTYPE + " (a list of float tuples, or empty: float64)",
    _G + "_convex_hull__mutmut_18": _DTYPE + " (a list of float tuples, or empty: float64)",
    _G + "_convex_hull__mutmut_20": "reshape(-2, 2): NumPy treats any negative size as 'infer'",
    _G + "_convex_hull__mutmut_73": _DTYPE + " (a list of float tuples)",
    _G + "_convex_hull__mutmut_75": _DTYPE + " (a list of float tuples)",
    _G + "_polygon_margin__mutmut_3": _DTYPE + " (p meets float arrays at once)",
    _G + "_polygon_margin__mutmut_5": _DTYPE + " (p meets float arrays at once)",
    _G + "_polygon_margin__mutmut_10": 'float("NAN") is the same NaN as float("nan")',
    _B + "__cardinal__mutmut_6": _KNOT3,
    _B + "__cardinal__mutmut_12": _KNOT3 + "; at |x| = 2 every derivative order is 0 or a jump",
    _B + "__cardinal__mutmut_7": "the outer piece is assigned after the inner one and "
    "overrides it on 1 <= |x| < 2, so widening `inner` changes nothing",
    _B + "__cardinal__mutmut_16": _DTYPE,
    _B + "__cardinal__mutmut_18": _DTYPE,
    _S + "_local__mutmut_4": _DTYPE,
    _S + "_local__mutmut_6": _DTYPE,
    _S + "_local__mutmut_19": "< vs <= at exactly t0 - tol: differs on one float only",
    _S + "_local__mutmut_22": "> vs >= at exactly t1 + tol: differs on one float only",
    _S + "basis__mutmut_9": "float segment indices: i - 1 is the same number and SciPy casts "
    "float column indices of the COO triplets to int",
    _S + "basis__mutmut_20": _ZERO,
    _S + "basis__mutmut_30": _ZERO,
    _S + "evaluate__mutmut_7": _DTYPE,
    _S + "evaluate__mutmut_9": _DTYPE,
    _S + "fit__mutmut_4": _DTYPE,
    _S + "fit__mutmut_6": _DTYPE,
    _S + "fit__mutmut_16": "reshape(n, -2): NumPy treats any negative size as 'infer'",
    _S + "fit__mutmut_53": "the value put in place of NaN has weight 0, so it never counts",
    _S + "fit__mutmut_58": "G2 computed also when roughness = 0: multiplied by 0",
    _S + "fit__mutmut_61": "G2 computed also when roughness = 0: multiplied by 0",
    _S + "fit__mutmut_63": "with roughness = 0 the placeholder (0 or 1) is multiplied by 0",
    _S + "_local__mutmut_29": "times past t1 by less than the 1e-9 s tolerance evaluated "
    "unclipped: the values move by O(1e-9 / h) relative, inside every tolerance",
    _S + "fit__mutmut_31": _DTYPE,
    _S + "fit__mutmut_33": _DTYPE,
    _S + "fit__mutmut_35": "reshape(n, -2): NumPy treats any negative size as 'infer'",
    _S + "fit__mutmut_70": "the 1e-12 ridge only keeps rank-deficient systems solvable; its "
    "sign moves coefficients by O(1e-12) relative, below every test tolerance and any use",
    _R + "_read_text_file__mutmut_11": '"UTF-8" and "utf-8" name the same codec',
    _R + "__mask_bad_values__mutmut_14": _NEG,
    _R + "__mask_bad_values__mutmut_26": _NEG,
    _R + "__mask_bad_values__mutmut_60": _NEG,
    _R + "_read_mot__mutmut_92": _NROWS,
    _R + "_read_mot__mutmut_94": _NROWS,
    _R + "_read_mot__mutmut_97": _NROWS,
    _R + "_read_mot__mutmut_98": _NROWS,
    _R + "_read_mot__mutmut_99": _NROWS,
    _R + "_read_mot__mutmut_100": _NOT_DIGITS,
    _R + "_read_mot__mutmut_110": "> vs >= inside `int(n_rows) != len(linenos)`: equal counts "
    "never get there",
    _R + "__mot_column_names__mutmut_35": _NOTHING,
    _R + "__mot_column_names__mutmut_37": _NOTHING,
    _R + "__mot_column_names__mutmut_38": _NOTHING,
    _R + "__mot_rows__mutmut_28": "< vs <= inside `len(cells) != ncol`: equal counts never get "
    "there",
    _R + "__mot_rows__mutmut_66": _DTYPE + _CELLS,
    _R + "__mot_rows__mutmut_68": _DTYPE + _CELLS,
    _R + "__mot_to_radians__mutmut_10": "errstate(invalid=None) keeps the current setting, and "
    "nothing inside sets 'invalid': infinities are masked before, NaN passes abs and nanmax "
    "(fmax with initial 0) silently",
    _R + "__mot_to_radians__mutmut_22": "initial 1.0 instead of 0.0 in the max of |rotation|: "
    "1 < 2 pi, so the comparison with MAX_RADIANS is the same",
    _R + "__mot_to_radians__mutmut_27": _STRICT,
    _R + "__mot_to_radians__mutmut_30": _STRICT,
    _R + "__mot_to_radians__mutmut_32": _STRICT,
    _R + "_read_trc__mutmut_24": "read_text uses universal newlines: a '\\r' line end is "
    "already '\\n', so the text never ends with '\\r'",
    _R + "_read_trc__mutmut_50": _DTYPE + _CELLS,
    _R + "_read_trc__mutmut_52": _DTYPE + _CELLS,
    _R + "_read_trc__mutmut_91": _NOT_DIGITS,
    _R + "__trc_header__mutmut_39": "zip(strict=None) is zip(strict=False)",
    _R + "__trc_header__mutmut_42": "zip() without strict is zip(strict=False)",
    _R + "_read_c3d__mutmut_34": _DTYPE + " (ezc3d's points are float64)",
    _R + "_read_c3d__mutmut_36": _DTYPE + " (ezc3d's points are float64)",
    _R + "_read_c3d__mutmut_71": "the default 'MM' is lower-cased on the next line",
    _R + "_read_c3d__mutmut_79": "the default 'MM' is lower-cased on the same line",
    _R + "_read_c3d__mutmut_154": "np.size(None) is 1: the residual test also runs on empty "
    "residuals, (1, M, 0) since M > 0 is checked above, whose slice ORs an empty mask",
    _R + "_read_c3d__mutmut_158": _DTYPE + " (ezc3d's residuals are float64)",
    _R + "_read_c3d__mutmut_160": _DTYPE + " (ezc3d's residuals are float64)",
    _R + "_read_c3d__mutmut_164": "assigning None into a float array stores NaN",
    "casretarget.fpca.analysis.xǁMultivariateFPCAǁtransform__mutmut_15": _DTYPE
    + " (_as_coefficients converts to float on the next line)",
    "casretarget.fpca.analysis.xǁMultivariateFPCAǁtransform__mutmut_17": _DTYPE
    + " (_as_coefficients converts to float on the next line)",
    "casretarget.fpca.analysis.xǁMultivariateFPCAǁfit__mutmut_45": "svd(full_matrices=None): None "
    "is falsy like False",
    "casretarget.fpca.analysis.xǁMultivariateFPCAǁfit__mutmut_47": "full instead of reduced SVD: "
    "the first min(N, P) >= k_max singular triplets, the only ones kept, are the same (signs are "
    "fixed after)",
    "casretarget.fpca.analysis.xǁMultivariateFPCAǁfit__mutmut_48": "full instead of reduced SVD: "
    "the first min(N, P) >= k_max singular triplets, the only ones kept, are the same (signs are "
    "fixed after)",
    "casretarget.fpca.analysis.xǁMultivariateFPCAǁfit__mutmut_88": _NEG,
    "casretarget.fpca.analysis.xǁMultivariateFPCAǁfit__mutmut_98": "sign is never 0 (each row of "
    "vt is a unit vector, its largest |entry| is > 0), so this guard never fires",
    "casretarget.fpca.analysis.xǁMultivariateFPCAǁfit__mutmut_100": "sign is never 0 (each row of "
    "vt is a unit vector, its largest |entry| is > 0), so this guard never fires",
    "casretarget.fpca.analysis.xǁMultivariateFPCAǁfit__mutmut_101": "sign is never 0 (each row of "
    "vt is a unit vector, its largest |entry| is > 0), so this guard never fires",
    "casretarget.fpca.analysis.xǁMultivariateFPCAǁfit__mutmut_103": "dividing by sign = +-1 is "
    "multiplying by it",
    "casretarget.fpca.analysis.xǁMultivariateFPCAǁfit__mutmut_105": "dividing by sign = +-1 is "
    "multiplying by it",
    "casretarget.fpca.analysis.xǁMultivariateFPCAǁtransform__mutmut_42": "einsum subscripts in "
    "upper case: NumPy takes A-Z as labels like a-z, the same contraction",
    "casretarget.fpca.analysis.xǁMultivariateFPCAǁtransform__mutmut_51": "einsum subscripts in "
    "upper case: NumPy takes A-Z as labels like a-z, the same contraction",
    "casretarget.fpca.analysis.xǁMultivariateFPCAǁinverse_transform__mutmut_52": "einsum "
    "subscripts in upper case: NumPy takes A-Z as labels like a-z, the same contraction",
    "casretarget.fpca.analysis.xǁMultivariateFPCAǁ_weights__mutmut_14": "einsum subscripts in "
    "upper case: NumPy takes A-Z as labels like a-z, the same contraction",
    "casretarget.fpca.analysis.xǁMultivariateFPCAǁ_whiten__mutmut_9": "einsum subscripts in upper "
    "case: NumPy takes A-Z as labels like a-z, the same contraction",
    "casretarget.fpca.analysis.xǁMultivariateFPCAǁ_whiten__mutmut_18": _NEG,
    "casretarget.fpca.analysis.xǁMultivariateFPCAǁ_unwhiten__mutmut_23": _NEG,
    "casretarget.fpca.analysis.xǁMultivariateFPCAǁ_unwhiten__mutmut_27": "lower=None is falsy "
    "like lower=False",
    "casretarget.fpca.analysis.xǁMultivariateFPCAǁ_unwhiten__mutmut_30": "lower=False is "
    "solve_triangular's default",
    "casretarget.fpca.analysis.x_nearest_centroid_loo_accuracy__mutmut_34": "astype(None) is "
    "astype(float64), NumPy's default dtype",
    "casretarget.fpca.analysis.x_nearest_centroid_loo_accuracy__mutmut_38": "bincount without "
    "minlength: every class occurs in idx, so it has len(classes) entries anyway",
    "casretarget.fpca.analysis.x_loo_refit_nearest_centroid_accuracy__mutmut_3": _DTYPE
    + " (fit() and transform() convert the motions they get)",
    "casretarget.fpca.analysis.x_loo_refit_nearest_centroid_accuracy__mutmut_5": _DTYPE
    + " (fit() and transform() convert the motions they get)",
    "casretarget.fpca.analysis.x_loo_refit_nearest_centroid_accuracy__mutmut_66": "valid[k] = None "
    "instead of False: it is only read as a truth value",
    "casretarget.fpca.analysis.x_fisher_ratio__mutmut_44": 'float("INF") is float("inf")',
}
STATUSES = ("killed", "survived", "timeout")


def scratch_copy(dest: Path) -> None:
    """The tracked files of the repository (without results/) copied to ``dest``."""
    files = subprocess.run(
        ["git", "-C", str(ROOT), "ls-files"], capture_output=True, text=True, check=True
    ).stdout.splitlines()
    for rel in files:
        if rel.startswith("results/") or not (ROOT / rel).is_file():
            continue
        (dest / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, dest / rel)


def configure(dest: Path, module: str, tests: list[str]) -> None:
    """Append the ``[mutmut]`` section: mutate ``casretarget/<module>``, run ``tests``."""
    lines = [
        "",
        "[mutmut]",
        "source_paths = casretarget",
        f"only_mutate = casretarget/{module}",
        "pytest_add_cli_args_test_selection =",
        *(f"    {t}" for t in tests),
        "",
    ]
    with open(dest / "setup.cfg", "a") as f:
        f.write("\n".join(lines))


def mutant_functions(mutated_source: str) -> dict[str, str]:
    """Source of every function in mutmut's mutated module (``mutants/...``), by name: each
    mutant is a copy of its function named ``<function>__mutmut_<k>`` next to the original
    ``<function>__mutmut_orig``."""
    lines = mutated_source.splitlines()
    out = {}
    for n in ast.walk(ast.parse(mutated_source)):
        if isinstance(n, ast.FunctionDef) and n.end_lineno is not None:
            out[n.name] = "\n".join(lines[n.lineno - 1 : n.end_lineno])
    return out


def mutant_diff(funcs: dict[str, str], name: str) -> str:
    """The lines a mutant changes (faster than one ``mutmut show`` process per mutant)."""
    short = name.rsplit(".", 1)[-1]
    base = short.rsplit("__mutmut_", 1)[0] + "__mutmut_orig"
    if base not in funcs or short not in funcs:
        return f"(source of {short} not found)"
    a = funcs[base].replace(base, "f", 1).splitlines()  # same name, so the def lines compare
    b = funcs[short].replace(short, "f", 1).splitlines()
    diff = difflib.unified_diff(a, b, lineterm="", n=0)
    return "\n".join(x for x in diff if not x.startswith(("---", "+++", "@@")))


def run_module(module: str, tests: list[str], children: int, keep: Path | None) -> dict:
    """Run mutmut on one module in a scratch copy; its counts and survivors' diffs."""
    tmp = Path(tempfile.mkdtemp(prefix="casretarget-mutation-"))
    try:
        scratch_copy(tmp)
        for t in tests:  # the working tree's tests, committed or not
            shutil.copy2(ROOT / t, tmp / t)
        configure(tmp, module, tests)
        env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        t0 = time.perf_counter()
        run = subprocess.run(
            [str(MUTMUT), "run", "--max-children", str(children)],
            cwd=tmp,
            env=env,
            capture_output=True,
            text=True,
        )
        wall = time.perf_counter() - t0
        if run.returncode != 0:
            tail = (run.stdout + run.stderr)[-2000:]
            raise RuntimeError(f"mutmut run failed on {module}:\n{tail}")
        res = subprocess.run(
            [str(MUTMUT), "results", "--all", "true"],
            cwd=tmp,
            env=env,
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        status = dict(
            (m.group(1), m.group(2).strip())
            for m in re.finditer(r"^\s*(\S+): (.+)$", res, re.MULTILINE)
        )
        funcs = mutant_functions((tmp / "mutants" / "casretarget" / module).read_text())
        diffs = {n: mutant_diff(funcs, n) for n, st in status.items() if st == "survived"}
        if keep is not None:
            shutil.copytree(tmp / "mutants", keep / module.replace("/", "_"), dirs_exist_ok=True)
        return {"module": module, "tests": tests, "status": status, "diffs": diffs, "wall_s": wall}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def summary(r: dict) -> dict:
    """One CSV row of a module's result."""
    st = list(r["status"].values())
    surv = [n for n, s in r["status"].items() if s == "survived"]
    equiv = [n for n in surv if n in EQUIVALENT]
    n = len(st)
    return {
        "module": f"casretarget/{r['module']}",
        "tests": " ".join(r["tests"]),
        "mutants": n,
        "killed": st.count("killed"),
        "survived": len(surv),
        "timeout": st.count("timeout"),
        "other": sum(s not in STATUSES for s in st),
        "survived_pct": round(100.0 * len(surv) / n, 1) if n else 0.0,
        "equivalent": len(equiv),
        "unjustified": len(surv) - len(equiv),
        "wall_s": round(r["wall_s"], 1),
    }


def write_report(results: list[dict], out: Path, argv: list[str], run_cmd: str = "") -> None:
    """``mutation.csv``, ``mutation.md`` and the raw ``mutation.json`` (every mutant's status,
    survivors' diffs; + provenance sidecars) in ``out``."""
    rows = [summary(r) for r in results]
    out.mkdir(parents=True, exist_ok=True)
    run_cmd = run_cmd or provenance.command(__file__, argv)
    raw = {"command": run_cmd, "results": results}
    commands = list(dict.fromkeys(r.get("command", run_cmd) for r in results))
    (out / "mutation.json").write_text(json.dumps(raw, indent=1, ensure_ascii=False) + "\n")
    with open(out / "mutation.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    cols = ["module", "mutants", "killed", "survived", "timeout", "other", "survived_pct"]
    cols += ["equivalent", "unjustified"]
    md = [
        "# Mutation testing (mutmut)",
        "",
        "Commands: " + ", ".join(f"`{c}`" for c in commands) + " (see the module docstring;"
        " each module's own command and commit are in mutation.json).",
        "Target: at most 10 % survivors per module, each killed or justified as equivalent.",
        "",
        "| " + " | ".join(cols) + " | tests |",
        "|" + "---|" * (len(cols) + 1),
    ]
    md += ["| " + " | ".join(str(r[c]) for c in cols) + f" | {r['tests']} |" for r in rows]
    for r in results:
        if not r["diffs"]:
            continue
        md += ["", f"## Survivors in casretarget/{r['module']}", ""]
        for name, diff in r["diffs"].items():
            why = EQUIVALENT.get(name, "NOT JUSTIFIED: needs a test")
            md += [f"### `{name}`", "", f"Equivalent: {why}", "", "```diff", diff, "```", ""]
    (out / "mutation.md").write_text("\n".join(md) + "\n")
    for name in ("mutation.csv", "mutation.md", "mutation.json"):
        provenance.stamp(out / name, __file__, argv, mutmut=_mutmut_version())


def merge_results(results: list[dict], previous: Path) -> list[dict]:
    """``results`` after the modules of ``previous`` (a mutation.json) that they do not
    re-run; each kept result carries its own command (the file's, if it had none)."""
    if not previous.is_file():
        return results
    done = {r["module"] for r in results}
    old = json.loads(previous.read_text())
    for r in old["results"]:
        r.setdefault("command", old["command"])
    return [r for r in old["results"] if r["module"] not in done] + results


def _mutmut_version() -> str:
    out = subprocess.run([str(MUTMUT), "--version"], capture_output=True, text=True)
    return out.stdout.strip() or "unknown"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("modules", nargs="*", default=DEFAULT_MODULES, help="under casretarget/")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "bench")
    ap.add_argument("--children", type=int, default=1, help="parallel mutmut workers")
    ap.add_argument("--keep", type=Path, help="copy mutmut's mutants/ folders here")
    ap.add_argument("--list", action="store_true", help="print the modules and their tests")
    ap.add_argument(
        "--merge",
        action="store_true",
        help="keep the other modules' results of <out>/mutation.json (each with its command)",
    )
    ap.add_argument(
        "--rewrite",
        action="store_true",
        help="rewrite mutation.md/csv from <out>/mutation.json with the current EQUIVALENT list",
    )
    a = ap.parse_args(argv)
    if a.list:
        for m, t in MODULE_TESTS.items():
            print(f"{m}: {' '.join(t)}")
        return 0
    if a.rewrite:
        raw = json.loads((a.out / "mutation.json").read_text())
        write_report(raw["results"], a.out, argv, raw["command"])
        print(f"rewrote {a.out / 'mutation.csv'} and {a.out / 'mutation.md'}")
        return 0
    bad = [m for m in a.modules if m not in MODULE_TESTS]
    if bad:
        ap.error(f"unknown module {bad[0]!r}; valid: {', '.join(MODULE_TESTS)}")
    if not MUTMUT.is_file():
        ap.error(f"mutmut not found next to {sys.executable}: pip install mutmut")
    results = []
    for m in a.modules:
        print(f"{m}: mutating ({' '.join(MODULE_TESTS[m])}) ...", flush=True)
        r = run_module(m, MODULE_TESTS[m], a.children, a.keep)
        s = summary(r)
        print(
            f"  {s['mutants']} mutants: {s['killed']} killed, {s['survived']} survived "
            f"({s['survived_pct']} %), {s['timeout']} timeout, {s['wall_s']} s",
            flush=True,
        )
        r["command"] = provenance.command(__file__, argv)
        r["commit"] = provenance.commit()
        results.append(r)
    if a.merge:
        results = merge_results(results, a.out / "mutation.json")
    write_report(results, a.out, argv)
    print(f"wrote {a.out / 'mutation.csv'} and {a.out / 'mutation.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
