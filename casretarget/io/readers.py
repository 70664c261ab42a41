"""Readers of motion files: OpenSim ``.mot``/``.sto``, ``.trc`` markers and ``.c3d``.

Every reader returns a :class:`~casretarget.base.motion.Motion` in SI units (rotations [rad],
translations and markers [m]) in the file's own lab frame (``meta['frame']``: OpenSim files
are ``"opensim"``: Y up, X forward, Z right; see
:func:`casretarget.io.motion_ops.opensim_to_robot_frame`). Missing samples become NaN and stay
NaN. A malformed file raises :class:`~casretarget.base.errors.DataError` naming the file and line
(empty file, missing header, wrong cell count, non-number, time not strictly increasing,
unknown units). Problems the reader can recover from soundly issue a
:class:`~casretarget.base.errors.DataWarning` and are listed in ``meta['warnings']``:

* a column (coordinate or marker) without a single finite sample: kept, all masked;
* infinite values: masked (NaN);
* fewer rows than the header's ``nRows``/``NumFrames`` (truncated file?), or a last row
  cut short without a final newline: the incomplete last row is dropped;
* ``inDegrees=no`` with rotations beyond 2 pi rad (degrees mislabelled as radians?).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from casretarget.base.errors import DataError, DataWarning, unknown_name
from casretarget.base.motion import Motion, is_translation

LENGTH_UNITS = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
IN_DEGREES = {"yes": True, "no": False}
#: Largest plausible |rotation| in a file that says ``inDegrees=no`` [rad].
MAX_RADIANS = 2 * math.pi


def _split(line: str, tabs: bool) -> list[str]:
    """Cells of one line: tab-separated (blank cells kept) or whitespace-separated."""
    return [c.strip() for c in line.split("\t")] if tabs else line.split()


def _number(cell: str, path: Path, lineno: int, what: str) -> float:
    if cell == "":
        return np.nan
    try:
        return float(cell)
    except ValueError:
        raise DataError(f"{path}:{lineno}: {what}: cannot read {cell!r} as a number") from None


def read_text_file(path: str | Path) -> str:
    """A text recording's contents; one-line DataError for a missing, unreadable, empty or
    binary file (naming the file and the line of the first NUL byte)."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: file does not exist")
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as e:
        raise DataError(f"{path}: cannot read: {e.strerror or e}") from None
    if not text.strip():
        raise DataError(f"{path}: file is empty")
    if "\x00" in text:
        line = text[: text.index("\x00")].count("\n") + 1
        raise DataError(f"{path}:{line}: binary data (NUL byte) in a text motion file")
    return text


class _Warnings:
    """Warnings of one file: issued with :func:`warnings.warn` and kept for ``meta``."""

    def __init__(self, path: Path):
        self.path = path
        self.messages: list[str] = []

    def __call__(self, message: str) -> None:
        message = f"{self.path}: {message}"
        self.messages.append(message)
        warnings.warn(message, DataWarning, stacklevel=3)


def _check_time(path: Path, time: list[float], linenos: list[int]) -> None:
    """Time must be strictly increasing (the error names both lines)."""
    t = np.asarray(time)
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        k = int(bad[0])
        raise DataError(
            f"{path}:{linenos[k + 1]}: time {t[k + 1]:.9g} s is not after {t[k]:.9g} s on "
            f"line {linenos[k]} (time must be strictly increasing)"
        )


def _mask_bad_values(
    values: np.ndarray, names: list[str], linenos: list[int], warn: _Warnings, what: str
) -> np.ndarray:
    """Infinite values -> NaN (warned); warn about columns without any finite sample.

    Args:
        values: (N, K) or (N, K, 3) samples.
        names: The K column (coordinate or marker) names.
        linenos: File line of each of the N rows.
        warn: Collector.
        what: ``"coordinate"`` or ``"marker"``.
    """
    if not names or not len(values):
        return values
    inf = np.isinf(values)
    if inf.any():
        rows = np.flatnonzero(inf.reshape(len(values), -1).any(axis=1))
        cols = np.flatnonzero(inf.reshape(len(values), len(names), -1).any(axis=(0, 2)))
        warn(
            f"line {linenos[rows[0]]}: {int(inf.sum())} infinite value(s) in {what}(s) "
            f"{', '.join(names[c] for c in cols[:5])}{' ...' if cols.size > 5 else ''}; "
            "masked as missing"
        )
        values = np.where(inf, np.nan, values)
    finite = np.isfinite(values).reshape(len(values), len(names), -1).all(axis=2)
    empty = [names[c] for c in np.flatnonzero(~finite.any(axis=0))]
    if empty:
        warn(
            f"{len(empty)} {what}(s) without any sample (all missing): "
            f"{', '.join(empty[:8])}{' ...' if len(empty) > 8 else ''}; kept, masked"
        )
    return values


