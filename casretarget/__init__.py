"""casretarget: human motion capture to feasible humanoid robot motions.

The subpackages are the pipeline's stages, each importing only from the ones before it
(``tests/test_layout.py`` enforces the order):

1. :mod:`casretarget.base`: errors, field validation, YAML, atomic writes, data paths, the
   B-spline basis, the trajectory table, the motion container, polygon geometry;
2. :mod:`casretarget.io`: mocap readers (incl. :mod:`casretarget.io.bvh`), motion
   operations (resampling, slow-down, repetitions), synthetic input, human keypoints from
   markers (:mod:`casretarget.io.keypoints`);
3. :mod:`casretarget.robots`: robot model, joint maps, keypoint IK
   (:mod:`casretarget.robots.keypoint_ik`), symbolic kinematics, MuJoCo model;
4. :mod:`casretarget.config`: the problem file schema;
5. :mod:`casretarget.smoothing`: constraint terms, the NLP builder, derivative assembly,
   solvers;
6. :mod:`casretarget.check`: the independent evaluation and the MuJoCo simulation check;
7. :mod:`casretarget.output`: rerun recording and figures;
8. :mod:`casretarget.pipeline` (the ``run`` pipeline), :mod:`casretarget.sweep`,
   :mod:`casretarget.peers` (per-frame IK baselines);
9. :mod:`casretarget.fpca`: functional PCA, alignment, the smoothing cache, the ``fpca``
   command; then :mod:`casretarget.cli`.

The names in ``__all__`` are the public API; they are imported on first use so that
``import casretarget`` stays cheap (the CLI starts without loading rerun or MuJoCo).
"""

from __future__ import annotations

import importlib
import os as _os
from typing import TYPE_CHECKING, Any

# MUMPS (inside Ipopt) spins OpenMP threads that cost more system time than they save on
# these KKT systems (measured: 2x slower linear solves with 2 threads); users may override.
_os.environ.setdefault("OMP_NUM_THREADS", "1")

__version__ = "0.1.0"

# public name -> module that defines it
_API = {
    "CasretargetError": "casretarget.base.errors",
    "ConfigError": "casretarget.base.errors",
    "DataError": "casretarget.base.errors",
    "RobotError": "casretarget.base.errors",
    "SolverError": "casretarget.base.errors",
    "UniformCubicBSpline": "casretarget.base.bspline",
    "Trajectory": "casretarget.base.trajectory",
    "Motion": "casretarget.base.motion",
    "read_motion": "casretarget.io.readers",
    "keypoints_from_markers": "casretarget.io.keypoints",
    "keypoints_from_bvh": "casretarget.io.bvh",
    "keypoints_to_joints": "casretarget.robots.keypoint_ik",
    "Robot": "casretarget.robots.model",
    "load_robot": "casretarget.robots.model",
    "JointMap": "casretarget.robots.joint_map",
    "Problem": "casretarget.config.problem",
    "load_problem": "casretarget.config.problem",
    "build_nlp": "casretarget.smoothing.nlp",
    "SolveResult": "casretarget.smoothing.solvers",
    "solve": "casretarget.smoothing.solvers",
    "max_violation": "casretarget.check.evaluation",
    "simulate": "casretarget.check.simulate",
    "SimulationResult": "casretarget.check.simulate",
    "SmoothingResult": "casretarget.pipeline",
    "smooth": "casretarget.pipeline",
    "run": "casretarget.pipeline",
    "MultivariateFPCA": "casretarget.fpca.analysis",
    "synthesize": "casretarget.fpca.analysis",
    "run_fpca": "casretarget.fpca.pipeline",
}

__all__ = [
    "__version__",
    "CasretargetError",
    "ConfigError",
    "DataError",
    "RobotError",
    "SolverError",
    "UniformCubicBSpline",
    "Trajectory",
    "Motion",
    "read_motion",
    "keypoints_from_markers",
    "keypoints_from_bvh",
    "keypoints_to_joints",
    "Robot",
    "load_robot",
    "JointMap",
    "Problem",
    "load_problem",
    "build_nlp",
    "SolveResult",
    "solve",
    "max_violation",
    "simulate",
    "SimulationResult",
    "SmoothingResult",
    "smooth",
    "run",
    "MultivariateFPCA",
    "synthesize",
    "run_fpca",
]

if TYPE_CHECKING:  # pragma: no cover - for type checkers and IDEs only
    from casretarget.base.bspline import UniformCubicBSpline
    from casretarget.base.errors import (
        CasretargetError,
        ConfigError,
        DataError,
        RobotError,
        SolverError,
    )
    from casretarget.base.motion import Motion
    from casretarget.base.trajectory import Trajectory
    from casretarget.check.evaluation import max_violation
    from casretarget.check.simulate import SimulationResult, simulate
    from casretarget.config.problem import Problem, load_problem
    from casretarget.fpca.analysis import MultivariateFPCA, synthesize
    from casretarget.fpca.pipeline import run_fpca
    from casretarget.io.bvh import keypoints_from_bvh
    from casretarget.io.keypoints import keypoints_from_markers
    from casretarget.io.readers import read_motion
    from casretarget.pipeline import SmoothingResult, run, smooth
    from casretarget.robots.joint_map import JointMap
    from casretarget.robots.keypoint_ik import keypoints_to_joints
    from casretarget.robots.model import Robot, load_robot
    from casretarget.smoothing.nlp import build_nlp
    from casretarget.smoothing.solvers import SolveResult, solve


def __getattr__(name: str) -> Any:
    """Import a public name on first use (PEP 562)."""
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'casretarget' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
