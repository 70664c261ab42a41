"""MuJoCo model of a :class:`~casretarget.robots.model.Robot`, from the same URDF as Pinocchio.

:func:`build_mujoco_model` reads ``robot.urdf_path`` (absolute mesh paths, see
:mod:`casretarget.robots.model`) with :class:`mujoco.MjSpec` and adds what a URDF cannot say:

* a ``<mujoco><compiler .../></mujoco>`` element so that fixed links stay bodies
  (``fusestatic="false"``: the foot and torso links keep their frames), visuals are kept for
  rendering (``discardvisual="false"``), absolute mesh paths are used as given
  (``strippath="false"``) and inertias come from the URDF ``<inertial>`` only
  (``inertiafromgeom="false"``: same masses as Pinocchio),
* a free joint ``root_joint`` on the root link and a floor plane at z = 0,
* one position servo per actuated joint, in ``robot.joint_names`` order:
  ``force = kp (ctrl - q) - kd qdot`` (``kp, kd`` from ``robot.gains``), clamped to
  ``+-robot.effort_max``. Setting ``ctrl = q_ref + (kd / kp) v_ref`` gives the PD law with
  velocity feed-forward ``kp (q_ref - q) + kd (v_ref - qdot)``. Each actuated joint also
  gets a rotor inertia (``armature``, :data:`DEFAULT_ARMATURE` = 0.01 kg m^2 unless the
  matching ``gains:`` rule of the robot config has an ``armature`` key): real geared
  motors have it, and it keeps stiff servos on light links stable at a 2 ms timestep. It
  changes the dynamics slightly, not the kinematics or mass distribution. URDF joint
  ``<dynamics damping friction>`` (TALOS) is kept.
* **feet-only collisions**: the robots' collision meshes overlap each other, so only the foot
  links' primitive collision geoms (G1: four spheres per foot, TALOS: one box) collide, and
  only with the floor (feet ``contype=1, conaffinity=0``, floor ``contype=0,
  conaffinity=1``, everything else ``0/0``); friction 1.0; contact ``solref`` 5 ms
  (:data:`CONTACT_SOLREF`: stiffer than MuJoCo's 20 ms default, which lets soles creep).
  Non-foot collision geoms are moved to geom group 3 (hidden by default viewers), visuals stay
  in group 1.

Joint order differs between Pinocchio and MuJoCo (TALOS: MuJoCo walks the torso branch
first), so every index is mapped **by joint name**: ``qpos_adr[i]`` / ``dof_adr[i]`` are the
MuJoCo addresses of ``robot.joint_names[i]``. MuJoCo's free-joint quaternion is ``wxyz``,
Pinocchio's is ``xyzw``: use :func:`pin_to_mj_qpos` / :func:`mj_to_pin_q`.
"""

from __future__ import annotations

import threading
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import mujoco
import numpy as np

from casretarget.base.errors import RobotError

#: Simulation defaults baked into the model (``simulate`` may override them on a copy).
DEFAULT_TIMESTEP = 0.002
FRICTION = 1.0
# Foot-floor contact time constant [s] and damping ratio. MuJoCo's default 0.02 s lets G1's
# four-sphere soles sink and roll under CoP shifts: on the real G1 squat the soles crept
# 5.1 mm (both feet backwards, growing over the squat; MuJoCo's noslip solver and elliptic
# cones did not change it, stiffer contacts did: 0.008 s -> 1.8 mm, 0.005 s -> 0.9 mm,
# 0.004 s -> 0.6 mm; friction 0.7-2.0 at 0.005 s: 0.9-1.3 mm). 0.005 s = 2.5 timesteps keeps
# MuJoCo's stability rule (time constant >= 2 timesteps) at the 2 ms step.
CONTACT_SOLREF = (0.005, 1.0)
#: Rotor inertia of every joint unless its gains rule gives ``armature`` [kg m^2].
DEFAULT_ARMATURE = 0.01
FOOT_GROUP_HIDDEN = 3

_COMPILER = {
    "discardvisual": "false",
    "fusestatic": "false",
    "strippath": "false",
    "inertiafromgeom": "false",
}
# Massless jointed links (Romeo's fingers) do not compile in MuJoCo: only then are these
# bounds set (G1 has massless fixed links that the bounds would make 4e-6 kg heavier than in
# Pinocchio).
_MASS_BOUNDS = {"boundmass": "1e-6", "boundinertia": "1e-10"}


