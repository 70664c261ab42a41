"""Operations on :class:`~casretarget.base.motion.Motion`: resampling, time scaling, cropping,
lab-frame conversion and splitting squats into repetitions.

All operations return new motions and never fill gaps: NaN samples stay NaN.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.signal import find_peaks

from casretarget.base.errors import DataError
from casretarget.base.motion import Motion

#: Rotation from the OpenSim lab frame (X forward, Y up, Z right) to the robot frame
#: (x forward, y left, z up): robot = R @ opensim.
OPENSIM_TO_ROBOT = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
PELVIS_TRANSLATIONS = ("pelvis_tx", "pelvis_ty", "pelvis_tz")
_EPS = 1e-9


def _interp_nan(t_new: np.ndarray, t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Linear interpolation along axis 0 of ``y`` (N, ...), NaN if a used neighbour is NaN."""
    n = t.size
    if n == 1:
        return np.repeat(y[:1], t_new.size, axis=0)
    i = np.clip(np.searchsorted(t, t_new, side="right") - 1, 0, n - 2)
    w = (t_new - t[i]) / (t[i + 1] - t[i])
    w = np.clip(w, 0.0, 1.0)
    shape = (-1,) + (1,) * (y.ndim - 1)
    w = w.reshape(shape)
    y0, y1 = y[i], y[i + 1]
    out = (1.0 - w) * y0 + w * y1
    # Exactly on a sample: only that sample counts (its neighbour may be missing).
    on0 = np.broadcast_to(w <= _EPS, out.shape)
    on1 = np.broadcast_to(w >= 1.0 - _EPS, out.shape)
    out = np.where(on0, y0, out)
    out = np.where(on1, y1, out)
    return out


def resample(motion: Motion, dt: float) -> Motion:
    """Resample on a uniform grid by linear interpolation (NaN-aware).

    The new grid is ``t0, t0 + dt, ...`` up to the last sample (inclusive within 1e-9 s).
    A new sample is NaN when one of the two original samples it is interpolated from is
    NaN (a new sample falling exactly on an original one takes that sample only).

    Args:
        motion: The motion.
        dt: New sample interval [s], > 0.

    Returns:
        The resampled motion (same names, landmark and metadata; ``meta['resampled_dt']``).
    """
    if not dt > 0:
        raise DataError(f"resample: dt must be > 0 s, got {dt}")
    t = motion.time
    n_new = int(np.floor((t[-1] - t[0]) / dt + 1e-9)) + 1
    t_new = t[0] + dt * np.arange(n_new)
    meta = dict(motion.meta, resampled_dt=float(dt))
    return replace(
        motion,
        time=t_new,
        coordinates=_interp_nan(t_new, t, motion.coordinates),
        markers=_interp_nan(t_new, t, motion.markers),
        meta=meta,
    )


def time_scale(motion: Motion, factor: float) -> Motion:
    """Stretch time about the first sample: ``factor`` 2 makes the motion twice as long.

    Args:
        motion: The motion.
        factor: Slow-down factor [-], > 0 (0.5 = twice as fast).

    Returns:
        The motion with ``time = t0 + (time - t0) * factor`` and the landmark moved the same
        way; ``meta['time_scale']`` multiplies any previous factor.
    """
    if not factor > 0:
        raise DataError(f"time_scale: factor must be > 0, got {factor}")
    t0 = motion.time[0]
    lm = motion.landmark_time
    meta = dict(motion.meta, time_scale=float(motion.meta.get("time_scale", 1.0)) * factor)
    return replace(
        motion,
        time=t0 + (motion.time - t0) * factor,
        coordinates=motion.coordinates.copy(),
        markers=motion.markers.copy(),
        landmark_time=None if lm is None else float(t0 + (lm - t0) * factor),
        meta=meta,
    )


def crop(motion: Motion, t0: float, t1: float, rebase: bool = False) -> Motion:
    """Keep the samples with ``t0 <= time <= t1`` (1e-9 s tolerance).

    Args:
        motion: The motion.
        t0: Start [s].
        t1: End [s], >= t0.
        rebase: If true, shift time (and the landmark) so the cropped motion starts at 0.

    Returns:
        The cropped motion; the landmark is kept if inside ``[t0, t1]``, else ``None``.

    Raises:
        DataError: Empty interval or no sample inside.
    """
    if t1 < t0:
        raise DataError(f"crop: t1 = {t1} s is before t0 = {t0} s")
    keep = (motion.time >= t0 - _EPS) & (motion.time <= t1 + _EPS)
    if not keep.any():
        raise DataError(
            f"crop: no sample of {motion.source or 'motion'} in [{t0}, {t1}] s "
            f"(motion spans {motion.time[0]:.6g} to {motion.time[-1]:.6g} s)"
        )
    out = motion.select(keep)
    lm = motion.landmark_time
    if lm is not None and not (t0 - _EPS <= lm <= t1 + _EPS):
        lm = None
    if rebase:
        shift = out.time[0]
        out.time = out.time - shift
        lm = None if lm is None else float(lm - shift)
        out.meta["time_offset"] = float(motion.meta.get("time_offset", 0.0) + shift)
    out.landmark_time = lm
    return out


