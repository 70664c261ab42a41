"""Robot models: one loader for the Pinocchio model, sole geometry and limits.

A robot is named (``g1``, ``talos``: configs shipped in ``casretarget/robots/``) or given as
a YAML config of the same form pointing at any URDF. The loader

* rewrites ``package://`` and ``example-robot-data://`` URIs to absolute paths (one URDF text
  shared by Pinocchio and MuJoCo, see :mod:`casretarget.robots.mujoco_model`),
* adds a free-flyer root (``root_joint``; configuration ``[x y z qx qy qz qw q_joints]``),
* adds one **sole frame** per foot (origin at the centre of the contact rectangle, on the
  contact plane, axes of the foot link, z pointing up out of the ground) and its rectangle
  (length along x, width along y) derived from the foot link's collision geometry: spheres
  give the rectangle spanned by their centres, lowered by the radius; a box gives its bottom
  face.
"""

from __future__ import annotations

import functools
import re
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, distribution
from pathlib import Path

import numpy as np
import pinocchio as pin

from casretarget.base.errors import ConfigError, RobotError, unknown_name
from casretarget.base.yaml_io import read_yaml

ROBOTS_DIR = Path(__file__).parent
SIDES = ("left", "right")


def example_robot_data_dir() -> Path:
    """Folder ``.../share/example-robot-data/robots`` of the installed wheel."""
    try:
        d = Path(
            str(
                distribution("example-robot-data").locate_file(
                    "cmeel.prefix/share/example-robot-data/robots"
                )
            )
        )
    except PackageNotFoundError as e:  # pragma: no cover - dependency of the package
        raise RobotError("the 'example-robot-data' package is not installed") from e
    if not d.is_dir():  # pragma: no cover
        raise RobotError(f"example-robot-data robots folder not found at {d}")
    return d


def builtin_robots() -> list[str]:
    """Names of the robot configs shipped with the package."""
    return sorted(p.stem for p in ROBOTS_DIR.glob("*.yaml"))


def python_package_roots(path: Path) -> list[tuple[str, Path]]:
    """(package, folder of the package) for each installed top-level package holding ``path``."""
    import importlib.util

    path = path.resolve()
    out = []
    for anc in path.parents:
        if (anc / "__init__.py").is_file() and not (anc.parent / "__init__.py").is_file():
            spec = importlib.util.find_spec(anc.name)
            if spec is not None and spec.submodule_search_locations:
                out.append((anc.name, anc))
    return out


def resolve_uri(uri: str, base: Path) -> Path:
    """The file a ``python://``, ``example-robot-data://`` or ``package://`` URI names
    (``base``: the folder relative paths and package searches start from)."""
    return _resolve_uri(uri, base)


def _resolve_uri(uri: str, base: Path) -> Path:
    if uri.startswith("python://"):
        # python://<package>/rest: a file inside an installed Python package (a wheel)
        import importlib.util

        pkg, _, rest = uri.removeprefix("python://").partition("/")
        spec = importlib.util.find_spec(pkg)
        if spec is None or not spec.submodule_search_locations:
            raise RobotError(f"cannot resolve {uri!r}: Python package {pkg!r} is not installed")
        return Path(list(spec.submodule_search_locations)[0]) / rest
    if uri.startswith("example-robot-data://"):
        return example_robot_data_dir() / uri.removeprefix("example-robot-data://")
    if uri.startswith("package://example-robot-data/robots/"):
        return example_robot_data_dir() / uri.removeprefix("package://example-robot-data/robots/")
    if uri.startswith("package://"):
        # package://<pkg>/rest: look for <pkg> next to the URDF's ancestors.
        pkg, _, rest = uri.removeprefix("package://").partition("/")
        for anc in [base, *base.parents]:
            if (anc / pkg).is_dir():
                return anc / pkg / rest
            if anc.name == pkg:
                return anc / rest
        raise RobotError(f"cannot resolve {uri!r} from {base}")
    p = Path(uri)
    return p if p.is_absolute() else (base / p)


