"""The FPCA problem file (schema in :mod:`casretarget.fpca.pipeline`): validation.

Validated with the same typed field readers as run problems (:mod:`casretarget.base.fields`,
as in :mod:`casretarget.config.problem`): every error is one line
``<file>: <dotted.field>: <what is wrong>, got <value>`` (``classes.a[0].subject``), unknown
keys list the valid ones, and ``bool`` never passes for a number (the earlier hand-written
validator read ``slowdown: true`` as 1.0). The settings shared with every per-motion run
problem (``dt``, ``n_basis``, ``tolerances``, ``solver`` ...) are validated by building one
such problem (:func:`motion_problem`), so they obey exactly the run problem's rules.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from casretarget.base import fields as cf
from casretarget.base.errors import ConfigError, unknown_name
from casretarget.base.fields import Where
from casretarget.base.yaml_io import read_yaml
from casretarget.config.problem import Problem, problem_from_dict

FPCA_KEYS = {
    "name",
    "description",
    "robot",
    "joint_map",
    "dt",
    "slowdown",
    "n_basis",
    "tolerances",
    "alignment",
    "classes",
    "synthesis",
    "max_motions_per_file",
    "split_signal",
    "solver",
    "regularisation",
    "tracking",
    "simulation",
    "centring",
    "standardise",
    "standardise_floor",
    "joint_weights",
}
CENTRINGS = ("grand", "subject")
ALIGNMENT_METHODS = ("landmark", "linear")
SHARED_KEYS = ("dt", "n_basis", "tolerances", "solver", "regularisation", "tracking", "simulation")
ALIGNMENT_KEYS = {"method", "before_s", "after_s", "n_samples"}
SYNTHESIS_KEYS = {"pair", "u", "variance", "n_components"}
ENTRY_KEYS = {"file", "synthetic", "repetitions", "subject"}
DEFAULT_SOLVER = {"name": "ipopt", "options": {"linear_solver": "mumps"}}
DEFAULT_U = (0.3, 0.5, 0.7)


@dataclass
class FpcaConfig:
    """A validated FPCA problem file (fields as in the schema of :mod:`casretarget.fpca.pipeline`).

    Attributes:
        name: Problem name (results folder name).
        description: Free text.
        robot: Built-in robot name or robot ``.yaml``.
        joint_map: Built-in joint map or joint-map ``.yaml``.
        slowdown: Time scaling of every input (2 = half speed).
        alignment: ``method`` (landmark / linear) and the options given
            (``before_s``, ``after_s`` [s], ``n_samples``).
        classes: Class name -> entries (``file`` / ``synthetic``, ``repetitions``, ``subject``).
        pair: The two classes blended by the synthesis.
        u: Blend factors in [0, 1] (1 = the first class of ``pair``).
        variance: Explained-variance ratio the synthesis components reach.
        n_components: Synthesis components (overrides ``variance``), None = from ``variance``.
        max_motions_per_file: Cap on repetitions per recording, None = all.
        split_signal: Coordinate whose peaks split a recording into repetitions.
        shared: Settings passed to every per-motion run problem (dt, n_basis, solver ...).
        path: The problem file.
        centring: ``grand`` or ``subject``.
        standardise: Weight every joint by 1 / sd^2.
        standardise_floor: Floor of the sd, times the median joint sd.
        joint_weights: Joint name -> weight > 0, None = all 1.
    """

    name: str
    description: str
    robot: str
    joint_map: str
    slowdown: float
    alignment: dict
    classes: dict[str, list[dict]]
    pair: tuple[str, str]
    u: list[float]
    variance: float
    n_components: int | None
    max_motions_per_file: int | None
    split_signal: str
    shared: dict
    path: Path
    centring: str = "grand"
    standardise: bool = False
    standardise_floor: float = 0.1
    joint_weights: dict | None = None


def load_fpca_config(path: str | Path) -> FpcaConfig:
    """Read and validate an FPCA problem file (errors name the file and field)."""
    return fpca_config_from_dict(read_yaml(path, "FPCA problem file"), Path(path))


def fpca_config_from_dict(raw, path: Path) -> FpcaConfig:
    """Validate a parsed FPCA problem file.

    Args:
        raw: The parsed YAML.
        path: The file it came from (used in messages and to resolve relative files).

    Raises:
        ConfigError: ``<file>: <dotted.field>: <what is wrong>`` (one line).
    """
    where = Where(str(path))
    if not isinstance(raw, dict):
        raise where.error(f"an FPCA problem file must be a YAML mapping, got {type(raw).__name__}")
    cf.check_keys(raw, FPCA_KEYS, where)
    cf.require(raw, ("name", "robot", "joint_map", "classes"), where)
    classes = _classes(raw, where)
    pair, us, variance, n_components = _synthesis(raw, list(classes), where)
    shared = {k: raw[k] for k in SHARED_KEYS if k in raw}
    shared.setdefault("solver", DEFAULT_SOLVER)
    cfg = FpcaConfig(
        name=cf.string(raw, "name", where),
        description=cf.string(raw, "description", where, default="", nonempty=False),
        robot=cf.string(raw, "robot", where),
        joint_map=_joint_map_name(raw, where),
        slowdown=cf.number(raw, "slowdown", where, default=1.0, gt=0),
        alignment=_alignment(raw, where),
        classes=classes,
        pair=pair,
        u=us,
        variance=variance,
        n_components=n_components,
        max_motions_per_file=cf.integer(raw, "max_motions_per_file", where, default=None, ge=1),
        split_signal=cf.string(raw, "split_signal", where, default="knee_angle_r"),
        shared=shared,
        path=path,
        centring=cf.choice(raw, "centring", CENTRINGS, where, "grand", "centring"),
        standardise=cf.boolean(raw, "standardise", where, default=False),
        standardise_floor=cf.number(raw, "standardise_floor", where, default=0.1, gt=0),
        joint_weights=_joint_weights(raw, where),
    )
    # the shared settings (name, robot, joint map, dt, n_basis, tolerances, solver ...) with a
    # dummy input, by the run problem's own rules
    motion_problem(cfg, cfg.name, {"file": "check"}, None)
    return cfg


def _joint_map_name(raw: dict, where: Where) -> str:
    """``joint_map``: a built-in map or a ``.yaml`` path, named as the FPCA file's own field
    (the per-motion problem would report it as ``input.joint_map``)."""
    from casretarget.robots.joint_map import builtin_joint_maps

    jm = cf.string(raw, "joint_map", where)
    if Path(jm).suffix in (".yaml", ".yml"):
        if not Path(jm).is_file():
            raise where.at("joint_map").error(f"joint map {jm} does not exist")
    elif jm not in builtin_joint_maps():
        raise ConfigError(
            unknown_name("joint map", jm, builtin_joint_maps(), str(where.at("joint_map")))
            + " or a path to a joint map .yaml"
        )
    return jm


def _alignment(raw: dict, where: Where) -> dict:
    """``alignment``: method (default landmark) and the options given."""
    w = where.at("alignment")
    al = cf.mapping(raw.get("alignment"), w)
    cf.check_keys(al, ALIGNMENT_KEYS, w)
    out: dict = {
        "method": cf.choice(al, "method", ALIGNMENT_METHODS, w, "landmark", "alignment method")
    }
    for k in ("before_s", "after_s"):
        if k in al:
            out[k] = cf.number(al, k, w, default=None, ge=0)
    if "n_samples" in al:
        out["n_samples"] = cf.integer(al, "n_samples", w, default=None, ge=2)
    return out


def _classes(raw: dict, where: Where) -> dict[str, list[dict]]:
    """``classes``: at least 2 class names, each a non-empty list of entries."""
    w = where.at("classes")
    classes_raw = raw["classes"]
    if not isinstance(classes_raw, dict) or len(classes_raw) < 2:
        raise w.error(
            f"must map at least 2 class names to lists of files, got {cf.show(classes_raw)}"
        )
    classes: dict[str, list[dict]] = {}
    for cls, entries in classes_raw.items():
        wc = w.at(cls)
        if not isinstance(entries, list) or not entries:
            raise wc.error(
                f"must be a non-empty list of files or {{synthetic: ...}}, got {cf.show(entries)}"
            )
        classes[str(cls)] = [_entry(e, cf.index(wc, i)) for i, e in enumerate(entries)]
    return classes


def _entry(e, where: Where) -> dict:
    """One class entry: a file name, ``{file, repetitions, subject}`` or ``{synthetic}``."""
    if isinstance(e, str):
        e = {"file": e}
    if not isinstance(e, dict):
        raise where.error(f"must be a file name or a mapping, got {cf.show(e)}")
    cf.check_keys(e, ENTRY_KEYS, where)
    if ("file" in e) == ("synthetic" in e):
        raise where.error("needs exactly one of 'file' or 'synthetic'")
    if "file" in e:
        cf.string(e, "file", where)
    else:
        cf.mapping(e["synthetic"], where.at("synthetic"), optional=False)
    if "subject" in e:
        cf.string(e, "subject", where)
    reps = e.get("repetitions")
    if reps is not None:
        wr = where.at("repetitions")
        if not isinstance(reps, list):
            raise wr.error(f"must be a list of integers >= 1, got {cf.show(reps)}")
        for i, r in enumerate(reps):
            if isinstance(r, bool) or not isinstance(r, int) or r < 1:
                raise cf.index(wr, i).error(f"must be an integer >= 1, got {cf.show(r)}")
    return dict(e)


def _synthesis(
    raw: dict, names: list[str], where: Where
) -> tuple[tuple[str, str], list[float], float, int | None]:
    """``synthesis``: the class pair, the blend factors u, the variance / component count."""
    w = where.at("synthesis")
    syn = cf.mapping(raw.get("synthesis"), w)
    cf.check_keys(syn, SYNTHESIS_KEYS, w)
    pair = syn.get("pair", names[:2])
    if not isinstance(pair, list) or len(pair) != 2:
        raise w.at("pair").error(f"must be a list of 2 class names, got {cf.show(pair)}")
    for c in pair:
        if not isinstance(c, str) or c not in names:
            raise ConfigError(unknown_name("class", c, names, str(w.at("pair"))))
    us = cf.number_list(syn.get("u", list(DEFAULT_U)), w.at("u"), ge=0.0, le=1.0)
    variance = cf.number(syn, "variance", w, default=0.99, gt=0, le=1)
    n_components = cf.integer(syn, "n_components", w, default=None, ge=1)
    return (pair[0], pair[1]), us, variance, n_components


def _joint_weights(raw: dict, where: Where) -> dict | None:
    """``joint_weights``: ``{joint name: weight > 0}`` (names checked against the robot later)."""
    if raw.get("joint_weights") is None:
        return None
    w = where.at("joint_weights")
    jw = cf.mapping(raw["joint_weights"], w, optional=False)
    if not jw:
        raise w.error("must map joint names to weights > 0, got {}")
    for name in jw:
        if not isinstance(name, str):
            raise w.error(f"keys must be robot joint names, got {name!r}")
    return {name: cf.number(jw, name, w, gt=0) for name in jw}


def motion_problem(cfg: FpcaConfig, name: str, source: dict, repetition: int | None) -> Problem:
    """A per-motion run problem with the FPCA file's shared settings.

    Args:
        cfg: The FPCA problem.
        name: The run problem's name (a plain folder name).
        source: ``{"file": ...}`` or ``{"synthetic": {...}}``.
        repetition: 1-based repetition of the recording, None for all of it.
    """
    inp = {
        **source,
        "joint_map": cfg.joint_map,
        "slowdown": cfg.slowdown,
        "split_signal": cfg.split_signal,
    }
    if repetition is not None:
        inp["repetition"] = repetition
    raw = {
        "name": name,
        "description": cfg.description,
        "robot": cfg.robot,
        "input": inp,
        **cfg.shared,
    }
    return problem_from_dict(raw, cfg.path)
