"""Human keypoints (joint centres) from optical markers, for marker-only retargeting.

A **keypoint motion** is a :class:`~casretarget.base.motion.Motion` whose markers are the
keypoints :data:`KEYPOINTS` (hip, knee, ankle, heel, toe, shoulder, elbow, wrist per side;
neck; ``pelvis`` = mid hip centres, ``pelvis_front``/``pelvis_back`` = mid ASIS/PSIS, which
fix the pelvis orientation) in a **robot-aligned frame** (x forward = the subject's initial
facing, y left, z up; ``meta['frame'] = 'robot'``), and whose coordinates are the knee
flexion angles ``knee_angle_r``/``knee_angle_l`` [rad] computed from the keypoints (so that
:func:`~casretarget.io.motion_ops.split_repetitions` splits them as a ``.mot``). Crop,
slow-down and resampling then work unchanged. Missing markers stay NaN: a keypoint is NaN
in every frame where a marker it needs is missing.

Marker sets (:data:`MARKER_SETS`): ``opencap`` (OpenCap lab set: ``r.ASIS``, ``r_knee``,
``r_mknee``, ...), ``plug_in_gait`` (``LASI``, ``LKNE``, ``LANK``, ...) and ``cmu``
(Vicon/CMU style of ``squat.c3d``: ``LFWT``, ``LKNE``/``LKNI``, ``LHEL``, ...). ``auto``
strips subject prefixes (``Subject:LKNE`` -> ``LKNE``) and takes the set whose required
markers are all present. A user set is a YAML file of the same form as the built-in
definitions (see :func:`marker_set_from_dict`).

Joint-centre rules:

* hip: a hip-centre marker when the set has one (``R_HJC``), else the Harrington et al.
  (2007, J Biomech 40:595) regression from the ASIS/PSIS markers in the pelvis frame:
  ``x = -0.24 PD - 9.9 mm`` (anterior), ``y = -0.30 PW - 10.9 mm`` (superior),
  ``z = +-(0.33 PW + 7.3 mm)`` (lateral), PW = inter-ASIS, PD = mid-ASIS to mid-PSIS;
* knee, ankle, elbow, wrist: midpoint of the lateral and medial markers when both exist,
  else the lateral marker moved medially by ``medial_m`` along the pelvis lateral axis
  (knee 0.05 m, ankle 0.035 m: about half a knee/ankle width plus a marker radius);
* neck: the thorax top, midway between C7 and the jugular notch (``CLAV``, or OpenCap's
  two ``Sternum`` markers; a marker listed twice counts twice in the mean), else C7 alone
  (C7 lies ~7 cm behind the cervical joint centre: on TALOS, whose trunk pitch stops at
  -0.26 rad, C7 as the neck pinned the trunk at that limit and left its yaw undetermined);
* heel, toe, shoulder: a marker (or the mean of two).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from casretarget.base import fields as cf
from casretarget.base.errors import ConfigError, DataError, unknown_name
from casretarget.base.fields import Where
from casretarget.base.motion import Motion
from casretarget.base.yaml_io import read_yaml

SIDES = ("l", "r")
SEGMENT_KEYPOINTS = ("hip", "knee", "ankle", "heel", "toe", "shoulder", "elbow", "wrist")
#: Keypoint names of every keypoint motion, in this order.
KEYPOINTS = (
    "pelvis",
    "pelvis_front",
    "pelvis_back",
    "neck",
    *(f"{k}_{s}" for k in SEGMENT_KEYPOINTS for s in SIDES),
)
KNEE_COORDINATES = {"r": "knee_angle_r", "l": "knee_angle_l"}
#: Default medial offsets of a lone lateral marker to the joint centre [m].
DEFAULT_MEDIAL_M = {"knee": 0.05, "ankle": 0.035, "elbow": 0.03, "wrist": 0.0}
MM = 1e-3

# Built-in sets. Per keypoint: a list of alternatives, the first whose markers are all
# present is used; each alternative is {markers: [...]} (mean) and optionally medial_m.
# ``{side}``-free names; ``L``/``R`` variants are written out by _sided().
_OPENCAP = {
    "pelvis": {"asis": ["L.ASIS", "r.ASIS"], "psis": ["L.PSIS", "r.PSIS"]},
    "keypoints": {
        "neck": [
            {"markers": ["C7", "C7", "R_Sternum", "L_Sternum"]},
            {"markers": ["C7", "Sternum"]},
            {"markers": ["C7"]},
        ],
        "hip_{s}": [{"markers": ["{S}_HJC"]}],
        "knee_{s}": [{"markers": ["{s}_knee", "{s}_mknee"]}, {"markers": ["{s}_knee"]}],
        "ankle_{s}": [{"markers": ["{s}_ankle", "{s}_mankle"]}, {"markers": ["{s}_ankle"]}],
        "heel_{s}": [{"markers": ["{s}_calc"]}],
        "toe_{s}": [{"markers": ["{s}_toe"]}],
        "shoulder_{s}": [{"markers": ["{S}_Shoulder"]}],
        "elbow_{s}": [{"markers": ["{S}_elbow_lat", "{S}_elbow_med"]}],
        "wrist_{s}": [{"markers": ["{S}_wrist_radius", "{S}_wrist_ulna"]}],
    },
    "lower_r": "r",  # OpenCap writes the right side r_ and the left side L_
}
_PLUG_IN_GAIT = {
    "pelvis": {"asis": ["LASI", "RASI"], "psis": ["LPSI", "RPSI"]},
    "keypoints": {
        "neck": [{"markers": ["C7", "CLAV"]}, {"markers": ["C7"]}],
        "knee_{s}": [{"markers": ["{S}KNE"]}],
        "ankle_{s}": [{"markers": ["{S}ANK"]}],
        "heel_{s}": [{"markers": ["{S}HEE"]}],
        "toe_{s}": [{"markers": ["{S}TOE"]}],
        "shoulder_{s}": [{"markers": ["{S}SHO"]}],
        "elbow_{s}": [{"markers": ["{S}ELB"]}],
        "wrist_{s}": [{"markers": ["{S}WRA", "{S}WRB"]}],
    },
}
_CMU = {
    "pelvis": {"asis": ["LFWT", "RFWT"], "psis": ["LBWT", "RBWT"]},
    "keypoints": {
        "neck": [{"markers": ["C7", "CLAV"]}, {"markers": ["C7"]}],
        "knee_{s}": [{"markers": ["{S}KNE", "{S}KNI"]}, {"markers": ["{S}KNE"]}],
        "ankle_{s}": [{"markers": ["{S}ANK"]}],
        "heel_{s}": [{"markers": ["{S}HEL"]}],
        "toe_{s}": [{"markers": ["{S}TOE"]}],
        "shoulder_{s}": [{"markers": ["{S}FSH", "{S}BSH"]}],
        "elbow_{s}": [{"markers": ["{S}ELB", "{S}IEL"]}, {"markers": ["{S}ELB"]}],
        "wrist_{s}": [{"markers": ["{S}OWR", "{S}IWR"]}],
    },
}


@dataclass
class KeypointRule:
    """How one keypoint is computed from markers.

    Attributes:
        alternatives: Marker lists, first complete one used; the keypoint is their mean.
        medial_m: Medial shift when the chosen list has a single (lateral) marker [m].
    """

    alternatives: list[list[str]]
    medial_m: float = 0.0


@dataclass
class MarkerSet:
    """A marker set: pelvis markers and one rule per keypoint.

    Attributes:
        name: Set name (``opencap``, ``plug_in_gait``, ``cmu`` or the file stem).
        asis: Left and right ASIS (front waist) markers.
        psis: Left and right PSIS (back waist) markers.
        rules: Keypoint name -> :class:`KeypointRule` (hips absent: regression).
    """

    name: str
    asis: list[str]
    psis: list[str]
    rules: dict[str, KeypointRule] = field(default_factory=dict)

    def required(self) -> list[str]:
        """Markers without which the set cannot give hips, knees and ankles."""
        need = [*self.asis, *self.psis]
        for s in SIDES:
            for k in ("knee", "ankle", "heel", "toe"):
                rule = self.rules.get(f"{k}_{s}")
                if rule is not None:
                    need.append(rule.alternatives[-1][0])
        return list(dict.fromkeys(need))


def _sided(name: str, side: str, lower_r: bool) -> str:
    """Marker name for one side: ``{S}`` -> L/R, ``{s}`` -> l/r (OpenCap: r/L)."""
    upper = side.upper()
    lower = ("r" if side == "r" else "L") if lower_r else side  # OpenCap: r_knee, L_knee
    return name.replace("{s}", lower).replace("{S}", upper)


def marker_set_from_dict(cfg, name: str = "<dict>", where: Where | None = None) -> MarkerSet:
    """Build a :class:`MarkerSet` from its YAML form.

    Form::

        pelvis: {asis: [LASI, RASI], psis: [LPSI, RPSI]}   # left, right
        keypoints:
          knee_l: {markers: [LKNE, LKNI]}                  # mean of the markers
          ankle_l: {markers: [LANK], medial_m: 0.035}      # lateral marker moved medially
          hip_l: {markers: [L_HJC]}                        # optional (else regression)

    Each keypoint may also be a list of such entries (first complete one used). Keypoint
    names: :data:`KEYPOINTS` except ``pelvis*``.

    Raises:
        ConfigError: ``<file>: <field>: <what is wrong>`` (one line).
    """
    where = where or Where(name)
    if not isinstance(cfg, dict):
        raise where.error("a marker set must be a mapping with 'pelvis' and 'keypoints'")
    cf.check_keys(cfg, ("name", "description", "pelvis", "keypoints", "lower_r"), where)
    cf.require(cfg, ("pelvis", "keypoints"), where)
    wp = where.at("pelvis")
    pel = cf.mapping(cfg["pelvis"], wp, optional=False)
    cf.check_keys(pel, ("asis", "psis"), wp)
    cf.require(pel, ("asis", "psis"), wp)
    for k in ("asis", "psis"):
        v = pel[k]
        if not (isinstance(v, list) and len(v) == 2 and all(isinstance(m, str) for m in v)):
            raise wp.at(k).error(f"must be [left marker, right marker], got {v!r}")
    wk = where.at("keypoints")
    kps = cf.mapping(cfg["keypoints"], wk, optional=False)
    lower_r = bool(cfg.get("lower_r"))
    valid = [k for k in KEYPOINTS if not k.startswith("pelvis")]
    rules = {}
    for key, spec in kps.items():
        names = [key] if "{s}" not in str(key) else [str(key).replace("{s}", s) for s in SIDES]
        for kname in names:
            if kname not in valid:
                raise ConfigError(unknown_name("keypoint", kname, valid, str(wk)))
            side = kname[-1]
            alts = spec if isinstance(spec, list) else [spec]
            lists, medial = [], None
            for i, alt in enumerate(alts):
                wa = wk.at(key) if len(alts) == 1 else wk.at(key).at(i)
                alt = cf.mapping(alt, wa, optional=False)
                cf.check_keys(alt, ("markers", "medial_m"), wa)
                ms = alt.get("markers")
                if not (isinstance(ms, list) and ms and all(isinstance(m, str) for m in ms)):
                    raise wa.at("markers").error(f"must be a list of marker names, got {ms!r}")
                lists.append([_sided(m, side, lower_r) for m in ms])
                if "medial_m" in alt:
                    medial = cf.number(alt, "medial_m", wa, ge=0, le=0.2)
            joint = kname.rsplit("_", 1)[0]
            rules[kname] = KeypointRule(
                lists, DEFAULT_MEDIAL_M.get(joint, 0.0) if medial is None else medial
            )
    return MarkerSet(str(cfg.get("name", name)), list(pel["asis"]), list(pel["psis"]), rules)


BUILTIN_SETS = {"opencap": _OPENCAP, "plug_in_gait": _PLUG_IN_GAIT, "cmu": _CMU}
MARKER_SETS = tuple(BUILTIN_SETS)


def builtin_marker_set(name: str) -> MarkerSet:
    """One of :data:`MARKER_SETS` (error lists them)."""
    if name not in BUILTIN_SETS:
        raise ConfigError(unknown_name("marker set", name, MARKER_SETS) + " or a marker-set .yaml")
    return marker_set_from_dict(BUILTIN_SETS[name], name)


def load_marker_set(name_or_path: str) -> MarkerSet:
    """A built-in set by name or a user set from a ``.yaml`` file."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml"):
        return marker_set_from_dict(read_yaml(p, "marker set"), p.stem, Where(str(p)))
    return builtin_marker_set(str(name_or_path))