@dataclass
class Sole:
    """Flat contact patch of one foot.

    Attributes:
        side: ``"left"`` or ``"right"``.
        link: Name of the foot link.
        frame: Name of the sole frame added to the Pinocchio model.
        placement: Sole frame in the foot link frame (``pin.SE3``).
        length: Rectangle size along the sole x axis [m].
        width: Rectangle size along the sole y axis [m].
    """

    side: str
    link: str
    frame: str
    placement: pin.SE3
    length: float
    width: float

    def corners(self) -> np.ndarray:
        """Rectangle corners in the sole frame, counter-clockwise, (4, 3) [m]."""
        a, b = self.length / 2, self.width / 2
        return np.array([[a, b, 0], [-a, b, 0], [-a, -b, 0], [a, -b, 0]], dtype=float)


@dataclass
class Robot:
    """A humanoid model ready for retargeting.

    Attributes:
        name: Robot name.
        urdf_path: The URDF with absolute mesh paths (shared by Pinocchio and MuJoCo) [path].
        model: Pinocchio model with free-flyer root and sole frames.
        joint_names: Actuated joint names, in Pinocchio order (configuration q[7:]).
        q_min, q_max: Joint position limits [rad].
        v_max: Joint velocity limits [rad/s].
        effort_max: Joint effort limits [N m].
        standing: Standing configuration (nq,), base on the ground, feet flat.
        soles: Left and right soles.
        torso_frame: Frame used for the "fell" tilt test.
        gains: (kp, kd) per actuated joint for the MuJoCo servos.
    """

    name: str
    urdf_path: Path
    model: pin.Model
    joint_names: list[str]
    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    effort_max: np.ndarray
    standing: np.ndarray
    soles: dict[str, Sole]
    torso_frame: str
    gains: np.ndarray = field(repr=False)
    config: dict = field(default_factory=dict, repr=False)

    @property
    def n_joints(self) -> int:
        """Number of actuated joints N_J."""
        return len(self.joint_names)

    def joint_index(self, name: str) -> int:
        """Index of an actuated joint in ``q[7:]`` (error lists valid names)."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise RobotError(unknown_name("joint", name, self.joint_names, self.name)) from None

    def frame_id(self, name: str) -> int:
        """Pinocchio frame id (error lists valid names)."""
        if not self.model.existFrame(name):
            raise RobotError(
                unknown_name("frame", name, [f.name for f in self.model.frames], self.name)
            )
        return self.model.getFrameId(name)

    def configuration(self, base_xyz, base_quat_xyzw, joints) -> np.ndarray:
        """Pinocchio configuration from base position [m], quaternion and joints [rad]."""
        return np.concatenate(
            [
                np.asarray(base_xyz, float),
                np.asarray(base_quat_xyzw, float),
                np.asarray(joints, float),
            ]
        )

    def mujoco(self):
        """The MuJoCo model of the same URDF (see :mod:`casretarget.robots.mujoco_model`)."""
        from casretarget.robots.mujoco_model import build_mujoco_model

        return build_mujoco_model(self)


def _read_config(name_or_path: str | Path) -> tuple[dict, Path]:
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml"):
        base = p.parent
    elif str(name_or_path) in builtin_robots():
        p = ROBOTS_DIR / f"{name_or_path}.yaml"
        base = p.parent
    else:
        raise ConfigError(
            unknown_name("robot", str(name_or_path), builtin_robots())
            + " or a path to a robot .yaml"
        )
    cfg = read_yaml(p, "robot config")
    for key in ("name", "urdf", "feet"):
        if key not in cfg:
            raise ConfigError(f"{p}: missing field {key!r}")
    if set(cfg["feet"]) != set(SIDES):
        raise ConfigError(f"{p}: field 'feet' must have exactly the keys left, right")
    return cfg, base


_URI_RE = re.compile(r'filename="([^"]+)"')


def _absolute_urdf(src: Path) -> Path:
    """Copy of the URDF with every mesh URI made absolute (cached per source file)."""
    text = src.read_text()
    text = _URI_RE.sub(lambda m: f'filename="{_resolve_uri(m.group(1), src.parent)}"', text)
    out = Path(tempfile.gettempdir()) / "casretarget_urdf" / f"{abs(hash(str(src)))}_{src.name}"
    out.parent.mkdir(parents=True, exist_ok=True)
    if not out.exists() or out.read_text() != text:
        tmp = out.with_suffix(".tmp")
        tmp.write_text(text)
        tmp.replace(out)
    return out


def _sole_from_collisions(urdf: Path, link: str, side: str) -> Sole:
    root = ET.parse(urdf).getroot()
    el = next((e for e in root.iter("link") if e.get("name") == link), None)
    if el is None:
        raise RobotError(
            unknown_name(
                "foot link", link, [e.get("name", "") for e in root.iter("link")], str(urdf)
            )
        )
    spheres, boxes = [], []
    for col in el.iter("collision"):
        o = col.find("origin")
        xyz = np.array(
            [float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
        )
        rpy = o.get("rpy", "0 0 0") if o is not None else "0 0 0"
        if any(abs(float(v)) > 1e-9 for v in rpy.split()):
            continue
        g = col.find("geometry")
        sphere = None if g is None else g.find("sphere")
        box = None if g is None else g.find("box")
        if sphere is not None:
            spheres.append((xyz, float(sphere.get("radius", "nan"))))
        elif box is not None:
            boxes.append((xyz, np.array([float(v) for v in box.get("size", "").split()])))
    if len(spheres) >= 3:
        c = np.array([s[0] for s in spheres])
        r = max(s[1] for s in spheres)
        # Inner rectangle of the contact points: x from the extreme points, y from the
        # narrowest pair (conservative for a trapezoid of spheres).
        xs = c[:, 0]
        front, back = c[xs > xs.mean()], c[xs <= xs.mean()]
        half_w = min(np.abs(front[:, 1]).min(), np.abs(back[:, 1]).min())
        centre = np.array([(xs.max() + xs.min()) / 2, c[:, 1].mean(), c[:, 2].min() - r])
        length, width = xs.max() - xs.min(), 2 * half_w
    elif boxes:
        xyz, size = min(boxes, key=lambda b: b[0][2] - b[1][2] / 2)
        centre = xyz - np.array([0, 0, size[2] / 2])
        length, width = size[0], size[1]
    else:
        raise RobotError(
            f"{urdf}: foot link {link!r} has neither >= 3 contact spheres nor a box collision; "
            "give 'soles' explicitly in the robot config"
        )
    return Sole(side, link, f"{side}_sole", pin.SE3(np.eye(3), centre), float(length), float(width))


def _standing(cfg: dict, base: Path, model: pin.Model) -> np.ndarray:
    q = pin.neutral(model)
    st = cfg.get("standing", {}) or {}
    if isinstance(st, str):
        if "srdf" not in cfg:
            raise ConfigError(f"robot {cfg['name']}: standing {st!r} needs an 'srdf' field")
        pin.loadReferenceConfigurations(model, str(_resolve_uri(cfg["srdf"], base)), False)
        if st not in model.referenceConfigurations:
            raise ConfigError(
                unknown_name("SRDF group state", st, list(model.referenceConfigurations.keys()))
            )
        q = model.referenceConfigurations[st].copy()
    else:
        names = list(model.names)
        for jn, v in st.items():
            if jn not in names:
                raise ConfigError(
                    unknown_name("joint", jn, names[2:], f"robot {cfg['name']} standing")
                )
            q[model.joints[model.getJointId(jn)].idx_q] = float(v)
    return q


def _gains(cfg: dict, joint_names: list[str]) -> np.ndarray:
    rules = cfg.get("gains", [])
    out = np.zeros((len(joint_names), 2))
    for i, jn in enumerate(joint_names):
        rule = next((r for r in rules if r["match"] in jn), None)
        out[i] = (rule["kp"], rule["kd"]) if rule else (100.0, 2.0)
    return out


def _add_sole_frames(model, cfg: dict, urdf: Path) -> dict[str, Sole]:
    """Add a ``<side>_sole`` frame per foot to ``model`` (from the config or the collisions).

    Returns:
        Side -> :class:`Sole`.
    """
    soles: dict[str, Sole] = {}
    for side in SIDES:
        link = cfg["feet"][side]
        if not model.existFrame(link):
            raise RobotError(
                unknown_name(
                    "foot link", link, [f.name for f in model.frames], f"robot {cfg['name']}"
                )
            )
        explicit = (cfg.get("soles") or {}).get(side)
        if explicit:
            sole = Sole(
                side,
                link,
                f"{side}_sole",
                pin.SE3(np.eye(3), np.array(explicit["origin"], float)),
                float(explicit["length"]),
                float(explicit["width"]),
            )
        else:
            sole = _sole_from_collisions(urdf, link, side)
        fid = model.getFrameId(link)
        fr = model.frames[fid]
        model.addFrame(
            pin.Frame(
                sole.frame,
                fr.parentJoint,
                fid,
                fr.placement * sole.placement,
                pin.FrameType.OP_FRAME,
            )
        )
        soles[side] = sole
    return soles


def _put_on_ground(model, q: np.ndarray) -> None:
    """Base at the origin, upright, raised so that the lowest sole is at z = 0 (in place)."""
    q[:7] = [0, 0, 0, 0, 0, 0, 1]
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    z = min(data.oMf[model.getFrameId(f"{s}_sole")].translation[2] for s in SIDES)
    q[2] = -z


@functools.lru_cache(maxsize=8)
def load_robot(name_or_path: str) -> Robot:
    """Load a robot by built-in name (``g1``, ``talos``) or robot-config path.

    Args:
        name_or_path: Built-in name or path to a robot ``.yaml``.

    Returns:
        The :class:`Robot`, standing on the ground (soles at z = 0, flat).

    Raises:
        ConfigError: Unknown name or malformed config (lists valid choices).
        RobotError: URDF, foot link or mesh cannot be resolved.
    """
    cfg, base = _read_config(name_or_path)
    src = _resolve_uri(cfg["urdf"], base)
    if not src.is_file():
        raise RobotError(f"robot {cfg['name']}: URDF {src} does not exist")
    urdf = _absolute_urdf(src)
    model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    soles = _add_sole_frames(model, cfg, urdf)
    joint_names = [model.names[j] for j in range(2, model.njoints)]
    if any(model.joints[j].nq != 1 for j in range(2, model.njoints)):
        raise RobotError(f"robot {cfg['name']}: only 1-DoF joints below the free-flyer supported")
    q_min = model.lowerPositionLimit[7:].copy()
    q_max = model.upperPositionLimit[7:].copy()
    v_max = model.velocityLimit[6:].copy()
    effort = model.effortLimit[6:].copy()
    q = _standing(cfg, base, model)
    q[7:] = np.clip(q[7:], q_min, q_max)
    _put_on_ground(model, q)
    torso = cfg.get("torso", model.frames[2].name)
    if not model.existFrame(torso):
        raise RobotError(unknown_name("torso frame", torso, [f.name for f in model.frames]))
    return Robot(
        cfg["name"],
        urdf,
        model,
        joint_names,
        q_min,
        q_max,
        v_max,
        effort,
        q,
        soles,
        torso,
        _gains(cfg, joint_names),
        cfg,
    )


def contact_free_joints(robot: Robot) -> list[str]:
    """Actuated joints whose subtree holds neither foot (their load is gravity alone)."""
    model = robot.model
    foot_chain = set()
    for s in SIDES:
        j = model.frames[robot.frame_id(robot.soles[s].link)].parentJoint
        while j > 0:
            foot_chain.add(j)
            j = model.parents[j]
    return [n for n in robot.joint_names if model.getJointId(n) not in foot_chain]
