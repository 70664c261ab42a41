"""casretarget: human motion capture to feasible humanoid robot motions.

Pipeline: read a recording (:mod:`casretarget.readers`), map it onto robot joints
(:mod:`casretarget.joint_map`), fit B-spline joint trajectories under contact and balance
constraints (:mod:`casretarget.smoothing`), check them in MuJoCo
(:mod:`casretarget.simulate`), record everything to rerun (:mod:`casretarget.recording`),
and build a functional-PCA motion space to synthesise new motions (:mod:`casretarget.fpca`).
"""

__version__ = "0.1.0"
