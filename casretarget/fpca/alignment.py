"""Bring several motions to one common duration before the FPCA.

Two ways:

* :func:`align_on_landmark` - every motion is shifted in time so that its landmark (e.g. the
  instant of a kick or the first foot contact) sits at the same common time, then trimmed
  or padded to one common window ``[landmark - before, landmark + after]``. Padding holds
  the motion's boundary posture (its first sample before the start, its last sample after
  the end), so no motion is stretched: speeds and timing around the landmark are kept.
* :func:`linear_time_normalise` - every motion is rescaled linearly in time to the median
  duration (speeds change by the ratio of durations; no landmark needed).

Values are (N_T_i, N_J) arrays of joint angles (or any per-sample quantities); resampling is
linear interpolation between the original samples.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from casretarget.base.errors import ConfigError


def align_on_landmark(
    times_list: Sequence[np.ndarray],
    values_list: Sequence[np.ndarray],
    landmarks: Sequence[float],
    dt: float,
    before_s: float | None = None,
    after_s: float | None = None,
) -> tuple[np.ndarray, list[np.ndarray], dict]:
    """Synchronise motions on a landmark and cut them to one common window.

    Motion ``i`` is resampled at its own times ``landmarks[i] + (t_common - t_landmark)``,
    where ``t_landmark = n_before * dt`` is the landmark's common time; samples before the
    motion's start or after its end repeat its first or last sample (boundary posture).

    Args:
        times_list: Sample times of each motion (N_T_i,) [s], strictly increasing.
        values_list: Samples of each motion (N_T_i, N_J) (or (N_T_i,)).
        landmarks: Landmark time of each motion, in that motion's clock [s], inside its
            time range.
        dt: Sample spacing of the common grid [s].
        before_s: Window length before the landmark [s]; default the median over the motions
            of ``landmark_i - t_i[0]``.
        after_s: Window length after the landmark [s]; default the median of
            ``t_i[-1] - landmark_i``.
            Both are rounded to whole multiples of ``dt`` (``n_before = round(before / dt)``),
            so the landmark falls exactly on a common sample.

    Returns:
        ``(t_common, aligned, info)``: common times ``0, dt, ..., (n_before + n_after) dt``
        [s]; one (N_common, N_J) array per motion; and ``info`` with ``method`` ("landmark"),
        ``landmarks_s`` (input landmarks), ``landmark_common_s`` (their common time),
        ``window_s`` (``[-before, after]`` relative to the landmark), ``windows_local_s``
        (per motion, the window in its own clock), ``padded_s`` and ``trimmed_s`` (per
        motion ``[at start, at end]`` [s] held at the boundary posture / cut away),
        ``duration_s`` and ``dt_s``.
    """
    times, values = _check_motions(times_list, values_list)
    lm, dt = _check_landmarks(times, landmarks, dt)
    n_before, n_after = _landmark_window(times, lm, dt, before_s, after_s)
    before, after = n_before * dt, n_after * dt
    rel = np.arange(-n_before, n_after + 1) * dt  # time relative to the landmark
    t_common = rel + before

    aligned, padded, trimmed, local = [], [], [], []
    for t, v, L in zip(times, values, lm, strict=True):
        aligned.append(_resample(t, v, L + rel))
        start, end = L - before, L + after
        local.append([start, end])
        padded.append([max(0.0, t[0] - start), max(0.0, end - t[-1])])
        trimmed.append([max(0.0, start - t[0]), max(0.0, t[-1] - end)])
    info = {
        "method": "landmark",
        "landmarks_s": lm.tolist(),
        "landmark_common_s": before,
        "window_s": [-before, after],
        "windows_local_s": local,
        "padded_s": padded,
        "trimmed_s": trimmed,
        "duration_s": before + after,
        "dt_s": dt,
        "defaults": "before/after = median over motions of time before/after the landmark",
    }
    return t_common, aligned, info


def _check_landmarks(
    times: list[np.ndarray], landmarks: Sequence[float], dt: float
) -> tuple[np.ndarray, float]:
    """One finite landmark inside each motion's time range, and a positive ``dt``."""
    lm = np.asarray(landmarks, dtype=float).ravel()
    if lm.size != len(times):
        raise ConfigError(f"{lm.size} landmarks for {len(times)} motions")
    dt = float(dt)
    if not (np.isfinite(dt) and dt > 0):
        raise ConfigError(f"dt must be a positive number of seconds, got {dt!r}")
    for i, (t, L) in enumerate(zip(times, lm, strict=True)):
        if not (np.isfinite(L) and t[0] <= L <= t[-1]):
            raise ConfigError(
                f"motion {i}: landmark {L} s outside its time range [{t[0]}, {t[-1]}] s"
            )
    return lm, dt


