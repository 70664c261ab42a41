"""Robot trajectory: base pose + joint angles per sample, optionally a B-spline behind it.

This is the contract between stages: the smoother writes it, the MuJoCo check, the recorder
and the FPCA read it. On disk it is ``trajectory.csv`` with columns ``time`` [s],
``base_x, base_y, base_z`` [m], ``base_qx, base_qy, base_qz, base_qw`` and one column per
actuated joint named as in the robot model [rad]; the spline (if any) is
``coefficients.csv`` (rows = basis functions, columns = joints) plus the basis definition in
``report.json`` under ``basis``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation, Slerp

from casretarget.base.bspline import UniformCubicBSpline
from casretarget.base.errors import DataError

BASE_COLUMNS = ["base_x", "base_y", "base_z", "base_qx", "base_qy", "base_qz", "base_qw"]


@dataclass
class Trajectory:
    """Sampled robot motion.

    Attributes:
        time: Sample times (N,) [s].
        base_pos: Base position (N, 3) [m].
        base_quat: Base orientation quaternions (N, 4), ``[qx, qy, qz, qw]``.
        joints: Joint angles (N, N_J) [rad].
        joint_names: Actuated joint names, robot order.
        spline: Basis the joints come from, if any.
        coefficients: Spline coefficients (N_B, N_J) [rad], if any.
    """

    time: np.ndarray
    base_pos: np.ndarray
    base_quat: np.ndarray
    joints: np.ndarray
    joint_names: list[str]
    spline: UniformCubicBSpline | None = None
    coefficients: np.ndarray | None = None

    @property
    def n_frames(self) -> int:
        """Number of samples."""
        return len(self.time)

    def configurations(self) -> np.ndarray:
        """Pinocchio configurations (N, 7 + N_J)."""
        return np.hstack([self.base_pos, self.base_quat, self.joints])

    def joints_at(self, t: np.ndarray, deriv: int = 0) -> np.ndarray:
        """Joint angles (or derivatives) at times ``t`` [rad/s^deriv].

        From the spline when there is one, else by linear interpolation (derivatives by
        finite differences); times are clipped to the trajectory's range.
        """
        t = np.clip(np.atleast_1d(np.asarray(t, float)), self.time[0], self.time[-1])
        if self.spline is not None and self.coefficients is not None:
            return self.spline.evaluate(self.coefficients, t, deriv)
        if deriv == 0:
            return np.column_stack([np.interp(t, self.time, q) for q in self.joints.T])
        d = np.gradient(self.joints, self.time, axis=0)
        if deriv == 1:
            return np.column_stack([np.interp(t, self.time, q) for q in d.T])
        raise ValueError("derivatives > 1 need a spline trajectory")

    def base_at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Base position [m] and quaternion (xyzw) at times ``t`` (linear / slerp)."""
        t = np.clip(np.atleast_1d(np.asarray(t, float)), self.time[0], self.time[-1])
        pos = np.column_stack([np.interp(t, self.time, p) for p in self.base_pos.T])
        if self.n_frames == 1:
            return pos, np.repeat(self.base_quat, len(t), 0)
        quat = Slerp(self.time, Rotation.from_quat(self.base_quat))(t).as_quat()
        return pos, quat

    def to_frame(self) -> pd.DataFrame:
        """The ``trajectory.csv`` table."""
        data = np.hstack([self.time[:, None], self.base_pos, self.base_quat, self.joints])
        return pd.DataFrame(data, columns=["time", *BASE_COLUMNS, *self.joint_names])

    def save(self, directory: Path) -> None:
        """Write ``trajectory.csv`` (and ``coefficients.csv`` if spline) into ``directory``."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        _atomic_csv(self.to_frame(), directory / "trajectory.csv")
        if self.coefficients is not None:
            c = pd.DataFrame(self.coefficients, columns=self.joint_names)
            c.index.name = "basis"
            _atomic_csv(c, directory / "coefficients.csv", index=True)

    @classmethod
    def load(cls, directory: Path) -> Trajectory:
        """Read a result directory (``trajectory.csv`` + optional spline files)."""
        directory = Path(directory)
        path = directory / "trajectory.csv" if directory.is_dir() else directory
        if not path.is_file():
            raise DataError(f"{path}: no trajectory.csv there")
        df = pd.read_csv(path)
        missing = [c for c in ["time", *BASE_COLUMNS] if c not in df.columns]
        if missing:
            raise DataError(f"{path}: missing columns {missing}")
        names = [c for c in df.columns if c not in ["time", *BASE_COLUMNS]]
        spline = coeffs = None
        rep, cpath = path.parent / "report.json", path.parent / "coefficients.csv"
        if rep.is_file() and cpath.is_file():
            basis = json.loads(rep.read_text()).get("basis")
            if basis:
                spline = UniformCubicBSpline.from_dict(basis)
                coeffs = pd.read_csv(cpath, index_col=0)[names].to_numpy()
        return cls(
            df["time"].to_numpy(),
            df[BASE_COLUMNS[:3]].to_numpy(),
            df[BASE_COLUMNS[3:]].to_numpy(),
            df[names].to_numpy(),
            names,
            spline,
            coeffs,
        )


def _atomic_csv(df: pd.DataFrame, path: Path, index: bool = False) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    df.to_csv(tmp, index=index, float_format="%.10g")
    tmp.replace(path)
