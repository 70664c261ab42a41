"""Joint maps: from human (OpenSim) coordinates to robot joint targets.

A joint map is a YAML file (built-ins in ``casretarget/joint_maps/``)::

    robot: g1                 # optional: the robot the map is written for
    held_weight: 0.1          # optional: weight of joints that only hold a value
    joints:
      right_knee_joint: {source: knee_angle_r, sign: 1, offset: 0.0, scale: 1.0}
      left_elbow_joint: {value: 0.9}

Each robot joint is either **mapped**, ``q = offset + sign * scale * source`` [rad] with
``sign`` +1 or -1, ``offset`` [rad] (default 0), ``scale`` [-] (default 1), or **fixed**,
``q = value`` [rad]. Robot joints not in the map hold the robot's standing value.

Tracking weights (:attr:`MappedMotion.weights`): mapped joints get ``weight`` (default 1)
where the source sample exists and 0 where it is missing (NaN); fixed and unmapped
("held") joints get ``held_weight`` (default 0.1, per-joint ``weight`` overrides for fixed
joints), so a retargeting solver may move them to satisfy contacts and balance.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from casretarget.base import fields as cf
from casretarget.base.errors import ConfigError, unknown_name
from casretarget.base.fields import Where
from casretarget.base.motion import Motion
from casretarget.base.yaml_io import read_yaml
from casretarget.io.motion_ops import OPENSIM_TO_ROBOT, PELVIS_TRANSLATIONS
from casretarget.robots.model import Robot

JOINT_MAPS_DIR = Path(__file__).parent / "joint_maps"
MAPPED_KEYS = ("source", "sign", "offset", "scale", "weight")
FIXED_KEYS = ("value", "weight")
PELVIS_ROTATIONS = ("pelvis_tilt", "pelvis_list", "pelvis_rotation")
DEFAULT_HELD_WEIGHT = 0.1


def builtin_joint_maps() -> list[str]:
    """Names of the joint maps shipped with the package."""
    return sorted(p.stem for p in JOINT_MAPS_DIR.glob("*.yaml"))


@dataclass
class JointRule:
    """How one robot joint is obtained.

    Attributes:
        joint: Robot joint name.
        source: Source coordinate name, or ``None`` for a fixed joint.
        sign: +1 or -1 [-].
        offset: Added after sign and scale [rad].
        scale: Multiplies the source [-].
        value: Fixed value [rad] (fixed joints only).
        weight: Tracking weight [-] (``None``: 1 for mapped, ``held_weight`` for fixed).
    """

    joint: str
    source: str | None = None
    sign: float = 1.0
    offset: float = 0.0
    scale: float = 1.0
    value: float | None = None
    weight: float | None = None

    @property
    def is_fixed(self) -> bool:
        """Whether the joint holds a fixed value."""
        return self.source is None


@dataclass
class MappedMotion:
    """Robot joint targets from a human motion.

    Attributes:
        time: Sample times (N,) [s].
        joint_names: Robot actuated joints, in robot order (N_J).
        joints: Joint targets (N, N_J) [rad]; NaN where the source sample is missing.
        weights: Tracking weights (N, N_J) [-]: 1 (or the rule's weight) for mapped joints
            with data, 0 where the source is missing, ``held_weight`` for held joints.
        mapped: Which joints follow a source coordinate (N_J,) [bool].
        pelvis: Pelvis position (N, 3) [m] in the robot frame (x forward, y left, z up) from
            ``pelvis_tx/ty/tz``, or ``None`` if the motion has none.
        pelvis_quat: Pelvis orientation (N, 4) quaternion ``[qx qy qz qw]`` in the robot
            frame from ``pelvis_tilt/list/rotation`` (OpenSim Z-X-Y body-fixed sequence), or
            ``None``.
        source: The motion's source.
        landmark_time: The motion's landmark time [s] or ``None``.
        meta: The motion's metadata plus ``joint_map`` (map file) and ``robot``.
    """

    time: np.ndarray
    joint_names: list[str]
    joints: np.ndarray
    weights: np.ndarray
    mapped: np.ndarray
    pelvis: np.ndarray | None = None
    pelvis_quat: np.ndarray | None = None
    source: str = ""
    landmark_time: float | None = None
    meta: dict = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        """Number of samples N."""
        return int(self.time.size)

    def joint(self, name: str) -> np.ndarray:
        """Targets of one joint (N,) [rad] (error lists valid names)."""
        if name not in self.joint_names:
            raise ConfigError(unknown_name("joint", name, self.joint_names, "mapped motion"))
        return self.joints[:, self.joint_names.index(name)]

    def limit_violations(self, robot, tol: float = 0.0) -> list[dict]:
        """Samples outside the robot's joint limits.

        Args:
            robot: The :class:`~casretarget.robots.model.Robot` (``q_min``, ``q_max`` [rad]).
            tol: Allowed excess [rad].

        Returns:
            One dict per violating joint: ``joint``, ``n_samples`` (count outside),
            ``max_excess_rad`` (largest distance beyond the limit [rad]), ``first_time_s``
            (time of the first violating sample [s]), ``limit`` (``"min"``, ``"max"`` or
            ``"both"``). NaN samples are ignored.
        """
        if list(robot.joint_names) != list(self.joint_names):
            raise ConfigError(
                f"limit_violations: robot {robot.name} joints differ from the mapped motion's"
            )
        out = []
        with np.errstate(invalid="ignore"):
            below = robot.q_min[None, :] - self.joints
            above = self.joints - robot.q_max[None, :]
        for j, name in enumerate(self.joint_names):
            lo = np.nan_to_num(below[:, j], nan=-np.inf) > tol
            hi = np.nan_to_num(above[:, j], nan=-np.inf) > tol
            bad = lo | hi
            if not bad.any():
                continue
            excess = np.fmax(np.where(lo, below[:, j], 0.0), np.where(hi, above[:, j], 0.0))
            out.append(
                {
                    "joint": name,
                    "n_samples": int(bad.sum()),
                    "max_excess_rad": float(np.max(excess[bad])),
                    "first_time_s": float(self.time[np.flatnonzero(bad)[0]]),
                    "limit": "both" if lo.any() and hi.any() else ("min" if lo.any() else "max"),
                }
            )
        return out


@dataclass
class JointMap:
    """A human-to-robot joint map (see the module docstring for the YAML form).

    Attributes:
        name: Map name (file stem).
        path: The YAML file.
        rules: One :class:`JointRule` per robot joint named in the map.
        robot: Robot the map is written for, or ``None``.
        held_weight: Weight of held joints (fixed or unmapped) [-].
        description: Free text.
    """

    name: str
    path: Path
    rules: dict[str, JointRule]
    robot: str | None = None
    held_weight: float = DEFAULT_HELD_WEIGHT
    description: str = ""

    @classmethod
    def load(cls, name_or_path: str | Path) -> JointMap:
        """Load a built-in map by name (``g1_opensim``, ``talos_opensim``) or a YAML path.

        Raises:
            ConfigError: Unknown name (lists built-ins), malformed file or field (names the
                file and the joint).
        """
        p = Path(name_or_path)
        if p.suffix in (".yaml", ".yml"):
            return cls.from_dict(read_yaml(p, "joint map"), p)
        if str(name_or_path) not in builtin_joint_maps():
            raise ConfigError(
                unknown_name("joint map", str(name_or_path), builtin_joint_maps())
                + " or a path to a joint map .yaml"
            )
        p = JOINT_MAPS_DIR / f"{name_or_path}.yaml"
        return cls.from_dict(read_yaml(p, "joint map"), p)

    @classmethod
    def from_dict(cls, cfg, path: str | Path = "<dict>") -> JointMap:
        """Build a map from its parsed YAML content (``path`` is used in messages).

        Raises:
            ConfigError: ``<file>: joints.<joint>.<key>: <what is wrong>`` (one line).
        """
        path = Path(path)
        where = Where(str(path))
        if not isinstance(cfg, dict):
            raise where.error("a joint map must be a mapping with a 'joints' field")
        cf.check_keys(cfg, ("robot", "held_weight", "description", "joints"), where)
        joints = cfg.get("joints")
        if not isinstance(joints, dict) or not joints:
            raise where.at("joints").error("must be a non-empty mapping of robot joints")
        held = cf.number(cfg, "held_weight", where, default=DEFAULT_HELD_WEIGHT, ge=0)
        rules = {}
        for jn, spec in joints.items():
            if not isinstance(jn, str):
                raise where.at("joints").error(f"keys must be robot joint names, got {jn!r}")
            w = where.at("joints").at(jn)
            if not isinstance(spec, dict):
                raise w.error("expected {source: <coordinate>, ...} or {value: <rad>}")
            if ("source" in spec) == ("value" in spec):
                raise w.error("give exactly one of 'source' or 'value'")
            cf.check_keys(spec, MAPPED_KEYS if "source" in spec else FIXED_KEYS, w)
            weight = cf.number(spec, "weight", w, default=None, ge=0)
            if "value" in spec:
                rules[jn] = JointRule(jn, value=cf.number(spec, "value", w), weight=weight)
                continue
            source = cf.string(spec, "source", w)
            sign = cf.number(spec, "sign", w, default=1.0)
            if sign not in (1.0, -1.0):
                raise w.at("sign").error(f"must be +1 or -1, got {spec.get('sign')!r}")
            rules[jn] = JointRule(
                jn,
                source=source,
                sign=sign,
                offset=cf.number(spec, "offset", w, default=0.0),
                scale=cf.number(spec, "scale", w, default=1.0),
                weight=weight,
            )
        robot = cf.string(cfg, "robot", where, default=None)
        return cls(
            path.stem,
            path,
            rules,
            robot,
            held,
            cf.string(cfg, "description", where, default="", nonempty=False),
        )

    @property
    def sources(self) -> list[str]:
        """Source coordinates used by the map."""
        return sorted({r.source for r in self.rules.values() if r.source is not None})

    def validate(self, robot, motion: Motion | None = None) -> None:
        """Check the map against a robot (and optionally a motion) before using it.

        Raises:
            ConfigError: Map written for another robot, unknown robot joint (lists the
                robot's joints), fixed value outside the joint limits, or a source
                coordinate the motion lacks (lists the motion's coordinates); the message
                names the map file and the field (``joints.<joint>.source``).
        """
        where = Where(str(self.path))
        if self.robot is not None and self.robot != robot.name:
            raise where.at("robot").error(
                f"joint map is for robot {self.robot!r}, not {robot.name!r}"
            )
        for jn, rule in self.rules.items():
            w = where.at("joints")
            if jn not in robot.joint_names:
                raise ConfigError(
                    unknown_name(f"{robot.name} joint", jn, robot.joint_names, str(w))
                )
            if rule.is_fixed:
                j = robot.joint_names.index(jn)
                if not robot.q_min[j] <= rule.value <= robot.q_max[j]:
                    raise (
                        w.at(jn)
                        .at("value")
                        .error(
                            f"{rule.value} rad outside the limits "
                            f"[{robot.q_min[j]:.4f}, {robot.q_max[j]:.4f}] rad"
                        )
                    )
        if motion is not None:
            for jn, rule in self.rules.items():
                if rule.source is not None and not motion.has_coordinate(rule.source):
                    raise ConfigError(
                        unknown_name(
                            "source coordinate",
                            rule.source,
                            motion.coordinate_names,
                            f"{where.at('joints').at(jn).at('source')} "
                            f"(motion {motion.source or '?'})",
                        )
                    )

    def apply(self, motion: Motion, robot) -> MappedMotion:
        """Map a motion onto the robot's joints.

        Args:
            motion: Human motion with OpenSim coordinates [rad, m].
            robot: The :class:`~casretarget.robots.model.Robot`.

        Returns:
            The :class:`MappedMotion` (joints in robot order, see the module docstring for
            values and weights).

        Raises:
            ConfigError: See :meth:`validate`.
        """
        self.validate(robot, motion)
        n, nj = motion.n_frames, robot.n_joints
        joints = np.tile(robot.standing[7:], (n, 1)).astype(float)
        weights = np.full((n, nj), self.held_weight)
        mapped = np.zeros(nj, dtype=bool)
        for jn, rule in self.rules.items():
            j = robot.joint_names.index(jn)
            if rule.source is None:  # fixed joint
                joints[:, j] = rule.value
                if rule.weight is not None:
                    weights[:, j] = rule.weight
                continue
            x = motion.coordinate(rule.source)
            joints[:, j] = rule.offset + rule.sign * rule.scale * x
            weights[:, j] = np.where(np.isfinite(x), 1.0 if rule.weight is None else rule.weight, 0)
            mapped[j] = True
        frame = motion.meta.get("frame", "opensim")
        pelvis = quat = None
        if all(motion.has_coordinate(c) for c in PELVIS_TRANSLATIONS):
            pelvis = np.stack([motion.coordinate(c) for c in PELVIS_TRANSLATIONS], axis=1)
            if frame == "opensim":
                pelvis = pelvis @ OPENSIM_TO_ROBOT.T
        if all(motion.has_coordinate(c) for c in PELVIS_ROTATIONS):
            ang = np.stack([motion.coordinate(c) for c in PELVIS_ROTATIONS], axis=1)
            quat = np.full((n, 4), np.nan)
            ok = np.all(np.isfinite(ang), axis=1)
            if ok.any():
                r_os = Rotation.from_euler("ZXY", ang[ok]).as_matrix()  # intrinsic Z-X-Y
                c = OPENSIM_TO_ROBOT
                quat[ok] = Rotation.from_matrix(c @ r_os @ c.T).as_quat()
        return MappedMotion(
            time=motion.time.copy(),
            joint_names=list(robot.joint_names),
            joints=joints,
            weights=weights,
            mapped=mapped,
            pelvis=pelvis,
            pelvis_quat=quat,
            source=motion.source,
            landmark_time=motion.landmark_time,
            meta=dict(motion.meta, joint_map=str(self.path), robot=robot.name),
        )


def pelvis_base(robot: Robot, mapped: MappedMotion) -> np.ndarray | None:
    """Base trajectory [x y z roll pitch yaw] following the measured pelvis, scaled to the robot.

    Displacements from the first sample are scaled by robot/human pelvis height; rotations
    are applied relative to the first sample on top of the standing orientation.
    """
    if mapped.pelvis is None or not np.all(np.isfinite(mapped.pelvis[0])):
        return None
    st = robot.standing
    pel = pd.DataFrame(mapped.pelvis).interpolate(limit_direction="both").to_numpy()
    scale = st[2] / max(pel[0, 2], 1e-3)
    pos = st[:3] + (pel - pel[0]) * scale
    r_st = Rotation.from_quat(st[3:7])
    if mapped.pelvis_quat is not None and np.all(np.isfinite(mapped.pelvis_quat)):
        rq = Rotation.from_quat(mapped.pelvis_quat)
        rot = rq * rq[0].inv() * r_st
    else:
        rot = Rotation.from_quat(np.tile(st[3:7], (len(pel), 1)))
    return np.hstack([pos, rot.as_euler("xyz")])