def _landmark_window(
    times: list[np.ndarray],
    lm: np.ndarray,
    dt: float,
    before_s: float | None,
    after_s: float | None,
) -> tuple[int, int]:
    """Samples of the common window before and after the landmark (defaults: medians)."""
    pre = np.array([L - t[0] for t, L in zip(times, lm, strict=True)])
    post = np.array([t[-1] - L for t, L in zip(times, lm, strict=True)])
    before = float(np.median(pre)) if before_s is None else float(before_s)
    after = float(np.median(post)) if after_s is None else float(after_s)
    if not (np.isfinite(before) and before >= 0 and np.isfinite(after) and after >= 0):
        raise ConfigError(f"before_s and after_s must be >= 0, got {before!r}, {after!r}")
    n_before = int(round(before / dt))
    n_after = int(round(after / dt))
    if n_before + n_after < 1:
        raise ConfigError(
            f"common window [-{before}, {after}] s around the landmark is shorter than dt={dt}"
        )
    return n_before, n_after


def linear_time_normalise(
    times_list: Sequence[np.ndarray],
    values_list: Sequence[np.ndarray],
    n_samples: int,
    return_info: bool = False,
) -> tuple[np.ndarray, list[np.ndarray]] | tuple[np.ndarray, list[np.ndarray], dict]:
    """Rescale every motion linearly in time to the median duration.

    Motion ``i`` (duration ``D_i``) is resampled at ``t_i[0] + t_common * D_i / T`` with
    ``T = median(D_i)`` and ``t_common = linspace(0, T, n_samples)``.

    Args:
        times_list: Sample times of each motion (N_T_i,) [s], strictly increasing.
        values_list: Samples (N_T_i, N_J) (or (N_T_i,)).
        n_samples: Number of common samples (>= 2).
        return_info: Also return an ``info`` dict (``method`` "linear", ``durations_s``,
            ``time_scale`` = ``D_i / T``, ``window_s`` = ``[0, T]``, ``landmarks_s`` None,
            zero ``padded_s`` / ``trimmed_s``) like :func:`align_on_landmark`'s.

    Returns:
        ``(t_common, aligned)`` or ``(t_common, aligned, info)``; each aligned motion is
        (n_samples, N_J).
    """
    times, values = _check_motions(times_list, values_list)
    if isinstance(n_samples, bool) or int(n_samples) != n_samples or n_samples < 2:
        raise ConfigError(f"n_samples must be an integer >= 2, got {n_samples!r}")
    dur = np.array([t[-1] - t[0] for t in times])
    T = float(np.median(dur))
    t_common = np.linspace(0.0, T, int(n_samples))
    aligned = [
        _resample(t, v, t[0] + t_common * (d / T))
        for t, v, d in zip(times, values, dur, strict=True)
    ]
    if not return_info:
        return t_common, aligned
    info = {
        "method": "linear",
        "landmarks_s": None,
        "durations_s": dur.tolist(),
        "time_scale": (dur / T).tolist(),
        "window_s": [0.0, T],
        "padded_s": [[0.0, 0.0] for _ in times],
        "trimmed_s": [[0.0, 0.0] for _ in times],
        "duration_s": T,
        "n_samples": int(n_samples),
    }
    return t_common, aligned, info


def _resample(t: np.ndarray, v: np.ndarray, tq: np.ndarray) -> np.ndarray:
    """Linear interpolation per column; outside ``[t[0], t[-1]]`` the end samples repeat."""
    return np.column_stack([np.interp(tq, t, col) for col in v.T])


def _check_motions(
    times_list: Sequence[np.ndarray], values_list: Sequence[np.ndarray]
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    if len(times_list) != len(values_list):
        raise ConfigError(f"{len(times_list)} time arrays for {len(values_list)} value arrays")
    if len(times_list) == 0:
        raise ConfigError("no motions given")
    times, values = [], []
    n_j = None
    for i, (t, v) in enumerate(zip(times_list, values_list, strict=True)):
        t = np.asarray(t, dtype=float).ravel()
        v = np.asarray(v, dtype=float)
        if v.ndim == 1:
            v = v[:, None]
        if v.ndim != 2 or len(v) != len(t):
            raise ConfigError(
                f"motion {i}: values shape {np.shape(values_list[i])} does not match "
                f"{len(t)} sample times (expected (N_T, N_J))"
            )
        if len(t) < 2:
            raise ConfigError(f"motion {i}: needs at least 2 samples, got {len(t)}")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ConfigError(f"motion {i}: sample times must be finite and strictly increasing")
        if n_j is None:
            n_j = v.shape[1]
        elif v.shape[1] != n_j:
            raise ConfigError(f"motion {i}: {v.shape[1]} columns, motion 0 has {n_j}")
        times.append(t)
        values.append(v)
    return times, values
