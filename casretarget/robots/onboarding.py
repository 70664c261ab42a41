"""Robot onboarding: a robot YAML for any humanoid URDF with two legs (``casretarget robot init``).

Everything casretarget needs beyond the URDF is guessed from the kinematic tree in the zero
posture and written to a YAML file for review, each guess marked ``# guess``:

* **chains**: the legs are the two lowest leaf branches (left = +y, the URDF's x forward, z up
  convention, REP 103); the arms the two side branches above the hips, ending where the hand's
  finger branches part; the head the branch between them; the torso link is the link where
  the two arms part;
* **keypoint links** (hip, knee, ankle, shoulder, elbow, wrist) by chain position: along a
  limb, the two longest gaps between consecutive joint origins are the upper and lower
  segment (thigh/shank, upper arm/forearm), so the joints at their ends are the proximal,
  middle and distal keypoints. A joint whose name says ``knee``/``elbow`` is preferred;
* **feet and soles**: the foot is the lowest link of a leg that has collision geometry; its
  sole rectangle is the largest rectangle inside the convex hull of that geometry's lowest
  points (boxes, spheres, cylinders, meshes via Pinocchio/coal), written as ``soles:``;
* **standing posture**: a small least-squares search over the leg joints (feet flat and level,
  side by side, CoM over the middle of the feet, knees bent by 0.3 rad), within the limits;
* **servo gains**: kp = 6 x effort limit [N m/rad] and kd = kp / 30 [N m s/rad]: the ratio of
  the hand-tuned G1 and TALOS gains (kp / effort = 3.2 ... 10, median 6.5); leg joints at
  least 4.5 x the body's toppling stiffness m g h / 2 (:data:`LEG_STIFFNESS_MARGIN`). Where
  the URDF's effort limits are all equal or zero (placeholders: JVRC-1, Romeo), the effort
  is replaced by the joint's gravity torque scale ``m g l`` (the mass it carries, the rest of
  the body for a leg joint, times the distance to that mass's CoM), which for G1's knee and
  hip (150, 82 N m) is close to their effort limits (139, 88 N m).

A guess that cannot be made (fewer than two legs, a foot without geometry, a root frame that
is not x forward / y left / z up) raises :class:`~casretarget.base.errors.RobotError` naming
what to write by hand.
"""

from __future__ import annotations

import datetime
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
from scipy.optimize import least_squares

from casretarget.base.errors import RobotError

SIDES = ("left", "right")
KNEE_BEND = 0.3  # standing knee flexion [rad]
KP_PER_EFFORT = 6.0  # [1/rad]
KD_OVER_KP = 1.0 / 30.0  # [s]
# Leg servos at least this many times the toppling stiffness m g h / 2 of the body standing on
# two legs. Measured: an onboarded G1 with kp = 6 x effort (ankles 300) tipped in MuJoCo at
# t = 3.6 s of the marker squat, with the hand-tuned gains (ankles 500) it stands; G1's and
# TALOS's hand-tuned leg gains are 4.4x and 4.9x that stiffness (this rule: 509 and 1845).
LEG_STIFFNESS_MARGIN = 4.5
BOTTOM_BAND = 0.003  # points this close to a foot's lowest point form its sole [m]


@dataclass
class Limb:
    """One limb chain and its keypoint joints (Pinocchio joint ids).

    Attributes:
        joints: Joint ids from the trunk outwards.
        proximal: Hip or shoulder joint.
        middle: Knee or elbow joint.
        distal: Ankle or wrist joint.
    """

    joints: list[int]
    proximal: int
    middle: int
    distal: int


