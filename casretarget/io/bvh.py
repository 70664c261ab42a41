"""BVH (Biovision Hierarchy) skeletons: a small parser, forward kinematics, keypoints.

A hand-written parser rather than a library (``bvhio``, ``bvh``, ``pybvh`` on PyPI): the
format is small, and a parser of ours gives one-line :class:`~casretarget.base.errors.DataError`
messages naming the file and line like the other readers, with no extra dependency.

Conventions (those of the Biovision format and of the files in the wild: CMU, LAFAN1,
Mixamo, the PyMO walk):

* ``CHANNELS`` may list position and rotation channels in any order; rotations are Euler
  angles in **degrees**, composed in the listed order as **intrinsic** rotations
  (``Zrotation Xrotation Yrotation`` -> ``R = Rz Rx Ry``);
* a joint's local transform is ``T(offset) R`` for joints without position channels; a
  joint **with** position channels (the root) is placed at the channel values, its
  ``OFFSET`` ignored (measured on the PyMO walk: offset + channels would put the hips 1.8 m
  above the feet, the channels alone 0.9 m);
* ``End Site`` blocks become points named ``<parent>_end`` (they have no channels);
* lengths are in the file's unit, not stated in the file: :func:`guess_length_unit` picks
  m, dm, cm, mm or inch so that the leg (hip to ankle) is closest to 0.85 m (the PyMO walk
  is in inches: leg 32.3 units = 0.82 m; as cm it would be 0.32 m).

:func:`keypoints_from_bvh` turns the skeleton into the keypoint motion of
:mod:`casretarget.io.keypoints` with a name map for the ``Hips/LeftUpLeg/LeftLeg/LeftFoot``
family (subject prefixes such as ``mixamorig:`` stripped).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from casretarget.base.errors import DataError, unknown_name
from casretarget.base.motion import Motion
from casretarget.io.keypoints import KEYPOINTS, keypoint_motion, robot_aligned_rotation

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
CHANNELS = POSITION_CHANNELS + ROTATION_CHANNELS
#: Metres per file unit for the units :func:`guess_length_unit` chooses from.
BVH_UNITS = {"m": 1.0, "dm": 0.1, "cm": 0.01, "mm": 0.001, "inch": 0.0254}
#: Typical human hip-to-ankle length [m] (the unit guess aims at it).
TYPICAL_LEG_M = 0.85
#: Typical human height [m] (unit guess for skeletons without legs).
TYPICAL_HEIGHT_M = 1.7
#: Keypoint -> BVH joint names tried in order (first present wins), per side ``{S}``.
BVH_NAME_MAP = {
    "pelvis": ["Hips", "Pelvis", "hip", "Hip"],
    "neck": ["Neck", "Neck1", "Head", "head"],
    "hip_{s}": ["{Side}UpLeg", "{Side}Thigh", "{Side}Hip", "{s}Thigh"],
    "knee_{s}": ["{Side}Leg", "{Side}Shin", "{Side}Knee", "{s}Shin"],
    "ankle_{s}": ["{Side}Foot", "{Side}Ankle", "{s}Foot"],
    "toe_{s}": ["{Side}ToeBase_end", "{Side}Toe_end", "{Side}ToeBase", "{Side}Toe"],
    "shoulder_{s}": ["{Side}Arm", "{Side}UpperArm", "{Side}Shoulder", "{s}Shldr"],
    "elbow_{s}": ["{Side}ForeArm", "{Side}Elbow", "{Side}LowerArm", "{s}ForeArm"],
    "wrist_{s}": ["{Side}Hand", "{Side}Wrist", "{s}Hand"],
}
SIDE_WORDS = {"l": "Left", "r": "Right"}


@dataclass
class BvhJoint:
    """One joint (or end site) of the hierarchy.

    Attributes:
        name: Joint name (end sites: ``<parent>_end``).
        parent: Index of the parent joint, -1 for the root.
        offset: Offset from the parent in the parent's frame (3,) [file units].
        channels: Channel names in file order (none for end sites).
        first_channel: Column of its first channel in the motion rows.
        line: File line of the joint's name (for messages).
    """

    name: str
    parent: int
    offset: np.ndarray
    channels: list[str] = field(default_factory=list)
    first_channel: int = 0
    line: int = 0


@dataclass
class Bvh:
    """A parsed BVH file.

    Attributes:
        path: The file.
        joints: Joints and end sites, parents before children.
        frames: Channel values (N, C) [file units and deg].
        frame_time: Sample interval [s].
    """

    path: Path
    joints: list[BvhJoint]
    frames: np.ndarray
    frame_time: float

    @property
    def names(self) -> list[str]:
        """Names of the joints and end sites."""
        return [j.name for j in self.joints]

    def forward_kinematics(self, unit_m: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """Global positions and rotations of every joint per frame.

        Args:
            unit_m: Metres per file unit.

        Returns:
            ``(positions (N, J, 3) [m], rotations (N, J, 3, 3))`` in the file's frame.
        """
        n = len(self.frames)
        pos = np.zeros((n, len(self.joints), 3))
        rot = np.zeros((n, len(self.joints), 3, 3))
        for k, j in enumerate(self.joints):
            local_t = np.tile(j.offset, (n, 1))
            local_r = np.tile(np.eye(3), (n, 1, 1))
            cols = {c: self.frames[:, j.first_channel + i] for i, c in enumerate(j.channels)}
            if any(c in cols for c in POSITION_CHANNELS):
                local_t = np.stack([cols.get(c, np.zeros(n)) for c in POSITION_CHANNELS], axis=1)
            rc = [c for c in j.channels if c in ROTATION_CHANNELS]
            if rc:
                order = "".join(c[0] for c in rc)  # intrinsic: upper case
                ang = np.stack([cols[c] for c in rc], axis=1)
                local_r = Rotation.from_euler(order, ang, degrees=True).as_matrix()
            local_t = local_t * unit_m
            if j.parent < 0:
                pos[:, k], rot[:, k] = local_t, local_r
            else:
                rp = rot[:, j.parent]
                pos[:, k] = pos[:, j.parent] + np.einsum("nij,nj->ni", rp, local_t)
                rot[:, k] = rp @ local_r
        return pos, rot


def _tokens(text: str) -> list[tuple[str, int]]:
    out = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        out += [(t, lineno) for t in line.replace("{", " { ").replace("}", " } ").split()]
    return out


class _Parser:
    """Recursive-descent parser of the HIERARCHY section."""

    def __init__(self, path: Path, tokens: list[tuple[str, int]]):
        self.path, self.tokens, self.i = path, tokens, 0
        self.joints: list[BvhJoint] = []
        self.n_channels = 0

    def error(self, message: str, line: int | None = None) -> DataError:
        if line is None:
            line = self.tokens[min(self.i, len(self.tokens) - 1)][1] if self.tokens else 1
        return DataError(f"{self.path}:{line}: {message}")

    def next(self, what: str) -> tuple[str, int]:
        if self.i >= len(self.tokens):
            raise self.error(f"file ends early, expected {what} (truncated?)")
        tok = self.tokens[self.i]
        self.i += 1
        return tok

    def expect(self, word: str) -> int:
        tok, line = self.next(repr(word))
        if tok != word:
            raise self.error(f"expected {word!r}, got {tok[:30]!r}", line)
        return line

    def number(self, what: str) -> float:
        tok, line = self.next(what)
        try:
            v = float(tok)
        except ValueError:
            raise self.error(f"{what}: cannot read {tok[:30]!r} as a number", line) from None
        if not math.isfinite(v):
            raise self.error(f"{what}: {tok!r} is not finite", line)
        return v

    def offset(self) -> np.ndarray:
        self.expect("OFFSET")
        return np.array([self.number("OFFSET value") for _ in range(3)])

    def joint(self, name: str, line: int, parent: int) -> None:
        self.expect("{")
        k = len(self.joints)
        if name in {j.name for j in self.joints}:
            raise self.error(f"duplicate joint name {name!r}", line)
        off = self.offset()
        self.expect("CHANNELS")
        tok, cl = self.next("channel count")
        if not tok.isdigit() or not 0 <= int(tok) <= 6:
            raise self.error(f"CHANNELS count must be 0..6, got {tok[:30]!r}", cl)
        chans = []
        for _ in range(int(tok)):
            c, cl = self.next("channel name")
            if c not in CHANNELS:
                raise DataError(unknown_name("channel", c, CHANNELS, f"{self.path}:{cl}"))
            if c in chans:
                raise self.error(f"channel {c} listed twice for joint {name!r}", cl)
            chans.append(c)
        self.joints.append(BvhJoint(name, parent, off, chans, self.n_channels, line))
        self.n_channels += len(chans)
        while True:
            tok, tl = self.next("JOINT, End Site or '}'")
            if tok == "}":
                return
            if tok == "JOINT":
                child, cl = self.next("joint name")
                self.joint(child, cl, k)
            elif tok == "End":
                self.expect("Site")
                self.expect("{")
                self.joints.append(BvhJoint(f"{name}_end", k, self.offset(), [], 0, tl))
                self.expect("}")
            else:
                raise self.error(f"expected JOINT, End Site or '}}', got {tok[:30]!r}", tl)


def read_bvh_file(path: str | Path) -> Bvh:
    """Parse a BVH file (hierarchy and motion).

    Raises:
        DataError: Missing sections, unknown channel, wrong value count, non-numbers,
            frame count different from ``Frames:`` (message names the file and line).
    """
    from casretarget.io.readers import read_text_file  # readers reads .bvh through here

    path = Path(path)
    text = read_text_file(path)
    lines = text.splitlines()
    m_line = next((i for i, s in enumerate(lines) if s.strip() == "MOTION"), None)
    if m_line is None:
        raise DataError(f"{path}:{len(lines)}: no 'MOTION' line (file truncated?)")
    p = _Parser(path, _tokens("\n".join(lines[:m_line])))
    p.expect("HIERARCHY")
    p.expect("ROOT")
    name, line = p.next("root name")
    p.joint(name, line, -1)
    if p.i < len(p.tokens):
        raise p.error(f"unexpected {p.tokens[p.i][0][:30]!r} after the root joint")
    n_frames, frame_time = _motion_header(path, lines, m_line)
    frames = _motion_rows(path, lines, m_line + 3, p.n_channels, n_frames)
    return Bvh(path, p.joints, frames, frame_time)


def _motion_header(path: Path, lines: list[str], m_line: int) -> tuple[int, float]:
    vals = []
    for k, key in ((1, "Frames:"), (2, "Frame Time:")):
        s = lines[m_line + k].strip() if m_line + k < len(lines) else ""
        if not s.startswith(key):
            raise DataError(f"{path}:{m_line + k + 1}: expected '{key} ...', got {s[:30]!r}")
        vals.append(s.removeprefix(key).strip())
    if not vals[0].isascii() or not vals[0].isdigit() or int(vals[0]) < 1:
        raise DataError(f"{path}:{m_line + 2}: Frames: must be an integer >= 1, got {vals[0]!r}")
    try:
        dt = float(vals[1])
    except ValueError:
        dt = math.nan
    if not (math.isfinite(dt) and dt > 0):
        raise DataError(f"{path}:{m_line + 3}: Frame Time: must be > 0 s, got {vals[1]!r}")
    return int(vals[0]), dt


def _motion_rows(path: Path, lines: list[str], start: int, n_ch: int, n_frames: int):
    rows = []
    for j in range(start, len(lines)):
        cells = lines[j].split()
        if not cells:
            continue
        if len(cells) != n_ch:
            raise DataError(
                f"{path}:{j + 1}: {len(cells)} values, expected {n_ch} (one per channel)"
            )
        try:
            row = [float(c) for c in cells]
        except ValueError:
            bad = next(c for c in cells if not _is_float(c))
            raise DataError(f"{path}:{j + 1}: cannot read {bad[:30]!r} as a number") from None
        if not all(math.isfinite(v) for v in row):
            raise DataError(f"{path}:{j + 1}: value not finite")
        rows.append(row)
    if len(rows) != n_frames:
        raise DataError(
            f"{path}:{start - 1}: Frames: {n_frames} but the file has {len(rows)} frame rows"
        )
    return np.array(rows, dtype=float).reshape(n_frames, n_ch)


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _strip(name: str) -> str:
    return name.rsplit(":", 1)[-1]


def bvh_joint(bvh: Bvh, keypoint: str) -> int | None:
    """Index of the BVH joint of a keypoint by :data:`BVH_NAME_MAP`, or None."""
    names = {_strip(n): i for i, n in enumerate(bvh.names)}
    key, side = keypoint, ""
    if keypoint[-2:] in ("_l", "_r"):
        key, side = keypoint[:-2] + "_{s}", keypoint[-1]
    for cand in BVH_NAME_MAP.get(key, []):
        c = cand.replace("{Side}", SIDE_WORDS.get(side, "")).replace("{s}", side)
        if c in names:
            return names[c]
    return None


def guess_length_unit(bvh: Bvh) -> str:
    """The unit of :data:`BVH_UNITS` making hip-to-ankle closest to :data:`TYPICAL_LEG_M`.

    Skeletons without a recognisable leg: the rest pose's largest extent against a
    :data:`TYPICAL_HEIGHT_M` human.
    """
    idx = [bvh_joint(bvh, k) for k in ("hip_l", "knee_l", "ankle_l")]
    length: float
    if all(i is not None for i in idx):
        length = sum(float(np.linalg.norm(bvh.joints[i].offset)) for i in idx[1:] if i is not None)
        typical = TYPICAL_LEG_M
    else:
        rest, _ = _rest(bvh, 1.0)
        length, typical = float(np.max(np.ptp(rest, axis=0))), TYPICAL_HEIGHT_M
    if not length > 0:
        return "m"
    return min(BVH_UNITS, key=lambda u: abs(math.log(length * BVH_UNITS[u] / typical)))


def read_bvh(path: str | Path, units: str | None = None) -> Motion:
    """Read a BVH file as a marker motion: every joint and end site's position [m].

    Args:
        path: The file.
        units: One of :data:`BVH_UNITS`; default :func:`guess_length_unit`.

    Returns:
        A :class:`Motion` (markers named as the joints, ``meta['frame'] = 'bvh'``: the
        file's frame, usually Y up; ``meta['units']``).
    """
    bvh = read_bvh_file(path)
    unit = _unit_of(bvh, units)
    pos, _ = bvh.forward_kinematics(BVH_UNITS[unit])
    return Motion(
        time=np.arange(len(bvh.frames)) * bvh.frame_time,
        marker_names=bvh.names,
        markers=pos,
        source=str(path),
        meta={"format": "bvh", "frame": "bvh", "units": unit, "data_rate_hz": 1 / bvh.frame_time},
    )


def _unit_of(bvh: Bvh, units: str | None) -> str:
    if units is None:
        return guess_length_unit(bvh)
    if units not in BVH_UNITS:
        raise DataError(unknown_name("BVH length unit", units, BVH_UNITS, str(bvh.path)))
    return units


def keypoints_from_bvh(bvh: Bvh | str | Path, units: str | None = None) -> Motion:
    """Keypoint motion (:mod:`casretarget.io.keypoints`) from a BVH skeleton.

    Joint positions by :data:`BVH_NAME_MAP`; the heel is the point below the ankle at the
    toe's height in the rest pose, carried by the foot joint's rotation; the pelvis front
    and back points lie 0.1 m ahead of and behind the hips along the hips' forward axis
    (left x up, from the hip joints and the hips' rest up axis), so the pelvis orientation
    is the hips joint's.

    Raises:
        DataError: A needed joint is missing (lists the names tried and the file's joints).
    """
    if not isinstance(bvh, Bvh):
        bvh = read_bvh_file(bvh)
    unit = _unit_of(bvh, units)
    pos, rot = bvh.forward_kinematics(BVH_UNITS[unit])
    kp: dict[str, np.ndarray] = {}
    used = {}
    for name in KEYPOINTS:
        if name.startswith(("pelvis_", "heel_")):
            continue
        i = bvh_joint(bvh, name)
        if i is None:
            if name.startswith(("toe_", "shoulder_", "elbow_", "wrist_", "neck")):
                kp[name], used[name] = np.full((len(pos), 3), np.nan), "missing"
                continue
            side = name[-1] if name[-2:] in ("_l", "_r") else ""
            key = name[:-2] + "_{s}" if side else name
            tried = [
                c.replace("{Side}", SIDE_WORDS.get(side, "")).replace("{s}", side)
                for c in BVH_NAME_MAP[key]
            ]
            raise DataError(
                f"{bvh.path}: no joint for keypoint {name} (tried {', '.join(tried)}); joints: "
                f"{', '.join(bvh.names[:40])}"
            )
        kp[name], used[name] = pos[:, i], bvh.names[i]
    rest_pos, _ = _rest(bvh, BVH_UNITS[unit])
    up_rest = _rest_up(bvh, rest_pos)
    for s in ("l", "r"):
        a, t = bvh_joint(bvh, f"ankle_{s}"), bvh_joint(bvh, f"toe_{s}")
        if a is None or t is None:
            kp[f"heel_{s}"] = np.full((len(pos), 3), np.nan)
            continue
        drop = up_rest * float(np.dot(rest_pos[t] - rest_pos[a], up_rest))
        kp[f"heel_{s}"] = pos[:, a] + np.einsum("nij,j->ni", rot[:, a], drop)
        used[f"heel_{s}"] = f"{bvh.names[a]} at {bvh.names[t]} height (rest pose)"
    root = bvh_joint(bvh, "pelvis")
    left = _unit(kp["hip_l"] - kp["hip_r"])
    up = np.einsum("nij,j->ni", rot[:, root], up_rest)
    fwd = _unit(np.cross(left, up))
    kp["pelvis_front"] = kp["pelvis"] + 0.1 * fwd
    kp["pelvis_back"] = kp["pelvis"] - 0.1 * fwd
    kp["pelvis"] = (kp["hip_l"] + kp["hip_r"]) / 2
    pts = np.stack([kp[k] for k in KEYPOINTS], axis=1)
    to_robot = robot_aligned_rotation(kp, str(bvh.path))
    meta = {
        "format": "bvh",
        "units": unit,
        "data_rate_hz": 1 / bvh.frame_time,
        "keypoints": {"set": "bvh", "rules": used},
    }
    return keypoint_motion(
        np.arange(len(pos)) * bvh.frame_time, pts @ to_robot.T, str(bvh.path), meta
    )


def _unit(v: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _rest(bvh: Bvh, unit_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Joint positions (J, 3) [m] and rotations of the rest pose (all channels zero)."""
    zero = Bvh(bvh.path, bvh.joints, np.zeros((1, bvh.frames.shape[1])), bvh.frame_time)
    pos, rot = zero.forward_kinematics(unit_m)
    return pos[0], rot[0]


def _rest_up(bvh: Bvh, rest_pos: np.ndarray) -> np.ndarray:
    """Coordinate axis pointing up in the rest pose (from the ankles to the hips)."""
    h, a = bvh_joint(bvh, "hip_l"), bvh_joint(bvh, "ankle_l")
    d = rest_pos[h] - rest_pos[a]
    k = int(np.argmax(np.abs(d)))
    up = np.zeros(3)
    up[k] = np.sign(d[k])
    return up