def read_mot(path: str | Path, in_degrees: bool | None = None) -> Motion:
    """Read an OpenSim motion/storage file (``.mot``, ``.sto``).

    The header ends with a line ``endheader``; it must say ``inDegrees=yes`` or
    ``inDegrees=no`` unless ``in_degrees`` is given. The next line names the columns, the
    first being ``time``. Cells are tab- or space-separated; with tabs, a blank cell is a
    missing sample (NaN). Rotational coordinates are converted to radians when the file is
    in degrees; translational ones (names ending in ``_tx``/``_ty``/``_tz``) are metres and
    never converted.

    Args:
        path: File path.
        in_degrees: Override (or supply) the header's ``inDegrees``.

    Returns:
        A :class:`Motion` with coordinates [rad, m], no markers, ``meta['frame'] = 'opensim'``.

    Raises:
        DataError: Missing ``endheader``/``inDegrees``, wrong column counts, non-numbers
            (message names the file and line).
    """
    path = Path(path)
    text = read_text_file(path)
    lines = text.splitlines()
    warn = _Warnings(path)
    head = _mot_header(path, lines)
    if in_degrees is None:
        in_degrees = _mot_in_degrees(path, head)
    i, tabs, names = _mot_column_names(path, lines, head.end)
    data, linenos = _mot_rows(path, lines, i, tabs, names, warn)
    _check_time(path, data[:, 0].tolist(), linenos)
    coord_names = names[1:]
    coords = _mask_bad_values(data[:, 1:].copy(), coord_names, linenos, warn, "coordinate")
    _mot_to_radians(coords, coord_names, in_degrees, head, warn)
    meta = {
        "format": "mot",
        "frame": "opensim",
        "in_degrees": bool(in_degrees),
        "header": head.header,
    }
    n_rows = head.header.get(head.keys.get("nrows", "nRows"), "")
    if n_rows.isascii() and n_rows.isdigit() and int(n_rows) != len(linenos):
        meta["n_rows_header"] = int(n_rows)
        if int(n_rows) > len(linenos):
            warn(
                f"line {head.line['nrows']}: header says nRows={n_rows} but the file has "
                f"{len(linenos)} complete data rows (file truncated?)"
            )
    if warn.messages:
        meta["warnings"] = warn.messages
    return Motion(
        time=data[:, 0],
        coordinate_names=coord_names,
        coordinates=coords,
        source=str(path),
        meta=meta,
    )


@dataclass
class _MotHeader:
    """The ``key=value`` lines before ``endheader``.

    Attributes:
        header: Key -> value as written.
        line: Lower-case key -> 1-based line number.
        keys: Lower-case key -> key as written.
        end: 0-based index of the ``endheader`` line.
    """

    header: dict[str, str]
    line: dict[str, int]
    keys: dict[str, str]
    end: int


def _mot_header(path: Path, lines: list[str]) -> _MotHeader:
    """Parse the header up to ``endheader`` (DataError if there is none)."""
    header: dict[str, str] = {}
    header_line: dict[str, int] = {}
    for i, line in enumerate(lines):
        s = line.strip()
        if s.lower() == "endheader":
            return _MotHeader(header, header_line, {k.lower(): k for k in header}, i)
        if "=" in s:
            k, _, v = s.partition("=")
            header[k.strip()] = v.strip()
            header_line[k.strip().lower()] = i + 1
    raise DataError(
        f"{path}:{len(lines)}: no 'endheader' line found (OpenSim .mot/.sto; "
        "file truncated in the header?)"
    )


def _mot_in_degrees(path: Path, head: _MotHeader) -> bool:
    """The header's ``inDegrees=yes|no``."""
    if "indegrees" not in head.keys:
        raise DataError(
            f"{path}:{head.end + 1}: header has no inDegrees=yes|no line; pass in_degrees="
        )
    flag = head.header[head.keys["indegrees"]]
    if flag.lower() not in IN_DEGREES:
        raise DataError(
            unknown_name("inDegrees value", flag, IN_DEGREES, f"{path}:{head.line['indegrees']}")
            + "; expected yes or no"
        )
    return IN_DEGREES[flag.lower()]