def opensim_to_robot_frame(motion: Motion) -> Motion:
    """Express markers and pelvis translations in the robot frame.

    OpenSim lab frame: X forward, Y up, Z right. Robot frame: x forward, y left, z up, so
    ``(x, y, z) = (X, -Z, Y)``. Markers are rotated; the columns ``pelvis_tx``,
    ``pelvis_ty``, ``pelvis_tz`` are rewritten to hold the robot-frame x, y, z of the pelvis
    [m]. Rotational coordinates are joint angles and do not change.

    Args:
        motion: A motion with ``meta['frame'] == 'opensim'`` (default when unset).

    Returns:
        The converted motion, ``meta['frame'] = 'robot'``.

    Raises:
        DataError: The motion is already in another frame.
    """
    frame = motion.meta.get("frame", "opensim")
    if frame != "opensim":
        raise DataError(
            f"{motion.source or 'motion'}: opensim_to_robot_frame needs meta['frame'] = "
            f"'opensim', got {frame!r}"
        )
    markers = motion.markers @ OPENSIM_TO_ROBOT.T
    coords = motion.coordinates.copy()
    if all(motion.has_coordinate(n) for n in PELVIS_TRANSLATIONS):
        idx = [motion.coordinate_index(n) for n in PELVIS_TRANSLATIONS]
        coords[:, idx] = coords[:, idx] @ OPENSIM_TO_ROBOT.T
    elif any(motion.has_coordinate(n) for n in PELVIS_TRANSLATIONS):
        raise DataError(
            f"{motion.source or 'motion'}: has only some of {', '.join(PELVIS_TRANSLATIONS)}"
        )
    return replace(
        motion, coordinates=coords, markers=markers, meta=dict(motion.meta, frame="robot")
    )


def _fill_for_detection(y: np.ndarray, where: str) -> np.ndarray:
    ok = np.isfinite(y)
    if ok.sum() < 3:
        raise DataError(f"{where}: fewer than 3 finite samples, cannot detect repetitions")
    if ok.all():
        return y
    k = np.arange(y.size)
    return np.interp(k, k[ok], y[ok])


def repetition_bounds(
    motion: Motion,
    signal: str = "knee_angle_r",
    min_prominence: float = np.deg2rad(30.0),
    min_separation_s: float = 0.5,
    standing_fraction: float = 0.2,
) -> list[tuple[int, int, int]]:
    """Sample indices ``(start, peak, end)`` of each repetition (see :func:`split_repetitions`)."""
    where = motion.source or "motion"
    y = _fill_for_detection(motion.coordinate(signal), where)
    dt = np.median(np.diff(motion.time)) if motion.n_frames > 1 else 1.0
    peaks, _ = find_peaks(
        y, prominence=min_prominence, distance=max(1, int(round(min_separation_s / dt)))
    )
    if peaks.size == 0:
        return []
    lo, hi = float(np.min(y)), float(np.max(y[peaks]))
    standing = y <= lo + standing_fraction * (hi - lo)

    def middle_of_standing(a: int, b: int) -> int:
        """Middle of the longest standing run in [a, b], else the minimum there."""
        seg = standing[a : b + 1]
        if not seg.any():
            return a + int(np.argmin(y[a : b + 1]))
        best, best_len, k = (a, a), -1, 0
        while k < seg.size:
            if seg[k]:
                s = k
                while k < seg.size and seg[k]:
                    k += 1
                if k - s > best_len:
                    best, best_len = (a + s, a + k - 1), k - s
            else:
                k += 1
        return (best[0] + best[1]) // 2

    inner = [middle_of_standing(peaks[i], peaks[i + 1]) for i in range(peaks.size - 1)]
    # Outer bounds: as much standing as half a typical inner standing phase, else all.
    half = None
    if inner:
        gaps = [int(standing[peaks[i] : peaks[i + 1] + 1].sum()) for i in range(len(inner))]
        half = int(np.median(gaps) // 2)

    def edge(p: int, direction: int) -> int:
        k = p
        n = y.size
        while 0 < k < n - 1 and not standing[k]:
            k += direction
        if half is None:
            return 0 if direction < 0 else n - 1
        return int(np.clip(k + direction * half, 0, n - 1))

    starts = [edge(int(peaks[0]), -1), *inner]
    ends = [*inner, edge(int(peaks[-1]), +1)]
    return [(s, int(p), e) for s, p, e in zip(starts, peaks, ends, strict=True)]


def split_repetitions(
    motion: Motion,
    signal: str = "knee_angle_r",
    min_prominence: float = np.deg2rad(30.0),
    min_separation_s: float = 0.5,
    standing_fraction: float = 0.2,
) -> list[Motion]:
    """Split a squat (or sit-to-stand) recording into repetitions.

    Repetitions are the peaks of ``signal`` (knee flexion [rad]) found by
    :func:`scipy.signal.find_peaks` with ``min_prominence``; consecutive repetitions are
    separated in the middle of the standing phase between them (samples with
    ``signal <= min + standing_fraction * (max peak - min)``). The first repetition starts,
    and the last ends, half a typical standing phase before/after the motion (or at the
    recording's ends if there is only one repetition). Gaps in ``signal`` are bridged
    linearly for detection only.

    Args:
        motion: The recording.
        signal: Coordinate whose peaks are the repetitions.
        min_prominence: Minimum peak prominence [rad].
        min_separation_s: Minimum time between peaks [s].
        standing_fraction: Threshold of the standing phase, fraction of the range [-].

    Returns:
        One :class:`Motion` per repetition, its time starting at 0, ``landmark_time`` = time
        of the peak [s] in that time, ``meta['repetition']`` (0-based), ``meta['source']``
        (the recording) and ``meta['time_offset']`` (start in the recording [s]).
    """
    out = []
    for k, (s, p, e) in enumerate(
        repetition_bounds(motion, signal, min_prominence, min_separation_s, standing_fraction)
    ):
        rep = crop(motion, motion.time[s], motion.time[e])
        rep.landmark_time = float(motion.time[p] - motion.time[s])
        shift = rep.time[0]
        rep.time = rep.time - shift
        rep.meta.update(
            repetition=k,
            source=motion.source,
            signal=signal,
            time_offset=float(motion.meta.get("time_offset", 0.0) + shift),
        )
        out.append(rep)
    return out