def strip_prefix(label: str) -> str:
    """Marker label without a Vicon subject prefix (``Sehoon:LKNE`` -> ``LKNE``)."""
    return label.rsplit(":", 1)[-1].strip()


def recognise_marker_set(labels: list[str], where: str = "motion") -> MarkerSet:
    """The built-in set whose required markers are all among ``labels`` (prefixes stripped).

    Raises:
        DataError: No set matches; the message lists, per set, the markers it lacks.
    """
    have = {strip_prefix(m) for m in labels}
    missing = {}
    for name in MARKER_SETS:
        ms = builtin_marker_set(name)
        lack = [m for m in ms.required() if m not in have]
        if not lack:
            return ms
        missing[name] = lack
    detail = "; ".join(f"{n} lacks {', '.join(v)}" for n, v in missing.items())
    raise DataError(
        f"{where}: markers match no known marker set ({detail}); give input.keypoints as a "
        "marker-set .yaml (pelvis: {asis, psis}, keypoints: {knee_l: {markers: [...]}, ...})"
    )


def _unit(v: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / np.linalg.norm(v, axis=-1, keepdims=True)


def pelvis_axes(asis_l, asis_r, psis_l, psis_r) -> tuple[np.ndarray, np.ndarray]:
    """Pelvis origin (mid-ASIS) and axes per frame.

    Returns:
        ``(origin (N, 3), R (N, 3, 3))``: columns of ``R`` are x anterior, y left, z up
        (NaN where a marker is missing).
    """
    mid_a = (asis_l + asis_r) / 2
    mid_p = (psis_l + psis_r) / 2
    y = _unit(asis_l - asis_r)
    fwd = mid_a - mid_p
    x = _unit(fwd - np.sum(fwd * y, axis=-1, keepdims=True) * y)
    z = np.cross(x, y)
    return mid_a, np.stack([x, y, z], axis=-1)


def harrington_hip_centres(asis_l, asis_r, psis_l, psis_r) -> dict[str, np.ndarray]:
    """Hip joint centres (N, 3) [m] by the Harrington et al. (2007) regression.

    Args:
        asis_l, asis_r, psis_l, psis_r: Marker positions (N, 3) [m].

    Returns:
        ``{'hip_l': ..., 'hip_r': ...}``.
    """
    origin, rot = pelvis_axes(asis_l, asis_r, psis_l, psis_r)
    pw = np.linalg.norm(asis_l - asis_r, axis=-1) / MM
    pd = np.linalg.norm((asis_l + asis_r) / 2 - (psis_l + psis_r) / 2, axis=-1) / MM
    out = {}
    for s, sign in (("l", 1.0), ("r", -1.0)):
        local = (
            np.stack([-0.24 * pd - 9.9, sign * (0.33 * pw + 7.3), -0.30 * pw - 10.9], axis=-1) * MM
        )
        out[f"hip_{s}"] = origin + np.einsum("nij,nj->ni", rot, local)
    return out


def _up_axis(m: dict[str, np.ndarray], where: str) -> np.ndarray:
    """Unit vector of the lab's vertical: the coordinate axis along which the neck (else the
    pelvis) lies farthest from the ankles (else the knees), median over frames."""
    d = np.full(3, np.nan)
    for top in ("neck", "pelvis"):
        for low in ("ankle", "knee"):
            dd = m[top] - (m[f"{low}_l"] + m[f"{low}_r"]) / 2
            if np.all(np.isfinite(dd), axis=1).any():
                d = np.nanmedian(dd, axis=0)
                break
        if np.all(np.isfinite(d)):
            break
    if not np.all(np.isfinite(d)):
        raise DataError(f"{where}: cannot find the vertical: neck/pelvis or ankles/knees missing")
    k = int(np.argmax(np.abs(d)))
    up = np.zeros(3)
    up[k] = np.sign(d[k])
    return up


def robot_aligned_rotation(kp: dict[str, np.ndarray], where: str) -> np.ndarray:
    """Rotation lab -> robot-aligned frame (z = lab vertical, x = initial facing)."""
    z = _up_axis(kp, where)
    fwd = kp["pelvis_front"] - kp["pelvis_back"]
    fwd = fwd - np.outer(fwd @ z, z)
    ok = np.flatnonzero(np.all(np.isfinite(fwd), axis=1))
    if ok.size == 0:
        raise DataError(f"{where}: pelvis markers (ASIS/PSIS) never all measured")
    x = fwd[ok[: max(1, min(50, ok.size))]].mean(axis=0)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z])  # rows: robot axes in lab coordinates


