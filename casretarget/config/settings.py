"""Typed sections of a problem file: tolerances, regularisation, simulation.

Each section is a frozen dataclass whose fields carry their default (written once, here) and
their valid range (in the field's metadata: ``gt``/``ge`` of
:func:`casretarget.base.fields.number`).
:func:`numbers_from_dict` validates a parsed YAML mapping against such a dataclass with the
messages of :mod:`casretarget.base.fields` (``<file>: tolerances.foot_slip_m: must be > 0, got
-0.001``, unknown keys listing the valid ones).

Adding a tolerance = one field here (read by the constraint term that declares it in its
``tolerance_fields``, :mod:`casretarget.smoothing.constraints`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar

from casretarget.base import fields as cf
from casretarget.base.fields import Where

T = TypeVar("T")


def number_field(default: float, *, gt: float | None = None, ge: float | None = None) -> Any:
    """A dataclass field holding a number with a default and a valid range."""
    return field(default=default, metadata={"gt": gt, "ge": ge})


def choice_field(default: str, choices: tuple[str, ...]) -> Any:
    """A dataclass field holding one of ``choices`` (a string) with a default."""
    return field(default=default, metadata={"choices": choices})


#: Joint torques the MuJoCo check adds to its servos (``simulation.feedforward``).
FEEDFORWARD_MODES = ("inverse_dynamics", "gravity", "none")


class Section:
    """Mixin of the typed sections: dict views for reports and dict-style readers."""

    def as_dict(self) -> dict[str, Any]:
        """The section as a plain dict (field order), e.g. for ``report.json``."""
        return dataclasses.asdict(self)  # type: ignore[call-overload]

    def __getitem__(self, key: str) -> Any:
        """``section["foot_slip_m"]`` as ``section.foot_slip_m`` (callers written for dicts)."""
        if key not in self.keys():
            raise KeyError(key)
        return getattr(self, key)

    @classmethod
    def keys(cls) -> list[str]:
        """Field names (the valid keys of the YAML section)."""
        return [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]


def numbers_from_dict(
    cls: type[T], raw: Mapping | None, where: Where, null_is_default: bool = True
) -> T:
    """Validate a mapping of numbers against the dataclass ``cls`` (see :func:`number_field`).

    Args:
        cls: A dataclass whose fields are all :func:`number_field` or :func:`choice_field`.
        raw: The parsed YAML section (``None`` = absent: all defaults).
        where: Location of the section (``<file>: tolerances``).
        null_is_default: Whether an empty YAML value (``key:``) means the default (else it is
            a wrong type: ``must be a number, got None``).

    Raises:
        ConfigError: Not a mapping, unknown key (lists the valid keys), not a number, out of
            range.
    """
    d = cf.mapping(raw, where)
    fs = dataclasses.fields(cls)  # type: ignore[arg-type]
    cf.check_keys(d, [f.name for f in fs], where)
    values: dict[str, Any] = {}
    for f in fs:
        if f.name in d and "choices" in f.metadata:
            values[f.name] = cf.choice(d, f.name, f.metadata["choices"], where, f.default)
        elif f.name in d:
            kw: dict[str, Any] = {"default": f.default} if null_is_default else {}
            values[f.name] = cf.number(
                d, f.name, where, gt=f.metadata["gt"], ge=f.metadata["ge"], **kw
            )
    return cls(**values)


@dataclass(frozen=True)
class Tolerances(Section):
    """Contact and balance tolerances of the constraint terms.

    Attributes:
        foot_height_m: Sole centre height above the ground, both ways [m]. Default 1 mm:
            0.5 and 0.3 mm on the 12 shipped problems (``results/bench/cop_gap_foot_height.md``)
            cost tracking 0-2 %, up to 12 more iterations, and moved the simulated CoP
            prediction both ways (TALOS squat 7.1 -> 6.4 mm, G1 squat 5.0 -> 5.9 mm); the
            soles already lift <= 0.12 mm in MuJoCo.
        foot_tilt_deg: Sole tilt from horizontal [deg]. Default 0.1 (it was 0.5): the optimum
            sits on this band, and a sole tilted by it lands flat in the MuJoCo check, which
            turns the whole robot (``results/bench/cop_gap.md``: with 0.1 and the ends at
            rest, 11 of the 12 shipped problems keep their simulated CoP >= 5 mm inside the
            support, against 5 of 12; tracking -2.9 .. +1.9 %).
        foot_slip_m: Horizontal sole motion over the trial [m].
        foot_yaw_deg: Sole yaw change over the trial [deg].
        com_margin_m: CoM ground projection at least this far inside the support [m] (signed).
        zmp_margin_m: ZMP at least this far inside the support [m]; < 0 switches the ZMP term
            off (it makes Ipopt ~5x slower on the real squats).
        velocity_scale: Share of the joint velocity limits allowed [-].
        static_torque_ratio: Share of the effort limit the contact-free joints' gravity torque
            may use [-].
        leg_torque_ratio: Share of the effort limit the other joints (legs) may use for the
            quasi-static torques with both soles carrying the weight [-]; < 0 switches the
            term off (default; measured all the same).
        stance_offset_m: Largest fore-aft offset between the feet [m].
        toe_out_deg: Largest toe-out of each foot from the stance heading [deg].
        end_velocity_rad_s: Largest joint speed at the first and the last sample [rad/s]:
            the motion starts and ends (nearly) at rest, as a robot starting from standing
            still must; < 0 switches the term off (measured all the same). Default 0.05:
            exactly 0 makes 58 equality rows, and the interior point then took 139
            iterations on ``g1_squat_opencap`` against 37 with 0.05 (``foot_tilt_deg`` 0.1).
        end_acceleration_rad_s2: Largest joint acceleration at the first and the last sample
            [rad/s^2]: the motion also starts and ends without a jerk; < 0: off. Default 0.15
            (measured: :class:`~casretarget.smoothing.constraints.RestAtEnds`).
        end_base_speed_m_s: Largest speed of the floating base between the first two and the
            last two samples [m/s], each axis: with the rows of ``end_base_*`` on, the whole
            robot starts and ends at rest, not only its joints (the soles may move within
            their tolerances from one sample to the next, and the base with them: G1 squat
            37 mm/s at t0 with the joints at 0.05 rad/s, still 34 mm/s with 0.01 rad/s);
            < 0: off. Default -1 (off): the base rows leave the planned CoP prediction worse
            on g1_sit_to_stand (4.8 -> 5.2 .. 6.1 mm in every setting measured), so problems
            switch them on where they measurably help: jvrc1_squat_markers (0.005, with the
            acceleration rows; its file carries the numbers). They help g1_squat_opencap and
            talos_squat_opencap as much, but Ipopt, those files' solver, then takes
            45 -> 177 and 76 -> 241 iterations, so they stay off there (measured:
            :class:`~casretarget.smoothing.constraints.RestAtEnds`).
        end_base_rate_rad_s: Largest roll, pitch and yaw rate of the floating base there
            [rad/s]; < 0: off. Default -1 (off; 0.01 where on).
        end_base_acceleration_m_s2: Largest base acceleration (central second difference,
            each axis) on the samples within 0.1 s of either end [m/s^2]; < 0: off. Default -1
            (off; 0.1 where on). The speed rows alone are the wrong design: they hold the
            first difference and the base then accelerates hard right after it (G1 squat:
            planned CoP x 24, 25, -5, -40, -43 mm at samples 0-4, min CoP margin 19.6 ->
            9.9 mm in MuJoCo); on samples 0..2 alone the jerk moves to samples 2-4 (-35, -11,
            13, -14, -43 mm, margin 15.9 mm); over 0.1 s the CoP stays flat (-34, -34, -33,
            -34, -35 mm, margin 30.9 mm). The window is fixed (``RestAtEnds.base_window_s``)
            so that the measure, which reads no tolerances, is the rows.
        end_base_angular_acceleration_rad_s2: Largest roll, pitch and yaw second difference
            there [rad/s^2]; < 0: off. Default -1 (off; 0.2 where on).
        torque_ratio: Share of the effort limit every actuated joint may use for the
            whole-body inverse-dynamics torque (legs included; the sole wrenches split as the
            MuJoCo check's feed-forward splits them) [-]; < 0: off (default; measured all the
            same as ``torque_ratio``). Dynamic by lagged rounds
            (:class:`~casretarget.smoothing.constraints.TorqueLimits`: why, and what it costs).
        cop_margin_m: Each sole's own centre of pressure (of the same inverse dynamics) at
            least this far inside its rectangle [m], with its normal force and friction
            (:class:`~casretarget.smoothing.constraints.FootWrench`); < 0: off (default;
            0.01 is the suggested value).
        friction_coefficient: Coulomb friction of the soles on the ground [-] (the pyramid
            inscribed in its cone), with ``cop_margin_m``.
        min_foot_load_ratio: Smallest normal force of each sole, a share of the robot's
            weight [-], with ``cop_margin_m``.
    """

    foot_height_m: float = number_field(1e-3, gt=0)
    foot_tilt_deg: float = number_field(0.1, gt=0)
    foot_slip_m: float = number_field(1e-3, gt=0)
    foot_yaw_deg: float = number_field(0.5, gt=0)
    com_margin_m: float = number_field(0.02)
    zmp_margin_m: float = number_field(-1.0)
    velocity_scale: float = number_field(1.0, gt=0)
    static_torque_ratio: float = number_field(0.8, gt=0)
    leg_torque_ratio: float = number_field(-1.0)
    stance_offset_m: float = number_field(0.02, gt=0)
    toe_out_deg: float = number_field(20.0, gt=0)
    end_velocity_rad_s: float = number_field(0.05)
    end_acceleration_rad_s2: float = number_field(0.15)
    end_base_speed_m_s: float = number_field(-1.0)
    end_base_rate_rad_s: float = number_field(-1.0)
    end_base_acceleration_m_s2: float = number_field(-1.0)
    end_base_angular_acceleration_rad_s2: float = number_field(-1.0)
    torque_ratio: float = number_field(-1.0)
    cop_margin_m: float = number_field(-1.0)
    friction_coefficient: float = number_field(0.7, gt=0)
    min_foot_load_ratio: float = number_field(0.05, ge=0)

    @classmethod
    def from_dict(cls, raw: Mapping | None, where: Where | None = None) -> Tolerances:
        """Validated tolerances from the ``tolerances`` section (absent keys: defaults)."""
        return numbers_from_dict(cls, raw, where or Where("<problem>", "tolerances"), False)

    @classmethod
    def coerce(cls, tol: Tolerances | Mapping | None) -> Tolerances:
        """``tol`` as :class:`Tolerances` (a plain mapping is validated; None: defaults)."""
        return tol if isinstance(tol, Tolerances) else cls.from_dict(dict(tol or {}))


@dataclass(frozen=True)
class Regularisation(Section):
    """Weights of the smoothing terms of the objective (all >= 0).

    Attributes:
        roughness: Weight of the time-averaged squared joint acceleration.
        base_smoothing: Weight of the floating base's second differences.
        com_acceleration: Weight of the CoM's squared acceleration.
    """

    roughness: float = number_field(5.5e-4, ge=0)
    base_smoothing: float = number_field(1.0, ge=0)
    com_acceleration: float = number_field(0.1, ge=0)

    @classmethod
    def from_dict(cls, raw: Mapping | None, where: Where | None = None) -> Regularisation:
        """Validated weights from the ``regularisation`` section (absent or empty: default)."""
        return numbers_from_dict(cls, raw, where or Where("<problem>", "regularisation"))


@dataclass(frozen=True)
class Simulation(Section):
    """The MuJoCo check.

    Attributes:
        hold_s: Time the last pose is held after the motion [s].
        feedforward: Joint torques added to the servos: ``inverse_dynamics`` (default:
            whole-body RNEA of the planned motion), ``gravity`` (quasi-static) or ``none``
            (:mod:`casretarget.check.feedforward`). Measured on the 12 shipped problems
            (``results/bench/cop_gap.md``): inverse dynamics keeps all 12 up (gravity 11) and
            brings the planned-vs-simulated CoP within 10 mm on 7 (gravity 2).
    """

    hold_s: float = number_field(1.0, ge=0)
    feedforward: str = choice_field("inverse_dynamics", FEEDFORWARD_MODES)

    @classmethod
    def from_dict(cls, raw: Mapping | None, where: Where | None = None) -> Simulation:
        """Validated options from the ``simulation`` section."""
        return numbers_from_dict(cls, raw, where or Where("<problem>", "simulation"))