@dataclass
class Onboarding:
    """What :func:`guess_robot` found (every field is written to the YAML).

    Attributes:
        name: Robot name.
        urdf: The URDF [path].
        legs: side -> leg :class:`Limb`.
        arms: side -> arm :class:`Limb` (absent sides have none).
        feet: side -> foot link name.
        soles: side -> ``{"origin": [x, y, z], "length": l, "width": w}`` in the foot link
            frame [m].
        torso: Link whose tilt decides "fell".
        standing: Joint name -> standing angle [rad] (joints not listed are 0).
        gains: Joint name -> (kp [N m/rad], kd [N m s/rad]).
        keypoints: Keypoint name -> ``{frame, offset [m], weight, ...}``.
        effort: The URDF's effort limits (N_J,) [N m].
        notes: Human-readable lines on each guess (printed and written as comments).
    """

    name: str
    urdf: Path
    legs: dict[str, Limb]
    arms: dict[str, Limb]
    feet: dict[str, str]
    soles: dict[str, dict]
    torso: str
    standing: dict[str, float]
    gains: dict[str, tuple[float, float]]
    keypoints: dict[str, dict]
    effort: np.ndarray
    notes: list[str] = field(default_factory=list)


def _children(model: pin.Model) -> dict[int, list[int]]:
    out: dict[int, list[int]] = {j: [] for j in range(model.njoints)}
    for j in range(2, model.njoints):
        out[model.parents[j]].append(j)
    return out


def _path(model: pin.Model, leaf: int) -> list[int]:
    """Joint ids from the first joint below the root down to ``leaf``."""
    path = []
    j = leaf
    while j > 1:
        path.append(j)
        j = model.parents[j]
    return path[::-1]


def _body_frames(model: pin.Model, joint: int) -> list[int]:
    return [
        i
        for i, f in enumerate(model.frames)
        if f.type == pin.FrameType.BODY and f.parentJoint == joint
    ]


def _link_of(model: pin.Model, joint: int) -> str:
    """The link whose frame is the joint's frame (the joint's child link)."""
    frames = _body_frames(model, joint)
    best = min(frames, key=lambda i: np.linalg.norm(model.frames[i].placement.translation))
    return model.frames[best].name


def _common_ancestor(model: pin.Model, joints: list[int]) -> int:
    paths = [[1, *_path(model, j)] for j in joints]
    common = 1
    for level in zip(*paths, strict=False):
        if len(set(level)) != 1:
            break
        common = level[0]
    return common


def _legs(model, data, leaves, children) -> dict[str, list[int]]:
    z = {j: data.oMi[j].translation[2] for j in leaves}
    low = sorted(leaves, key=lambda j: z[j])
    pairs = [(a, b) for a in low[:6] for b in low[:6] if a < b]
    pairs = [p for p in pairs if _common_ancestor(model, list(p)) == 1]
    if not pairs:
        raise RobotError(
            "robot init: found no two leg chains branching at the root; write 'feet:' by hand"
        )
    a, b = min(pairs, key=lambda p: z[p[0]] + z[p[1]])
    ya, yb = data.oMi[a].translation[1], data.oMi[b].translation[1]
    if abs(ya - yb) < 1e-3:
        raise RobotError("robot init: the two lowest chains are not side by side (y)")
    left, right = (a, b) if ya > yb else (b, a)
    return {"left": _path(model, left), "right": _path(model, right)}


def _arms(model, data, leaves, legs) -> dict[str, list[int]]:
    """Arm chains: the side branches off the legs, cut where the hand's fingers part.

    (Not "above the hips": in the zero posture TALOS's and JVRC-1's hands hang below them.)
    """
    leg_joints = set(legs["left"]) | set(legs["right"])
    upper = [j for j in leaves if j not in leg_joints]
    if len(upper) < 2:
        return {}
    ys = {j: data.oMi[j].translation[1] for j in upper}
    spread = max(ys.values()) - min(ys.values())
    sides = {
        "left": [j for j in upper if ys[j] > 0.25 * spread / 2],
        "right": [j for j in upper if ys[j] < -0.25 * spread / 2],
    }
    if not sides["left"] or not sides["right"]:
        return {}
    ends = {s: _common_ancestor(model, js) if len(js) > 1 else js[0] for s, js in sides.items()}
    chest = _common_ancestor(model, list(ends.values()))
    out = {}
    for s, end in ends.items():
        path = _path(model, end)
        out[s] = path[path.index(chest) + 1 :] if chest in path else path
    return out


