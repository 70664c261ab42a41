"""Static PNG figures (matplotlib, headless Agg backend) for reports.

Figures are built with :class:`matplotlib.figure.Figure` (Agg canvas) rather than pyplot, so
no global backend or figure state is touched and nothing needs a display. Every function
writes its PNG atomically (``<name>.png.tmp`` then rename) and returns the path. Joint angles
are plotted in degrees, residuals in the unit of their column.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from casretarget.base.errors import DataError
from casretarget.base.trajectory import Trajectory

_STYLE = {
    "measured": {"color": "0.55", "lw": 1.0, "ls": "none", "marker": ".", "ms": 2.5},
    "smoothed": {"color": "C0", "lw": 1.8},
    "simulated": {"color": "C1", "lw": 1.3, "ls": "--"},
}


def _save(fig, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    try:
        fig.savefig(tmp, format="png", dpi=120, bbox_inches="tight")
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _figure(**kw) -> Figure:
    fig = Figure(**kw)
    FigureCanvasAgg(fig)
    return fig


def _grid(n: int, ncols: int = 3, w: float = 4.0, h: float = 2.6):
    ncols = max(1, min(ncols, n))
    nrows = max(1, math.ceil(n / ncols))
    fig = _figure(figsize=(w * ncols, h * nrows))
    axes = fig.subplots(nrows, ncols, squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    return fig, axes.ravel()


def plot_joint_curves(
    path,
    measured: Trajectory | None,
    smoothed: Trajectory,
    simulated: Trajectory | None = None,
    joints: Sequence[str] | None = None,
) -> Path:
    """Grid of joint angle curves [deg]: measured vs smoothed vs simulated.

    Args:
        path: Output PNG.
        measured: Mapped human joint angles (or None).
        smoothed: Smoothed trajectory (defines the joint set).
        simulated: Simulated trajectory (or None).
        joints: Joints to plot; default: leg joints (left_leg, right_leg, see
            :func:`casretarget.output.recording.limb_of`), else all joints.

    Returns:
        The PNG path.
    """
    from casretarget.output.recording import limb_of  # lazy: keeps rerun out of this import

    if joints is None:
        joints = [j for j in smoothed.joint_names if limb_of(j) in ("left_leg", "right_leg")]
        joints = joints or list(smoothed.joint_names)
    unknown = [j for j in joints if j not in smoothed.joint_names]
    if unknown:
        raise DataError(f"plot_joint_curves: unknown joints {unknown}")
    fig, axes = _grid(len(joints))
    sources = [("measured", measured), ("smoothed", smoothed), ("simulated", simulated)]
    for ax, j in zip(axes, joints, strict=False):
        for label, tr in sources:
            if tr is None or j not in tr.joint_names:
                continue
            q = tr.joints[:, tr.joint_names.index(j)]
            ax.plot(tr.time, np.degrees(q), label=label, **_STYLE[label])
        ax.set_title(j, fontsize=9)
        ax.set_xlabel("time [s]", fontsize=8)
        ax.set_ylabel("angle [deg]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", ncol=3, frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    return _save(fig, path)


FEW_POINTS = 10  # residual columns with at most this many values are drawn as markers


def plot_residuals(path, residuals_df: pd.DataFrame, tolerances: Mapping | None = None) -> Path:
    """One subplot per residual column over time, with its tolerance as a dashed line.

    Args:
        path: Output PNG.
        residuals_df: Table with column ``time`` [s] and residual columns.
        tolerances: Column -> tolerance (scalar, or ``(low, high)`` pair).

    Returns:
        The PNG path.
    """
    tolerances = tolerances or {}
    if "time" not in residuals_df.columns:
        raise DataError(f"plot_residuals: no 'time' column ({list(residuals_df.columns)})")
    cols = [c for c in residuals_df.columns if c != "time"]
    if not cols:
        raise DataError("plot_residuals: no residual columns")
    t = residuals_df["time"].to_numpy(float)
    fig, axes = _grid(len(cols), ncols=2, w=5.0)
    for ax, c in zip(axes, cols, strict=False):
        y = pd.to_numeric(residuals_df[c], errors="coerce")
        # a residual of a few samples only (end_speed_rad_s: first and last) has no line
        # between them: markers, or the panel is empty
        few = int(np.isfinite(y).sum()) <= FEW_POINTS
        ax.plot(t, y, color="C0", lw=1.3, marker="o" if few else None, ms=5)
        tol = tolerances.get(c)
        if tol is not None:
            for v in np.atleast_1d(np.asarray(tol, float)):
                ax.axhline(v, color="C3", ls="--", lw=1.0, label="tolerance")
        # no offset notation: values sitting on their bound (0.05 - 1e-7) read as "1e-7+5e-2"
        ax.ticklabel_format(axis="y", useOffset=False)
        if few and np.nanmin(y) >= 0:  # a few magnitudes: from 0, the bound in view
            top = max(float(np.nanmax(y)), *np.atleast_1d(np.asarray(tol or 0.0, float)))
            ax.set_ylim(0.0, 1.25 * top if top > 0 else 1.0)
        ax.set_title(c, fontsize=9)
        ax.set_xlabel("time [s]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


def plot_fpca_scores(
    path,
    scores_df: pd.DataFrame,
    representatives: Mapping[str, np.ndarray] | None = None,
    synthesized: Mapping[str, np.ndarray] | None = None,
    dims: tuple[int, int] = (1, 2),
    title: str | None = None,
) -> Path:
    """Scatter of FPC scores ``fpc<dims[0]>`` vs ``fpc<dims[1]>`` coloured by class.

    With a ``subject`` column of more than one subject, subjects get different markers.
    Representatives are drawn as black stars, synthesized motions as red crosses, labelled.

    Returns:
        The PNG path.
    """
    a, b = (f"fpc{d}" for d in dims)
    for c in ("class", a, b):
        if c not in scores_df.columns:
            raise DataError(f"plot_fpca_scores: missing column {c!r}")
    fig = _figure(figsize=(6.5, 5.0))
    ax = fig.subplots()
    subjects = (
        list(dict.fromkeys(scores_df["subject"].astype(str)))
        if "subject" in scores_df.columns
        else []
    )
    markers = "osD^vP<>"
    for i, (cls, sub) in enumerate(scores_df.groupby("class", sort=False)):
        if len(subjects) > 1:
            for k, subj in enumerate(subjects):
                ss = sub[sub["subject"].astype(str) == subj]
                if len(ss):
                    ax.scatter(
                        ss[a],
                        ss[b],
                        s=26,
                        color=f"C{i % 10}",
                        marker=markers[k % len(markers)],
                        label=f"{cls} / {subj}",
                        alpha=0.8,
                    )
        else:
            ax.scatter(sub[a], sub[b], s=22, color=f"C{i % 10}", label=str(cls), alpha=0.8)
    for pts, marker, color, lab in (
        (representatives, "*", "k", "representative"),
        (synthesized, "X", "C3", "synthesized"),
    ):
        if not pts:
            continue
        first = True
        for name, v in pts.items():
            v = np.asarray(v, float).ravel()
            x, y = (v[d - 1] if len(v) >= d else 0.0 for d in dims)
            ax.scatter(
                [x],
                [y],
                marker=marker,
                s=160,
                color=color,
                edgecolor="w",
                label=lab if first else None,
                zorder=3,
            )
            ax.annotate(str(name), (x, y), textcoords="offset points", xytext=(5, 5), fontsize=8)
            first = False
    ax.set_xlabel(a)
    ax.set_ylabel(b)
    if title:
        ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return _save(fig, path)


def plot_fpca_separability(path, rows: Sequence[Mapping], chosen: str | None = None) -> Path:
    """Bars of leave-one-out nearest-centroid accuracy (2 and 3 FPCs) per FPCA variant.

    Args:
        path: PNG path.
        rows: One mapping per variant with ``variant`` and the keys
            ``loo_nearest_centroid_accuracy_<k>`` / ``loo_strict_nearest_centroid_accuracy_<k>``
            and ``explained_variance_ratio_<k>`` for k = 2, 3 (None = not available).
        chosen: The variant used (its label is marked).

    Returns:
        The PNG path.
    """
    rows = [r for r in rows if "variant" in r]
    if not rows:
        raise DataError("plot_fpca_separability: no variants given")
    series = [
        ("loo_nearest_centroid_accuracy_2", "LOO, 2 FPCs"),
        ("loo_strict_nearest_centroid_accuracy_2", "strict LOO, 2 FPCs"),
        ("loo_nearest_centroid_accuracy_3", "LOO, 3 FPCs"),
        ("loo_strict_nearest_centroid_accuracy_3", "strict LOO, 3 FPCs"),
    ]
    fig = _figure(figsize=(8.0, 4.2))
    ax = fig.subplots()
    x = np.arange(len(rows))
    width = 0.8 / len(series)
    for i, (key, lab) in enumerate(series):
        vals = [r.get(key) for r in rows]
        ax.bar(
            x + (i - (len(series) - 1) / 2) * width,
            [np.nan if v is None else v for v in vals],
            width,
            label=lab,
            color=f"C{i}",
        )
    labels = []
    for r in rows:
        ev2, ev3 = r.get("explained_variance_ratio_2"), r.get("explained_variance_ratio_3")
        ev = f"\nEV {ev2:.0%} / {ev3:.0%}" if ev2 is not None and ev3 is not None else ""
        mark = " (used)" if chosen is not None and r["variant"] == chosen else ""
        labels.append(f"{r['variant']}{mark}{ev}")
    ax.set_xticks(x, labels, fontsize=7)
    ax.axhline(0.5, color="0.5", lw=0.8, ls=":")
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("nearest-centroid accuracy")
    ax.set_title(
        "class separability by FPCA variant (EV = explained variance, 2 / 3 FPCs)", fontsize=9
    )
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return _save(fig, path)


def plot_fpca_joint(
    path,
    t: np.ndarray,
    curves: Mapping[str, np.ndarray],
    joint_name: str,
    ylabel: str = "angle [rad]",
) -> Path:
    """Several curves of one joint over ``t`` (e.g. class representatives, u = 0.3/0.5/0.7).

    Returns:
        The PNG path.
    """
    t = np.asarray(t, float)
    fig = _figure(figsize=(6.5, 4.0))
    ax = fig.subplots()
    for i, (label, y) in enumerate(curves.items()):
        y = np.asarray(y, float).ravel()
        if y.shape != t.shape:
            raise DataError(f"plot_fpca_joint: curve {label!r} has {y.shape}, t has {t.shape}")
        ax.plot(t, y, color=f"C{i % 10}", lw=1.6, label=str(label))
    ax.set_title(joint_name)
    ax.set_xlabel("normalised time")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)
