"""Typed access to the fields of a parsed YAML config, with one-line errors.

Every check takes a :class:`Where` (the file and the dotted path of the field, e.g.
``problems/x.yaml`` and ``input.slowdown``) and raises
:class:`~casretarget.base.errors.ConfigError` with a message of the form
``<file>: <field>: <what is wrong>, got <value>`` or, for unknown keys,
``<file>: unknown field 'input.slowdwn' (valid: crop_s, file, ...)``.

Hand-written rather than a schema library: the messages list the valid choices, numbers
may be written as YAML strings such as ``1e-3`` (PyYAML reads those as strings), and
``bool`` never passes for a number.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

from casretarget.base.errors import ConfigError, unknown_name

_MISSING = object()


@dataclass(frozen=True)
class Where:
    """Location of a value: the file and the dotted field path inside it.

    Attributes:
        file: File name used in messages (``<problem>`` for an in-memory dict).
        field: Dotted path, ``""`` for the whole file.
    """

    file: str
    field: str = ""

    def at(self, key) -> Where:
        """The location of ``key`` inside this one (``input`` -> ``input.slowdown``)."""
        return Where(self.file, f"{self.field}.{key}" if self.field else str(key))

    def __str__(self) -> str:
        return f"{self.file}: {self.field}" if self.field else self.file

    def error(self, message: str) -> ConfigError:
        """A :class:`ConfigError` ``<file>: <field>: <message>`` (one line)."""
        return ConfigError(f"{self}: {' '.join(message.split())}")


def _show(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _default(default, where: Where):
    if default is _MISSING:
        raise ConfigError(f"{where.file}: missing field {where.field!r}")
    return default


def mapping(value, where: Where, optional: bool = True) -> dict:
    """``value`` as a dict; ``None`` gives ``{}`` when ``optional``."""
    if value is None and optional:
        return {}
    if not isinstance(value, dict):
        raise where.error(f"must be a mapping (key: value), got {_show(value)}")
    return value


def check_keys(d: dict, valid: Iterable[str], where: Where) -> None:
    """Reject keys of ``d`` that are not in ``valid`` (the message lists the valid keys)."""
    valid = list(valid)
    for k in d:
        if not isinstance(k, str) or k not in valid:
            raise ConfigError(unknown_name("field", where.at(k).field, valid, where.file))


def require(d: dict, keys: Iterable[str], where: Where) -> None:
    """Reject a missing key (``missing field 'input.joint_map'``)."""
    for k in keys:
        if k not in d:
            raise ConfigError(f"{where.file}: missing field {where.at(k).field!r}")


def to_number(value, where: Where) -> float:
    """A finite number (int, float or a numeric string such as ``"1e-3"``), not a bool."""
    v = None
    try:
        if isinstance(value, int | float) and not isinstance(value, bool):
            v = float(value)
        elif isinstance(value, str):
            v = float(value.strip())
    except OverflowError:  # an int beyond the float range
        v = math.inf
    except ValueError:
        v = None
    if v is None:
        raise where.error(f"must be a number, got {_show(value)}")
    if not math.isfinite(v):
        raise where.error(f"must be a finite number, got {_show(value)}")
    return v


def number(
    d: dict,
    key: str,
    where: Where,
    default=_MISSING,
    gt: float | None = None,
    ge: float | None = None,
    le: float | None = None,
) -> float:
    """Field ``key`` of ``d`` as a finite number with optional bounds.

    Args:
        d: The mapping.
        key: Field name.
        where: Location of ``d``.
        default: Returned when the key is absent or ``None`` (an empty YAML value); absent
            without a default is an error, ``None`` without a default a wrong type.
        gt: Exclusive lower bound.
        ge: Inclusive lower bound.
        le: Inclusive upper bound.
    """
    w = where.at(key)
    if key not in d or (d[key] is None and default is not _MISSING):
        return _default(default, w)
    v = to_number(d[key], w)
    if gt is not None and not v > gt:
        raise w.error(f"must be > {gt:g}, got {_show(d[key])}")
    if ge is not None and not v >= ge:
        raise w.error(f"must be >= {ge:g}, got {_show(d[key])}")
    if le is not None and not v <= le:
        raise w.error(f"must be <= {le:g}, got {_show(d[key])}")
    return v


def integer(d: dict, key: str, where: Where, default=_MISSING, ge: int | None = None) -> int:
    """Field ``key`` of ``d`` as an integer (not a bool, not a float) ``>= ge``."""
    w = where.at(key)
    if key not in d or (d[key] is None and default is not _MISSING):
        return _default(default, w)
    v = d[key]
    bound = f" >= {ge}" if ge is not None else ""
    if isinstance(v, bool) or not isinstance(v, int) or (ge is not None and v < ge):
        raise w.error(f"must be an integer{bound}, got {_show(v)}")
    return int(v)


def string(d: dict, key: str, where: Where, default=_MISSING, nonempty: bool = True) -> str:
    """Field ``key`` of ``d`` as a string (numbers are not silently converted)."""
    w = where.at(key)
    if key not in d or (d[key] is None and default is not _MISSING):
        return _default(default, w)
    v = d[key]
    if not isinstance(v, str) or (nonempty and not v.strip()):
        raise w.error(f"must be a {'non-empty ' if nonempty else ''}string, got {_show(v)}")
    return v


def choice(
    d: dict, key: str, valid: Iterable[str], where: Where, default=_MISSING, kind: str = ""
) -> str:
    """Field ``key`` of ``d`` as one of ``valid`` (``unknown <kind> 'x' (valid: ...)``)."""
    valid = list(valid)
    v = string(d, key, where, default)
    if v not in valid:
        raise ConfigError(unknown_name(kind or key.replace("_", " "), v, valid, str(where.at(key))))
    return v


def boolean(d: dict, key: str, where: Where, default=_MISSING) -> bool:
    """Field ``key`` of ``d`` as ``true`` / ``false`` (numbers and strings are not booleans)."""
    w = where.at(key)
    if key not in d or (d[key] is None and default is not _MISSING):
        return _default(default, w)
    v = d[key]
    if not isinstance(v, bool):
        raise w.error(f"must be true or false, got {_show(v)}")
    return v


def index(where: Where, i: int) -> Where:
    """The location of item ``i`` of the list at ``where`` (``classes.a`` -> ``classes.a[0]``)."""
    return Where(where.file, f"{where.field}[{i}]")


def number_list(
    value, where: Where, ge: float | None = None, le: float | None = None, nonempty: bool = True
) -> list[float]:
    """A list of finite numbers within ``[ge, le]`` (items named ``field[i]`` in messages)."""
    if not isinstance(value, list) or (nonempty and not value):
        raise where.error(
            f"must be a {'non-empty ' if nonempty else ''}list of numbers, got {_show(value)}"
        )
    out = []
    for i, x in enumerate(value):
        wi = index(where, i)
        v = to_number(x, wi)
        if (ge is not None and not v >= ge) or (le is not None and not v <= le):
            lo = "-inf" if ge is None else f"{ge:g}"
            hi = "inf" if le is None else f"{le:g}"
            raise wi.error(f"must be in [{lo}, {hi}], got {_show(x)}")
        out.append(v)
    return out


def show(value) -> str:
    """``repr(value)`` cut to 60 characters, as the messages above show a wrong value."""
    return _show(value)