def _mot_column_names(path: Path, lines: list[str], end: int) -> tuple[int, bool, list[str]]:
    """The column-name line after ``endheader``.

    Returns:
        ``(index of that line, tab-separated, names)``; the first name is ``time``.
    """
    i = end + 1
    while i < len(lines) and not lines[i].strip():
        i += 1
    if i >= len(lines):
        raise DataError(f"{path}:{end + 2}: no column-name line after 'endheader'")
    tabs = "\t" in lines[i]
    names = [c for c in _split(lines[i], tabs) if c != ""]
    if not names or names[0].lower() != "time":
        raise DataError(
            f"{path}:{i + 1}: first column must be 'time', got {names[0] if names else 'nothing'!r}"
        )
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise DataError(f"{path}:{i + 1}: duplicate column names {dup}")
    return i, tabs, names


def _mot_rows(
    path: Path, lines: list[str], i: int, tabs: bool, names: list[str], warn: _Warnings
) -> tuple[np.ndarray, list[int]]:
    """The data rows after the column names (a short last row is dropped with a warning).

    Returns:
        ``(data (N, len(names)), 1-based line number of every row)``.
    """
    ncol = len(names)
    data_lines = [j for j in range(i + 1, len(lines)) if lines[j].strip()]
    rows: list[list[float]] = []
    linenos: list[int] = []
    for j in data_lines:
        cells = _split(lines[j], tabs)
        while len(cells) > ncol and cells[-1] == "":
            cells.pop()
        if len(cells) != ncol:
            if j == data_lines[-1] and len(cells) < ncol and rows:
                warn(
                    f"line {j + 1}: last row has {len(cells)} of {ncol} values (file "
                    "truncated?); dropped"
                )
                break
            raise DataError(
                f"{path}:{j + 1}: {len(cells)} values, expected {ncol} (one per column name)"
            )
        rows.append([_number(c, path, j + 1, names[k]) for k, c in enumerate(cells)])
        linenos.append(j + 1)
        if not np.isfinite(rows[-1][0]):
            raise DataError(f"{path}:{j + 1}: time is missing or not finite")
    if not rows:
        raise DataError(f"{path}:{i + 1}: no data rows after the column names")
    return np.array(rows, dtype=float), linenos


def _mot_to_radians(
    coords: np.ndarray, names: list[str], in_degrees: bool, head: _MotHeader, warn: _Warnings
) -> None:
    """Rotational columns degrees -> radians in place; warn if ``inDegrees=no`` looks wrong."""
    rot = np.array([not is_translation(n) for n in names], dtype=bool)
    if in_degrees:
        coords[:, rot] = np.deg2rad(coords[:, rot])
    elif rot.any():
        with np.errstate(invalid="ignore"):
            big = np.nanmax(np.abs(coords[:, rot]), axis=0, initial=0.0) > MAX_RADIANS
        if big.any():
            cols = [n for n, b in zip(np.array(names)[rot], big, strict=True) if b]
            warn(
                f"line {head.line.get('indegrees', head.end + 1)}: inDegrees=no but "
                f"{', '.join(cols[:5])}{' ...' if len(cols) > 5 else ''} exceed "
                f"{MAX_RADIANS:.3g} rad: are the values degrees?"
            )


def read_trc(path: str | Path) -> Motion:
    """Read a ``.trc`` marker file.

    Layout: line 1 ``PathFileType ...``; line 2 header keys (``DataRate``, ``NumFrames``,
    ``NumMarkers``, ``Units``, ...); line 3 their values; line 4 ``Frame#``, ``Time`` and the
    marker names; line 5 ``X1 Y1 Z1 ...``; then one row per frame. Cells are tab-separated
    (a blank cell is a missing sample -> NaN; rows shorter than the marker count are padded
    with NaN) or, in files without tabs, whitespace-separated.

    Args:
        path: File path.

    Returns:
        A :class:`Motion` with markers [m] (converted from ``Units`` mm, cm or m), no
        coordinates, ``meta['frame'] = 'opensim'``, ``meta['data_rate_hz']`` from the header.

    Raises:
        DataError: Missing header lines or keys, unknown units, marker-count mismatch,
            non-numbers (message names the file and line).
    """
    path = Path(path)
    text = read_text_file(path)
    lines = text.splitlines()
    warn = _Warnings(path)
    header, units, n_markers, rate = _trc_header(path, lines)
    names = _trc_marker_names(path, lines, n_markers)
    cut_short = not text.endswith(("\n", "\r"))  # no final newline: last line may be cut
    times, rows, linenos = _trc_rows(path, lines, n_markers, cut_short, warn)
    _check_time(path, times, linenos)
    markers = np.array(rows, dtype=float).reshape(len(rows), n_markers, 3)
    markers = _mask_bad_values(markers, names, linenos, warn, "marker") * LENGTH_UNITS[units]
    meta = {
        "format": "trc",
        "frame": "opensim",
        "units": units,
        "data_rate_hz": rate,
        "header": header,
    }
    n_frames = header.get("NumFrames", "")
    if n_frames.isascii() and n_frames.isdigit() and int(n_frames) > len(rows):
        warn(
            f"line 3: header says NumFrames={n_frames} but the file has {len(rows)} data "
            "rows (file truncated?)"
        )
    if warn.messages:
        meta["warnings"] = warn.messages
    return Motion(
        time=np.array(times),
        marker_names=names,
        markers=markers,
        source=str(path),
        meta=meta,
    )