@dataclass
class MujocoRobot:
    """A compiled MuJoCo model plus the index maps to the robot's conventions.

    Attributes:
        model: The compiled model (shared, cached: do not modify it, copy it).
        joint_names: Actuated joint names, ``robot.joint_names`` order.
        qpos_adr: (N_J,) ``qpos`` address of each joint.
        dof_adr: (N_J,) ``qvel`` address of each joint.
        actuator_ids: (N_J,) actuator of each joint (equal to ``arange(N_J)``).
        foot_geom_ids: Per side, the geoms that collide with the floor.
        foot_body_ids: Per side, the foot link body.
        torso_body_id: Body of ``robot.torso_frame`` (the "fell" tilt test).
        root_body_id: Body carrying the free joint.
        root_qpos_adr: ``qpos`` address of the free joint (``[x y z qw qx qy qz]``).
        root_dof_adr: ``qvel`` address of the free joint.
        floor_geom_id: The floor plane.
        kp, kd: (N_J,) servo gains [N m/rad], [N m s/rad].
        effort_max: (N_J,) force limits of the servos [N m] (``inf`` if unlimited).
    """

    model: mujoco.MjModel
    joint_names: list[str]
    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    actuator_ids: np.ndarray
    foot_geom_ids: dict[str, list[int]]
    foot_body_ids: dict[str, int]
    torso_body_id: int
    root_body_id: int
    root_qpos_adr: int
    root_dof_adr: int
    floor_geom_id: int
    kp: np.ndarray
    kd: np.ndarray
    effort_max: np.ndarray

    def pin_to_mj_qpos(self, q: np.ndarray, qpos: np.ndarray | None = None) -> np.ndarray:
        """MuJoCo ``qpos`` from a Pinocchio configuration ``[x y z qx qy qz qw joints]``."""
        q = np.asarray(q, float)
        out = self.model.qpos0.copy() if qpos is None else qpos
        r = self.root_qpos_adr
        out[r : r + 3] = q[:3]
        out[r + 3 : r + 7] = q[[6, 3, 4, 5]]
        out[self.qpos_adr] = q[7:]
        return out

    def mj_to_pin_q(self, qpos: np.ndarray) -> np.ndarray:
        """Pinocchio configuration from a MuJoCo ``qpos``."""
        r = self.root_qpos_adr
        return np.concatenate(
            [qpos[r : r + 3], qpos[[r + 4, r + 5, r + 6, r + 3]], qpos[self.qpos_adr]]
        )


_CACHE: dict[tuple, MujocoRobot] = {}
_LOCK = threading.Lock()


def build_mujoco_model(robot) -> MujocoRobot:
    """Build (or fetch from the per-process cache) the MuJoCo model of ``robot``.

    Args:
        robot: A :class:`~casretarget.robots.model.Robot`.

    Returns:
        The :class:`MujocoRobot`. Cached per (robot name, URDF file and text, gains, limits):
        treat ``.model`` as read-only.

    Raises:
        RobotError: The URDF does not compile in MuJoCo, a joint or foot link is missing, or a
            foot link has no collision geometry.
    """
    urdf_text = robot.urdf_path.read_text()
    key = (
        robot.name,
        str(robot.urdf_path),
        hash(urdf_text),
        np.asarray(robot.gains, float).tobytes(),
        np.asarray(robot.effort_max, float).tobytes(),
        joint_armature(robot).tobytes(),
        tuple(robot.joint_names),
        robot.soles["left"].link,
        robot.soles["right"].link,
        robot.torso_frame,
    )
    with _LOCK:
        if key not in _CACHE:
            _CACHE[key] = _build(robot, urdf_text)
        return _CACHE[key]


def joint_armature(robot) -> np.ndarray:
    """Rotor inertia added to each joint [kg m^2], ``robot.joint_names`` order.

    From the optional ``armature`` key of the first matching rule of the robot config's
    ``gains:`` list (same substring matching as kp / kd), else :data:`DEFAULT_ARMATURE`.
    """
    rules = (getattr(robot, "config", None) or {}).get("gains", []) or []
    out = np.full(len(robot.joint_names), DEFAULT_ARMATURE)
    for i, jn in enumerate(robot.joint_names):
        rule = next((r for r in rules if r.get("match", "") in jn), None)
        if rule is not None and "armature" in rule:
            out[i] = float(rule["armature"])
    return out


