"""Readers of motion files: OpenSim ``.mot``/``.sto``, ``.trc`` markers and ``.c3d``.

Every reader returns a :class:`~casretarget.motion.Motion` in SI units (rotations [rad],
translations and markers [m]) in the file's own lab frame (``meta['frame']``: OpenSim files
are ``"opensim"``: Y up, X forward, Z right; see
:func:`casretarget.motion_ops.opensim_to_robot_frame`). Missing samples become NaN and stay
NaN. A malformed file raises :class:`~casretarget.errors.DataError` naming the file and line.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from casretarget.errors import DataError, unknown_name
from casretarget.motion import Motion, is_translation

LENGTH_UNITS = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}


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


def _read_lines(path: Path) -> list[str]:
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: file does not exist")
    try:
        return path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as e:
        raise DataError(f"{path}: cannot read: {e}") from None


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
    lines = _read_lines(path)
    header: dict[str, str] = {}
    end = None
    for i, line in enumerate(lines):
        s = line.strip()
        if s.lower() == "endheader":
            end = i
            break
        if "=" in s:
            k, _, v = s.partition("=")
            header[k.strip()] = v.strip()
    if end is None:
        raise DataError(f"{path}:{len(lines)}: no 'endheader' line found (OpenSim .mot/.sto)")
    if in_degrees is None:
        flag = header.get("inDegrees")
        if flag is None:
            raise DataError(
                f"{path}:{end + 1}: header has no inDegrees=yes|no line; pass in_degrees="
            )
        if flag.lower() not in ("yes", "no"):
            raise DataError(f"{path}: header inDegrees={flag!r}, expected yes or no")
        in_degrees = flag.lower() == "yes"
    i = end + 1
    while i < len(lines) and not lines[i].strip():
        i += 1
    if i >= len(lines):
        raise DataError(f"{path}:{end + 2}: no column-name line after 'endheader'")
    tabs = "\t" in lines[i]
    names = [c for c in _split(lines[i], tabs) if c != ""]
    names_line = i + 1
    if not names or names[0].lower() != "time":
        raise DataError(
            f"{path}:{names_line}: first column must be 'time', got "
            f"{names[0] if names else 'nothing'!r}"
        )
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise DataError(f"{path}:{names_line}: duplicate column names {dup}")
    ncol = len(names)
    rows = []
    for j in range(i + 1, len(lines)):
        line = lines[j]
        if not line.strip():
            continue
        cells = _split(line, tabs)
        while len(cells) > ncol and cells[-1] == "":
            cells.pop()
        if len(cells) != ncol:
            raise DataError(
                f"{path}:{j + 1}: {len(cells)} values, expected {ncol} (one per column name)"
            )
        rows.append([_number(c, path, j + 1, names[k]) for k, c in enumerate(cells)])
        if not np.isfinite(rows[-1][0]):
            raise DataError(f"{path}:{j + 1}: time is missing")
    if not rows:
        raise DataError(f"{path}:{names_line}: no data rows")
    data = np.array(rows, dtype=float)
    coord_names = names[1:]
    coords = data[:, 1:].copy()
    if in_degrees:
        rot = np.array([not is_translation(n) for n in coord_names], dtype=bool)
        coords[:, rot] = np.deg2rad(coords[:, rot])
    meta = {
        "format": "mot",
        "frame": "opensim",
        "in_degrees": bool(in_degrees),
        "header": header,
    }
    if "nRows" in header and header["nRows"].isdigit() and int(header["nRows"]) != len(rows):
        meta["n_rows_header"] = int(header["nRows"])
    return Motion(
        time=data[:, 0],
        coordinate_names=coord_names,
        coordinates=coords,
        source=str(path),
        meta=meta,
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
    lines = _read_lines(path)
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
    except ValueError:
        raise DataError(f"{path}:3: NumMarkers/DataRate are not numbers") from None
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
    ncol = 2 + 3 * n_markers
    times, rows = [], []
    for j in range(5, len(lines)):
        line = lines[j]
        if not line.strip():
            continue
        cells = _split(line, "\t" in line)
        while len(cells) > ncol and cells[-1] == "":
            cells.pop()
        if len(cells) > ncol:
            raise DataError(
                f"{path}:{j + 1}: {len(cells)} cells, expected at most {ncol} "
                f"(frame, time, 3 x {n_markers} markers)"
            )
        if len(cells) < 2:
            raise DataError(f"{path}:{j + 1}: row has no frame number and time")
        t = _number(cells[1], path, j + 1, "Time")
        if not np.isfinite(t):
            raise DataError(f"{path}:{j + 1}: time is missing")
        vals_j = [_number(c, path, j + 1, "marker") for c in cells[2:]]
        vals_j += [np.nan] * (3 * n_markers - len(vals_j))
        times.append(t)
        rows.append(vals_j)
    if not rows:
        raise DataError(f"{path}:5: no data rows")
    markers = np.array(rows, dtype=float).reshape(len(rows), n_markers, 3) * LENGTH_UNITS[units]
    meta = {
        "format": "trc",
        "frame": "opensim",
        "units": units,
        "data_rate_hz": rate,
        "header": header,
    }
    return Motion(
        time=np.array(times),
        marker_names=names,
        markers=markers,
        source=str(path),
        meta=meta,
    )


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


READERS = {".mot": read_mot, ".sto": read_mot, ".trc": read_trc, ".c3d": read_c3d}


def read_motion(path: str | Path) -> Motion:
    """Read any supported motion file, choosing the reader by extension.

    Args:
        path: A ``.mot``, ``.sto``, ``.trc`` or ``.c3d`` file.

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
