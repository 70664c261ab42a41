"""casretarget: human motion capture to feasible humanoid robot motions.

Pipeline: read a recording (:mod:`casretarget.readers`), map it onto robot joints
(:mod:`casretarget.joint_map`), fit B-spline joint trajectories under contact and balance
constraints (:mod:`casretarget.smoothing`), check them in MuJoCo
(:mod:`casretarget.simulate`), record everything to rerun (:mod:`casretarget.recording`),
and build a functional-PCA motion space to synthesise new motions (:mod:`casretarget.fpca`).
"""

import os as _os

# MUMPS (inside Ipopt) spins OpenMP threads that cost more system time than they save on
# these KKT systems (measured: 2x slower linear solves with 2 threads); users may override.
_os.environ.setdefault("OMP_NUM_THREADS", "1")

__version__ = "0.1.0"