#: Mesh files MuJoCo reads; URDF visuals/collisions with others (COLLADA .dae: JVRC-1, Romeo,
#: iCub) are dropped from the MuJoCo model (the feet then get boxes from their soles).
MUJOCO_MESH_SUFFIXES = (".stl", ".obj", ".msh")
SOLE_BOX_HALF_HEIGHT = 0.005  # [m]


def _drop_unreadable_meshes(root: ET.Element) -> None:
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for el in list(link.findall(tag)):
                mesh = el.find("geometry/mesh")
                name = "" if mesh is None else mesh.get("filename", "")
                if mesh is not None and not name.lower().endswith(MUJOCO_MESH_SUFFIXES):
                    link.remove(el)


def _urdf_with_compiler(text: str, bound_mass: bool = False) -> str:
    root = ET.fromstring(text)
    for el in root.findall("mujoco"):
        root.remove(el)
    _drop_unreadable_meshes(root)
    mj = ET.Element("mujoco")
    ET.SubElement(mj, "compiler", {**_COMPILER, **(_MASS_BOUNDS if bound_mass else {})})
    root.insert(0, mj)
    return ET.tostring(root, encoding="unicode")


def _build(robot, urdf_text: str, bound_mass: bool = False) -> MujocoRobot:
    """Compile the MuJoCo model: URDF + free base, feet-only contacts, floor, servos."""
    spec = _spec_from_urdf(robot, urdf_text, bound_mass)
    foot_geom_names = _feet_only_collisions(robot, spec)
    _add_floor(spec)
    _add_servos(robot, spec)
    try:
        model = spec.compile()
    except Exception as e:
        if "mass and inertia of moving bodies" in str(e) and not bound_mass:
            return _build(robot, urdf_text, bound_mass=True)
        raise RobotError(f"robot {robot.name}: MuJoCo cannot compile {robot.urdf_path}: {e}") from e
    return _mujoco_robot(robot, model, foot_geom_names)


def _spec_from_urdf(robot, urdf_text: str, bound_mass: bool = False) -> mujoco.MjSpec:
    """The URDF as an editable MuJoCo spec with its options and a free root joint."""
    try:
        spec = mujoco.MjSpec.from_string(_urdf_with_compiler(urdf_text, bound_mass))
    except Exception as e:  # mujoco raises ValueError with the parser message
        raise RobotError(f"robot {robot.name}: MuJoCo cannot read {robot.urdf_path}: {e}") from e
    spec.modelname = robot.name
    spec.option.timestep = DEFAULT_TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    root = spec.worldbody.first_body()
    if root is None:
        raise RobotError(f"robot {robot.name}: URDF has no link")
    root.add_freejoint(name="root_joint")
    return spec


def _feet_only_collisions(robot, spec: mujoco.MjSpec) -> dict[str, list[str]]:
    """Keep the sole links' collision geoms (primitives if any), disable all others.

    Returns:
        Side -> names of its collision geoms.
    """
    foot_of_link = {robot.soles[side].link: side for side in ("left", "right")}
    foot_geom_names: dict[str, list[str]] = {"left": [], "right": []}
    for body in spec.bodies:
        if body.name == "world":
            continue
        geoms = list(body.geoms)
        # URDF collision geoms are the ones MuJoCo made collidable; visuals have 0/0.
        coll = [g for g in geoms if g.contype != 0 or g.conaffinity != 0]
        side = foot_of_link.get(body.name)
        chosen: set[int] = set()
        if side is not None:
            prims = {i for i, g in enumerate(coll) if g.type != mujoco.mjtGeom.mjGEOM_MESH}
            chosen = prims or set(range(len(coll)))
            if not chosen:
                coll.append(_sole_box(robot, body, side))
                chosen = {len(coll) - 1}
        for i, g in enumerate(coll):
            if i in chosen:
                g.contype, g.conaffinity = 1, 0
                g.condim = 3
                g.friction = [FRICTION, 0.005, 0.0001]
                g.solref = list(CONTACT_SOLREF)
                g.name = g.name or f"{side}_foot_{i}"
                foot_geom_names[str(side)].append(g.name)
            else:
                g.contype, g.conaffinity = 0, 0
                g.group = FOOT_GROUP_HIDDEN
    return foot_geom_names


def _sole_box(robot, body, side: str):
    """A thin box whose bottom face is the sole rectangle (for feet without primitives)."""
    sole = robot.soles[side]
    centre = sole.placement.translation + sole.placement.rotation @ [0, 0, SOLE_BOX_HALF_HEIGHT]
    return body.add_geom(
        name=f"{side}_sole_box",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[sole.length / 2, sole.width / 2, SOLE_BOX_HALF_HEIGHT],
        pos=list(map(float, centre)),
        quat=list(map(float, pin_quat_wxyz(sole.placement.rotation))),
        rgba=[0.9, 0.5, 0.1, 0.6],
        contype=1,
        conaffinity=0,
        mass=0,
    )