def knee_flexion(hip: np.ndarray, knee: np.ndarray, ankle: np.ndarray) -> np.ndarray:
    """Knee flexion (N,) [rad]: angle between thigh and shank, 0 = straight leg."""
    a = _unit(knee - hip)
    b = _unit(ankle - knee)
    return np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0))


def keypoints_from_markers(motion: Motion, marker_set: str | MarkerSet = "auto") -> Motion:
    """Keypoint motion (see the module docstring) from a marker motion.

    Args:
        motion: A marker motion (``.trc``/``.c3d``), in any lab frame with a vertical axis.
        marker_set: ``auto``, a built-in set name, a marker-set ``.yaml`` path or a set.

    Returns:
        The keypoint motion: markers = :data:`KEYPOINTS` [m] in the robot-aligned frame,
        coordinates = knee flexion [rad], ``meta['keypoints']`` = ``{set, rules}``.

    Raises:
        DataError: No marker set matches (lists the missing markers per set).
        ConfigError: Unknown set name or malformed set file.
    """
    where = motion.source or "motion"
    labels = {strip_prefix(m): i for i, m in enumerate(motion.marker_names)}
    if len(labels) != len(motion.marker_names):
        dup = sorted(
            {
                m
                for m in motion.marker_names
                if sum(strip_prefix(o) == strip_prefix(m) for o in motion.marker_names) > 1
            }
        )
        raise DataError(
            f"{where}: markers {', '.join(dup)} have the same label without their subject "
            "prefix (two subjects in one file?)"
        )
    if isinstance(marker_set, MarkerSet):
        ms = marker_set
    elif marker_set == "auto":
        ms = recognise_marker_set(motion.marker_names, where)
    else:
        ms = load_marker_set(marker_set)
    lack = [m for m in ms.required() if m not in labels]
    if lack:
        raise DataError(
            f"{where}: marker set {ms.name} needs markers {', '.join(lack)} that the file lacks"
        )
    n = motion.n_frames
    markers = np.asarray(motion.markers)

    def get(name: str) -> np.ndarray:
        return markers[:, labels[name], :]

    asis_l, asis_r = get(ms.asis[0]), get(ms.asis[1])
    psis_l, psis_r = get(ms.psis[0]), get(ms.psis[1])
    _, rot = pelvis_axes(asis_l, asis_r, psis_l, psis_r)
    kp: dict[str, np.ndarray] = {
        "pelvis_front": (asis_l + asis_r) / 2,
        "pelvis_back": (psis_l + psis_r) / 2,
    }
    used: dict[str, str] = {}
    regression = harrington_hip_centres(asis_l, asis_r, psis_l, psis_r)
    for name in KEYPOINTS:
        if name.startswith("pelvis"):
            continue
        rule = ms.rules.get(name)
        alt = None
        if rule is not None:
            alt = next((a for a in rule.alternatives if all(m in labels for m in a)), None)
        if alt is None:
            if name.startswith("hip_"):
                kp[name], used[name] = regression[name], "Harrington 2007 regression"
            else:
                kp[name], used[name] = np.full((n, 3), np.nan), "missing"
            continue
        p = np.mean([get(m) for m in alt], axis=0)
        side = name[-1]
        if len(alt) == 1 and rule is not None and rule.medial_m > 0:
            medial = rot[:, :, 1] * (-1.0 if side == "l" else 1.0)
            p = p + rule.medial_m * medial
        kp[name] = p
        used[name] = " + ".join(alt) + (
            f" (medial {rule.medial_m} m)"
            if len(alt) == 1 and rule is not None and rule.medial_m > 0
            else ""
        )
    kp["pelvis"] = (kp["hip_l"] + kp["hip_r"]) / 2
    used["pelvis"] = "mid hip centres"
    to_robot = robot_aligned_rotation(kp, where)
    pts = np.stack([kp[k] for k in KEYPOINTS], axis=1) @ to_robot.T
    return keypoint_motion(
        motion.time,
        pts,
        source=motion.source,
        meta=dict(motion.meta, keypoints={"set": ms.name, "rules": used}),
    )


def keypoint_motion(time, points: np.ndarray, source: str = "", meta: dict | None = None):
    """A keypoint :class:`Motion` from (N, len(KEYPOINTS), 3) points in the robot frame.

    Adds the knee flexion coordinates (:data:`KNEE_COORDINATES`) [rad].
    """
    idx = {k: i for i, k in enumerate(KEYPOINTS)}
    knees = np.stack(
        [
            knee_flexion(
                points[:, idx[f"hip_{s}"]],
                points[:, idx[f"knee_{s}"]],
                points[:, idx[f"ankle_{s}"]],
            )
            for s in ("r", "l")
        ],
        axis=1,
    )
    return Motion(
        time=np.asarray(time, float),
        coordinate_names=[KNEE_COORDINATES["r"], KNEE_COORDINATES["l"]],
        coordinates=knees,
        marker_names=list(KEYPOINTS),
        markers=points,
        source=source,
        meta=dict(meta or {}, frame="robot"),
    )