def _limb(model: pin.Model, data, chain: list[int], word: str) -> Limb:
    """Keypoint joints of a chain: the ends of its two longest gaps."""
    if len(chain) < 3:
        raise RobotError(f"robot init: a {word} chain has only {len(chain)} joints")
    pos = np.array([data.oMi[j].translation for j in chain])
    gaps = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    a, b = sorted(np.argsort(gaps)[-2:])
    named = [i for i, j in enumerate(chain) if word in model.names[j].lower()]
    middle = named[0] if named and a < named[0] <= b else a + 1
    # The proximal keypoint is the limb's pitch axis (it carries a squat or an arm swing;
    # G1's three hip axes do not meet and its yaw joint sits 10 cm below the pitch axis).
    pitch = [i for i in range(middle) if _is_pitch(model, data, chain[i])]
    proximal = pitch[0] if pitch else a
    return Limb(list(chain), chain[proximal], chain[middle], chain[min(b + 1, len(chain) - 1)])


def _is_pitch(model: pin.Model, data, joint: int) -> bool:
    """Whether a revolute joint turns about the world y axis in the zero posture."""
    name = model.joints[joint].shortname()
    if name.startswith("JointModelR") and name[-1] in "XYZ" and "Unbounded" not in name:
        axis = np.eye(3)["XYZ".index(name[-1])]
    elif name == "JointModelRevoluteUnaligned":
        axis = np.asarray(model.joints[joint].extract().axis)
    else:
        return False
    return abs((data.oMi[joint].rotation @ axis)[1]) > 0.99


def _package_dirs(urdf: Path) -> list[str]:
    return [str(p) for p in list(urdf.resolve().parents)[:5]]


def _geometry_points(go) -> np.ndarray:
    """Points of a collision geometry in its own frame (N, 3) [m]."""
    geo = go.geometry
    kind = type(geo).__name__
    if kind == "Box":
        h = np.asarray(geo.halfSide)
        return np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
    if kind == "Sphere":
        return np.array([[0, 0, -geo.radius], [geo.radius, 0, 0], [-geo.radius, 0, 0]])
    if kind in ("Cylinder", "Capsule"):
        ang = np.linspace(0, 2 * np.pi, 16, endpoint=False)
        ring = np.stack([geo.radius * np.cos(ang), geo.radius * np.sin(ang), 0 * ang], 1)
        half = geo.halfLength + (geo.radius if kind == "Capsule" else 0.0)
        return np.vstack([ring + [0, 0, -half], ring + [0, 0, half]])
    if hasattr(geo, "vertices"):
        return np.asarray(geo.vertices(), float).reshape(-1, 3)
    if hasattr(geo, "points"):
        return np.asarray(geo.points(), float).reshape(-1, 3)
    return np.zeros((0, 3))


def _foot_points(model, gmodel, data, leg: list[int]) -> dict[int, np.ndarray]:
    """World points (zero posture) of the collision geometry hung on each leg joint."""
    out: dict[int, list] = {}
    for go in gmodel.geometryObjects:
        if go.parentJoint in leg:
            pts = _geometry_points(go)
            if len(pts):
                m = data.oMi[go.parentJoint] * go.placement
                out.setdefault(go.parentJoint, []).append(pts @ m.rotation.T + m.translation)
    return {j: np.vstack(p) for j, p in out.items()}


def _sole(model, data, gmodel, leg: list[int], side: str) -> tuple[str, dict]:
    points = _foot_points(model, gmodel, data, leg)
    if not points:
        raise RobotError(
            f"robot init: the {side} leg has no collision geometry; write 'soles:' by hand "
            "(origin [x, y, z] in the foot link frame, length, width [m])"
        )
    joint = min(points, key=lambda j: points[j][:, 2].min())
    pts = points[joint]
    bottom = pts[pts[:, 2] < pts[:, 2].min() + BOTTOM_BAND]
    lo, hi = _inscribed_rectangle(bottom[:, :2])
    link = _link_of(model, joint)
    frame = data.oMf[model.getFrameId(link)]
    if not np.allclose(frame.rotation, np.eye(3), atol=1e-6):
        raise RobotError(
            f"robot init: foot link {link!r} is not aligned with the world in the zero "
            "posture; write 'soles:' by hand"
        )
    centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, pts[:, 2].min()])
    origin = frame.actInv(centre)
    sole: dict = {"origin": [round(float(v), 5) for v in origin]}
    sole.update(length=round(float(hi[0] - lo[0]), 5), width=round(float(hi[1] - lo[1]), 5))
    return link, sole