def _trc_header(path: Path, lines: list[str]) -> tuple[dict[str, str], str, int, float]:
    """Lines 1-3 of a ``.trc``.

    Returns:
        ``(header key -> value, units (lower case), number of markers, data rate [Hz])``.
    """
    if len(lines) < 5:
        raise DataError(f"{path}:{len(lines)}: a .trc needs 5 header lines, file ends early")
    if not lines[0].strip().startswith("PathFileType"):
        raise DataError(f"{path}:1: expected 'PathFileType ...', got {lines[0][:40]!r}")
    tabs = "\t" in lines[1]
    keys = [c for c in _split(lines[1], tabs) if c != ""]
    vals = [c for c in _split(lines[2], tabs) if c != ""]
    if len(vals) < len(keys):
        raise DataError(f"{path}:3: {len(vals)} header values for {len(keys)} keys on line 2")
    header = dict(zip(keys, vals, strict=False))
    for key in ("DataRate", "NumMarkers", "Units"):
        if key not in header:
            raise DataError(
                f"{path}:2: header key {key!r} missing (found: {', '.join(keys) or 'none'})"
            )
    units = header["Units"].strip().lower()
    if units not in LENGTH_UNITS:
        raise DataError(f"{path}:3: " + unknown_name("Units", header["Units"], LENGTH_UNITS))
    try:
        n_markers = int(float(header["NumMarkers"]))
        rate = float(header["DataRate"])
    except (ValueError, OverflowError):
        raise DataError(f"{path}:3: NumMarkers/DataRate are not numbers") from None
    if not (math.isfinite(rate) and rate > 0):
        raise DataError(f"{path}:3: DataRate={header['DataRate']}, expected a rate > 0 [Hz]")
    return header, units, n_markers, rate


def _trc_marker_names(path: Path, lines: list[str], n_markers: int) -> list[str]:
    """Line 4: ``Frame#  Time  <marker names>`` (as many names as ``NumMarkers``)."""
    tabs4 = "\t" in lines[3]
    cells4 = [c for c in _split(lines[3], tabs4) if c != ""]
    if len(cells4) < 2 or not cells4[0].startswith("Frame"):
        raise DataError(f"{path}:4: expected 'Frame#  Time  <marker names>'")
    names = cells4[2:]
    if len(names) != n_markers:
        raise DataError(f"{path}:4: {len(names)} marker names but NumMarkers={n_markers} on line 3")
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise DataError(f"{path}:4: duplicate marker names {dup}")
    return names


def _trc_rows(
    path: Path, lines: list[str], n_markers: int, cut_short: bool, warn: _Warnings
) -> tuple[list[float], list[list[float]], list[int]]:
    """The frame rows from line 6 on (short rows padded with NaN).

    Args:
        cut_short: The file has no final newline: a short last row is dropped with a warning.

    Returns:
        ``(times [s], 3 x n_markers values per row, 1-based line number of every row)``.
    """
    ncol = 2 + 3 * n_markers
    data_lines = [j for j in range(5, len(lines)) if lines[j].strip()]
    times: list[float] = []
    rows: list[list[float]] = []
    linenos: list[int] = []
    for j in data_lines:
        line = lines[j]
        cells = _split(line, "\t" in line)
        while len(cells) > ncol and cells[-1] == "":
            cells.pop()
        if len(cells) > ncol:
            raise DataError(
                f"{path}:{j + 1}: {len(cells)} cells, expected at most {ncol} "
                f"(frame, time, 3 x {n_markers} markers)"
            )
        if j == data_lines[-1] and cut_short and len(cells) < ncol and rows:
            warn(
                f"line {j + 1}: last row has {len(cells)} of {ncol} cells and no final "
                "newline (file truncated?); dropped"
            )
            break
        if len(cells) < 2:
            raise DataError(f"{path}:{j + 1}: row has no frame number and time")
        t = _number(cells[1], path, j + 1, "Time")
        if not np.isfinite(t):
            raise DataError(f"{path}:{j + 1}: time is missing or not finite")
        vals_j = [_number(c, path, j + 1, "marker") for c in cells[2:]]
        vals_j += [np.nan] * (3 * n_markers - len(vals_j))
        times.append(t)
        rows.append(vals_j)
        linenos.append(j + 1)
    if not rows:
        raise DataError(f"{path}:5: no data rows after the header")
    return times, rows, linenos