def pin_quat_wxyz(rotation: np.ndarray) -> np.ndarray:
    """Quaternion ``[w x y z]`` of a rotation matrix."""
    w = np.sqrt(max(1.0 + np.trace(rotation), 1e-12)) / 2
    x = (rotation[2, 1] - rotation[1, 2]) / (4 * w)
    y = (rotation[0, 2] - rotation[2, 0]) / (4 * w)
    z = (rotation[1, 0] - rotation[0, 1]) / (4 * w)
    return np.array([w, x, y, z])


def _add_floor(spec: mujoco.MjSpec) -> None:
    """The floor plane z = 0 (collides with the feet only)."""
    spec.worldbody.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0, 0, 0.05],
        contype=0,
        conaffinity=1,
        condim=3,
        friction=[FRICTION, 0.005, 0.0001],
        solref=list(CONTACT_SOLREF),
        rgba=[0.8, 0.8, 0.8, 1],
    )


def _add_servos(robot, spec: mujoco.MjSpec) -> None:
    """One position servo per joint (``robot.joint_names`` order), armature, effort limits."""
    kp, kd, effort = _servo_gains(robot)
    armature = joint_armature(robot)
    joint_names_mj = {j.name for j in spec.joints}
    for i, jn in enumerate(robot.joint_names):
        if jn not in joint_names_mj:
            raise RobotError(f"robot {robot.name}: joint {jn!r} missing in the MuJoCo model")
        act = spec.add_actuator(name=jn, target=jn, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=float(kp[i]), kv=float(kd[i]))
        spec.joint(jn).armature = float(armature[i])
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        if np.isfinite(effort[i]) and effort[i] > 0:
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.forcerange = [-float(effort[i]), float(effort[i])]
        else:
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE


def _servo_gains(robot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(kp [N m/rad], kd [N m s/rad], effort limit [N m])`` per joint."""
    gains = np.asarray(robot.gains, float)
    return gains[:, 0], gains[:, 1], np.asarray(robot.effort_max, float)


def _mujoco_robot(robot, model: mujoco.MjModel, foot_geom_names: dict) -> MujocoRobot:
    """The compiled model with the index maps the simulation needs."""

    def body_id(name: str) -> int:
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        if bid < 0:
            raise RobotError(f"robot {robot.name}: link {name!r} is not a MuJoCo body")
        return bid

    def ids(kind, names) -> list[int]:
        return [mujoco.mj_name2id(model, kind, n) for n in names]

    kp, kd, effort = _servo_gains(robot)
    jids = ids(mujoco.mjtObj.mjOBJ_JOINT, robot.joint_names)
    root_jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "root_joint")
    return MujocoRobot(
        model=model,
        joint_names=list(robot.joint_names),
        qpos_adr=np.array([model.jnt_qposadr[j] for j in jids], dtype=int),
        dof_adr=np.array([model.jnt_dofadr[j] for j in jids], dtype=int),
        actuator_ids=np.array(ids(mujoco.mjtObj.mjOBJ_ACTUATOR, robot.joint_names), dtype=int),
        foot_geom_ids={
            side: ids(mujoco.mjtObj.mjOBJ_GEOM, names) for side, names in foot_geom_names.items()
        },
        foot_body_ids={side: body_id(robot.soles[side].link) for side in ("left", "right")},
        torso_body_id=body_id(_frame_body(robot, robot.torso_frame)),
        root_body_id=int(model.jnt_bodyid[root_jid]),
        root_qpos_adr=int(model.jnt_qposadr[root_jid]),
        root_dof_adr=int(model.jnt_dofadr[root_jid]),
        floor_geom_id=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor"),
        kp=kp,
        kd=kd,
        effort_max=np.where((effort > 0) & np.isfinite(effort), effort, np.inf),
    )


def _frame_body(robot, frame: str) -> str:
    """URDF link name of a Pinocchio frame (body frames are links; others use their parent)."""
    import pinocchio as pin

    m = robot.model
    fid = robot.frame_id(frame)
    while m.frames[fid].type not in (pin.FrameType.BODY,) and m.frames[fid].parentFrame != fid:
        fid = m.frames[fid].parentFrame
    return m.frames[fid].name