def _inscribed_rectangle(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned rectangle (lo, hi) [m] inside the convex hull of the sole's bottom points.

    The bounding box of a flat sole's bottom face is the sole; for point contacts (G1's four
    spheres stand on a trapezoid) it overstates the support, and the plan then puts the CoP
    where the real foot has none (an onboarded G1 tipped in MuJoCo at t = 3.6 s). So the
    largest-area box about the bounding box's centre whose corners are inside the hull is
    taken (length fractions 1 ... 0.5, width bisected): for G1 the hand-written sole, full
    length and the narrow end's width.
    """
    from casretarget.base.geometry import convex_hull, polygon_margin

    hull = convex_hull(points)
    lo, hi = points.min(0), points.max(0)
    mid, half = (lo + hi) / 2, (hi - lo) / 2

    def inside(h: np.ndarray) -> bool:
        corners = [mid + h * np.array(c) for c in ((1, 1), (-1, 1), (-1, -1), (1, -1))]
        return all(polygon_margin(c, hull) >= -1e-9 for c in corners)

    if len(hull) < 3 or inside(half):
        return lo, hi
    best = np.zeros(2)
    for f in np.linspace(1.0, 0.5, 11):  # length fraction; the width is bisected for each
        a, b = 0.0, 1.0
        for _ in range(30):
            m = (a + b) / 2
            a, b = (m, b) if inside(half * [f, m]) else (a, m)
        if f * a > best[0] * best[1] + 1e-12:
            best = np.array([f, a])
    half = half * best
    return mid - half, mid + half


def _standing_residuals(model, data, x, idx, sole_frames, q0, q_ref, knee_weight) -> np.ndarray:
    q = q0.copy()
    q[idx] = x
    pin.framesForwardKinematics(model, data, q)
    soles = {s: data.oMf[fid] * placement for s, (fid, placement) in sole_frames.items()}
    com = pin.centerOfMass(model, data, q)
    mid = (soles["left"].translation + soles["right"].translation) / 2
    res = [10 * pin.log3(soles[s].rotation) for s in SIDES]
    res.append(10 * np.array([soles["left"].translation[2] - soles["right"].translation[2]]))
    res.append(10 * np.array([soles["left"].translation[0] - soles["right"].translation[0]]))
    res.append(10 * (com[:2] - mid[:2]))
    res.append(0.3 * (x - q_ref[idx]) * knee_weight)
    return np.concatenate(res)


def _standing(model, legs: dict[str, Limb], soles: dict, feet: dict) -> tuple[np.ndarray, float]:
    """Leg angles that stand (least squares); returns (q, CoM offset from the feet middle)."""
    data = model.createData()
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    q0 = np.clip(pin.neutral(model), lo, hi)
    q_ref = q0.copy()
    for leg in legs.values():
        k = model.joints[leg.middle].idx_q
        q_ref[k] = KNEE_BEND if hi[k] >= KNEE_BEND else -KNEE_BEND
    idx = np.array([model.joints[j].idx_q for leg in legs.values() for j in leg.joints])
    sole_frames = {
        s: (model.getFrameId(feet[s]), pin.SE3(np.eye(3), np.array(soles[s]["origin"])))
        for s in SIDES
    }
    knees = {model.joints[leg.middle].idx_q for leg in legs.values()}
    knee_weight = np.array([3.0 if k in knees else 1.0 for k in idx])
    sol = least_squares(
        lambda x: _standing_residuals(model, data, x, idx, sole_frames, q0, q_ref, knee_weight),
        np.clip(q_ref[idx], lo[idx], hi[idx]),
        bounds=(lo[idx], hi[idx]),
    )
    q = q0.copy()
    q[idx] = sol.x
    r = _standing_residuals(model, data, sol.x, idx, sole_frames, q0, q_ref, knee_weight)
    return q, float(np.linalg.norm(r[8:10]) / 10)


def _placeholder_efforts(effort: np.ndarray) -> bool:
    """Effort limits that cannot be real: all equal, or some zero or negative."""
    return bool(np.ptp(effort) == 0 or np.any(effort <= 0))


def _load_proxy(model: pin.Model, q: np.ndarray, legs: dict[str, Limb]) -> np.ndarray:
    """Gravity torque scale of each joint m g l [N m] (N_J,): the mass it carries times the
    distance to that mass's CoM. A leg joint carries the rest of the body (the robot stands
    on its feet), any other joint its subtree."""
    data = model.createData()
    pin.centerOfMass(model, data, q, True)  # subtree masses and CoMs (data.mass, data.com)
    pin.forwardKinematics(model, data, q)
    total, c_total = data.mass[0], data.com[0]
    in_leg = {j for leg in legs.values() for j in leg.joints}
    out = np.zeros(model.njoints - 2)
    for i, j in enumerate(range(2, model.njoints)):
        m, c = data.mass[j], data.com[j]
        if j in in_leg:
            m, c = total - m, (total * c_total - m * c) / max(total - m, 1e-9)
        out[i] = 9.81 * m * np.linalg.norm(c - data.oMi[j].translation)
    return out


def _gains(model: pin.Model, q: np.ndarray, legs: dict[str, Limb]) -> dict:
    """kp = 6 x effort (or gravity-torque scale) [N m/rad]; leg joints at least
    :data:`LEG_STIFFNESS_MARGIN` x the toppling stiffness ``m g h / 2`` of the body standing
    on them (an inverted pendulum on two legs); kd = kp / 30."""
    effort = model.effortLimit[6:]
    scale = _load_proxy(model, q, legs) if _placeholder_efforts(effort) else effort
    data = model.createData()
    com = pin.centerOfMass(model, data, q)
    pin.framesForwardKinematics(model, data, q)
    ground = min(data.oMi[leg.joints[-1]].translation[2] for leg in legs.values())
    topple = data.mass[0] * 9.81 * max(com[2] - ground, 0.0) / 2
    in_leg = {j for leg in legs.values() for j in leg.joints}
    out = {}
    for i, j in enumerate(range(2, model.njoints)):
        kp = KP_PER_EFFORT * scale[i]
        if j in in_leg:
            kp = max(kp, LEG_STIFFNESS_MARGIN * topple)
        kp = round(float(np.clip(kp, 5.0, 5000.0)), 1)
        out[model.names[j]] = (kp, round(kp * KD_OVER_KP, 2))
    return out


def _keypoints(model, data, legs, arms, torso: str, soles: dict) -> dict[str, dict]:
    """Keypoint -> ``{frame, offset, weight, ...}`` in the schema of
    :mod:`casretarget.robots.keypoint_ik` (weights as in the hand-written G1/TALOS files)."""
    out: dict[str, dict] = {}
    pelvis = model.frames[_body_frames(model, 1)[0]].name
    hips = [data.oMi[leg.proximal].translation for leg in legs.values()]
    out["pelvis"] = {
        "frame": pelvis,
        "offset": _offset(data, model, pelvis, np.mean(hips, axis=0)),
        "weight": 0.0,
        "direction_weight": 0.0,
        "orientation_weight": 0.3,
    }
    if arms:
        shoulders = [data.oMi[arm.proximal].translation for arm in arms.values()]
        out["neck"] = {
            "frame": torso,
            "offset": _offset(data, model, torso, np.mean(shoulders, axis=0)),
            "weight": 0.3,
            "direction_weight": 0.5,
        }
    for side, leg in legs.items():
        s = side[0]
        for key, j in (("hip", leg.proximal), ("knee", leg.middle), ("ankle", leg.distal)):
            out[f"{key}_{s}"] = {"frame": _link_of(model, j)}
        half = round(soles[side]["length"] / 2, 4)
        out[f"heel_{s}"] = {"frame": f"{side}_sole", "offset": [-half, 0.0, 0.0], "weight": 0.3}
        out[f"toe_{s}"] = {
            "frame": f"{side}_sole",
            "offset": [half, 0.0, 0.0],
            "weight": 0.3,
            "direction_weight": 0.5,
        }
    for side, arm in arms.items():
        s = side[0]
        out[f"shoulder_{s}"] = {"frame": _link_of(model, arm.proximal), "weight": 0.1}
        for key, j in (("elbow", arm.middle), ("wrist", arm.distal)):
            out[f"{key}_{s}"] = {
                "frame": _link_of(model, j),
                "weight": 0.1,
                "direction_weight": 0.3,
            }
    return out


def _offset(data, model, frame: str, point: np.ndarray) -> list[float]:
    """``point`` (world, zero posture) in ``frame`` [m], rounded to 0.1 mm."""
    local = data.oMf[model.getFrameId(frame)].actInv(point)
    return [round(float(v), 4) + 0.0 for v in local]


def guess_robot(urdf: str | Path, name: str | None = None) -> Onboarding:
    """Guess a robot configuration from a humanoid URDF (see the module docstring).

    Args:
        urdf: The URDF file, or a URI as robot YAMLs write them (``example-robot-data://``,
            ``python://<package>/...``).
        name: Robot name (default: the URDF's ``<robot name>``).

    Returns:
        The :class:`Onboarding` (write it with :func:`write_robot_yaml`).

    Raises:
        RobotError: A guess is impossible (the message says what to write by hand).
    """
    if isinstance(urdf, str) and "://" in urdf:
        from casretarget.robots.model import resolve_uri

        urdf = resolve_uri(urdf, Path.cwd())
    urdf = Path(urdf)
    if not urdf.is_file():
        raise RobotError(f"robot init: URDF {urdf} does not exist")
    try:
        model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
        gmodel = pin.buildGeomFromUrdf(model, str(urdf), pin.COLLISION, _package_dirs(urdf))
    except (RuntimeError, ValueError) as e:
        raise RobotError(f"robot init: Pinocchio cannot read {urdf}: {e}") from None
    if any(model.joints[j].nq != 1 for j in range(2, model.njoints)):
        raise RobotError(f"robot init: {urdf}: only 1-DoF joints below the root are supported")
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    children = _children(model)
    leaves = [j for j in range(2, model.njoints) if not children[j]]
    leg_chains = _legs(model, data, leaves, children)
    legs = {s: _limb(model, data, c, "knee") for s, c in leg_chains.items()}
    arm_chains = _arms(model, data, leaves, leg_chains)
    arms = {s: _limb(model, data, c, "elbow") for s, c in arm_chains.items()}
    feet, soles = {}, {}
    for s in SIDES:
        feet[s], soles[s] = _sole(model, data, gmodel, leg_chains[s], s)
    chest = _common_ancestor(model, [a.proximal for a in arms.values()]) if arms else 1
    torso = _link_of(model, chest)
    standing, com_offset = _standing(model, legs, soles, feet)
    mass = float(sum(model.inertias[j].mass for j in range(model.njoints)))
    notes = _notes(model, legs, arms, feet, soles, torso, com_offset, mass)
    return Onboarding(
        name=name or model.name,
        urdf=urdf.resolve(),
        legs=legs,
        arms=arms,
        feet=feet,
        soles=soles,
        torso=torso,
        standing={
            model.names[j]: round(float(standing[model.joints[j].idx_q]), 4)
            for j in range(2, model.njoints)
            if abs(standing[model.joints[j].idx_q]) > 1e-6
        },
        gains=_gains(model, standing, legs),
        keypoints=_keypoints(model, data, legs, arms, torso, soles),
        effort=model.effortLimit[6:].copy(),
        notes=notes,
    )


def _notes(model, legs, arms, feet, soles, torso, com_offset, mass) -> list[str]:
    names = model.names
    notes = [f"mass {mass:.1f} kg, {model.nq - 7} joints"]
    for s, leg in legs.items():
        notes.append(
            f"{s} leg: hip {names[leg.proximal]}, knee {names[leg.middle]}, ankle "
            f"{names[leg.distal]}; foot {feet[s]}, sole {soles[s]['length']:.3f} x "
            f"{soles[s]['width']:.3f} m"
        )
    for s, arm in arms.items():
        notes.append(
            f"{s} arm: shoulder {names[arm.proximal]}, elbow {names[arm.middle]}, wrist "
            f"{names[arm.distal]}"
        )
    if not arms:
        notes.append("no arms found: upper-body keypoints are not mapped")
    notes.append(
        f"torso link {torso}; standing CoM {1000 * com_offset:.1f} mm from the feet's middle"
    )
    if _placeholder_efforts(model.effortLimit[6:]):
        notes.append(
            "effort limits look like placeholders (all equal or <= 0): kp = 6 x the gravity "
            "torque scale m g l of each joint instead; torque limits mean little until real "
            "limits are given"
        )
    return notes


def portable_urdf_uri(urdf: Path, yaml_dir: Path) -> str:
    """How the YAML names its URDF: ``example-robot-data://`` or ``python://<package>/`` when
    it lies in those wheels, else a path relative to the YAML's folder (absolute if on
    another tree)."""
    from casretarget.robots.model import example_robot_data_dir, python_package_roots

    urdf = urdf.resolve()
    erd = example_robot_data_dir().resolve()
    if urdf.is_relative_to(erd):
        return "example-robot-data://" + urdf.relative_to(erd).as_posix()
    for pkg, root in python_package_roots(urdf):
        return f"python://{pkg}/" + urdf.relative_to(root).as_posix()
    try:
        return urdf.relative_to(yaml_dir.resolve()).as_posix()
    except ValueError:
        return urdf.as_posix()


def robot_yaml(ob: Onboarding, yaml_dir: Path) -> str:
    """The robot YAML text, every guess marked for review."""
    q = lambda v: f"{v!r}" if isinstance(v, str) else f"{v:g}"  # noqa: E731
    lines = [
        f"# Robot configuration written by `casretarget robot init` on "
        f"{datetime.date.today().isoformat()}.",
        "# Lines marked '# guess' were inferred from the URDF: review them before use.",
        *[f"#   {n}" for n in ob.notes],
        f"name: {ob.name}",
        f"urdf: {portable_urdf_uri(ob.urdf, yaml_dir)}",
        "feet:  # guess: the lowest links of the two leg chains that carry collision geometry",
        *[f"  {s}: {ob.feet[s]}" for s in SIDES],
        "soles:  # guess: largest rectangle inside each foot's lowest collision points [m]",
        *[
            f"  {s}: {{origin: [{', '.join(q(v) for v in ob.soles[s]['origin'])}], "
            f"length: {q(ob.soles[s]['length'])}, width: {q(ob.soles[s]['width'])}}}"
            for s in SIDES
        ],
        f"torso: {ob.torso}  # guess: the link where the arms part",
        "standing:  # guess: feet flat and level, CoM over the middle of the feet, knees bent",
        *[f"  {j}: {q(v)}" for j, v in ob.standing.items()],
        "gains:  # guess: kp = 6 x "
        + ("gravity torque scale m g l" if _placeholder_efforts(ob.effort) else "effort limit")
        + " [N m/rad], kd = kp / 30 [N m s/rad]",
        *[
            f"  - {{match: {j}, kp: {q(kp)}, kd: {q(kd)}}}"
            for j, (kp, kd) in sorted(ob.gains.items(), key=lambda item: -len(item[0]))
        ],
        "keypoints:  # guess: hip/knee/ankle/shoulder/elbow/wrist links by chain position",
        *[f"  {k}: {_flow(v)}" for k, v in ob.keypoints.items()],
    ]
    return "\n".join(lines) + "\n"


def _flow(d: dict) -> str:
    """A one-line YAML mapping."""
    items = []
    for k, v in d.items():
        text = "[" + ", ".join(f"{x:g}" for x in v) + "]" if isinstance(v, list) else v
        items.append(f"{k}: {text:g}" if isinstance(text, float) else f"{k}: {text}")
    return "{" + ", ".join(items) + "}"


def write_robot_yaml(ob: Onboarding, out: str | Path) -> Path:
    """Write :func:`robot_yaml` to ``out`` atomically; returns the path."""
    from casretarget.base.atomic import atomic_write_text

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, robot_yaml(ob, out.parent))
    return out