def read_c3d(path: str | Path) -> Motion:
    """Read the 3-D points of a ``.c3d`` file with ``ezc3d``.

    Points whose residual is negative or whose coordinates are all zero are missing (NaN).
    Units come from ``POINT:UNITS`` (mm, cm or m; default mm), the rate from
    ``POINT:RATE``. Time starts at 0 at the first stored frame (``meta['first_frame']``).

    Args:
        path: File path.

    Returns:
        A :class:`Motion` with markers [m] in the file's lab frame
        (``meta['frame'] = 'c3d'``), no coordinates.

    Raises:
        DataError: The file cannot be parsed or has no points.
    """
    import ezc3d

    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: file does not exist")
    try:
        c = ezc3d.c3d(str(path))
    except Exception as e:  # ezc3d raises plain RuntimeError/IOError
        raise DataError(f"{path}: cannot parse as C3D: {e}") from None
    point = c["parameters"].get("POINT", {})
    labels = list(point.get("LABELS", {}).get("value", []))
    pts = np.asarray(c["data"]["points"], dtype=float)  # (4, M, F)
    if pts.ndim != 3 or pts.shape[1] == 0:
        raise DataError(f"{path}: no 3-D points in the file")
    n_m, n_f = pts.shape[1], pts.shape[2]
    labels = (labels + [f"point{i}" for i in range(len(labels), n_m)])[:n_m]
    units_raw = point.get("UNITS", {}).get("value", ["mm"])
    units = (units_raw[0] if len(units_raw) else "mm").strip().lower() or "mm"
    if units not in LENGTH_UNITS:
        raise DataError(f"{path}: POINT:UNITS: " + unknown_name("unit", units, LENGTH_UNITS))
    rate_v = point.get("RATE", {}).get("value", [c["header"]["points"]["frame_rate"]])
    rate = float(np.ravel(rate_v)[0])
    if not rate > 0:
        raise DataError(f"{path}: POINT:RATE is {rate}, expected > 0")
    xyz = pts[:3].transpose(2, 1, 0).copy()  # (F, M, 3)
    missing = np.all(xyz == 0.0, axis=-1)
    res = c["data"].get("meta_points", {}).get("residuals")
    if res is not None and np.size(res):
        missing |= np.asarray(res, float)[0].T < 0
    xyz[missing] = np.nan
    xyz *= LENGTH_UNITS[units]
    meta = {
        "format": "c3d",
        "frame": "c3d",
        "units": units,
        "data_rate_hz": rate,
        "first_frame": int(c["header"]["points"]["first_frame"]),
    }
    return Motion(
        time=np.arange(n_f) / rate,
        marker_names=labels,
        markers=xyz,
        source=str(path),
        meta=meta,
    )


def read_bvh(path: str | Path) -> Motion:
    """Read a ``.bvh`` skeleton as markers at its joints (see :mod:`casretarget.io.bvh`)."""
    from casretarget.io.bvh import read_bvh as read

    return read(path)


READERS = {
    ".mot": read_mot,
    ".sto": read_mot,
    ".trc": read_trc,
    ".c3d": read_c3d,
    ".bvh": read_bvh,
}


def read_motion(path: str | Path) -> Motion:
    """Read any supported motion file, choosing the reader by extension.

    Args:
        path: A ``.mot``, ``.sto``, ``.trc``, ``.c3d`` or ``.bvh`` file.

    Returns:
        The :class:`Motion`.

    Raises:
        DataError: Unknown extension (lists the valid ones) or malformed file.
    """
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in READERS:
        raise DataError(unknown_name("motion file extension", ext or "(none)", READERS, str(path)))
    return READERS[ext](path)
