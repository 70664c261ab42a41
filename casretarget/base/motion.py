"""One in-memory form for every recording: :class:`Motion`.

Readers (:mod:`casretarget.io.readers`) fill it from OpenSim ``.mot``/``.sto``, ``.trc`` and
``.c3d`` files; :mod:`casretarget.io.motion_ops` resamples, crops and splits it; joint maps
(:mod:`casretarget.robots.joint_map`) turn it into robot joint targets. Missing samples stay NaN
(no interpolation); :attr:`Motion.mask` tells which coordinate samples are measured.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from casretarget.base.errors import DataError, unknown_name

#: OpenSim coordinates that are translations [m] (all others are rotations [rad]).
TRANSLATION_SUFFIXES = ("_tx", "_ty", "_tz")


def is_translation(name: str) -> bool:
    """Whether an OpenSim coordinate is translational (name ends in ``_tx``/``_ty``/``_tz``)."""
    return name.endswith(TRANSLATION_SUFFIXES)


@dataclass
class Motion:
    """A recorded (or synthetic) human motion.

    Attributes:
        time: Sample times (N,) [s], strictly increasing.
        coordinate_names: Names of the K generalised coordinates (OpenSim names).
        coordinates: Coordinate values (N, K) [rad for rotations, m for translations];
            NaN = missing.
        marker_names: Names of the M markers.
        markers: Marker positions (N, M, 3) [m]; NaN = missing.
        source: Where the motion comes from (file path or ``synthetic:...``).
        landmark_time: Time of a landmark event in this motion's own time axis, e.g. the
            peak knee flexion of a squat repetition [s]; ``None`` if not set.
        meta: Free-form metadata (``frame``: ``"opensim"`` or ``"robot"`` for the lab frame
            of markers and pelvis translations, units read, repetition index, ...).
    """

    time: np.ndarray
    coordinate_names: list[str] = field(default_factory=list)
    coordinates: np.ndarray = field(default_factory=lambda: np.empty((0, 0)))
    marker_names: list[str] = field(default_factory=list)
    markers: np.ndarray = field(default_factory=lambda: np.empty((0, 0, 3)))
    source: str = ""
    landmark_time: float | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.time = np.asarray(self.time, dtype=float).reshape(-1)
        n = self.time.size
        self.coordinate_names = list(self.coordinate_names)
        self.marker_names = list(self.marker_names)
        if self.coordinates is None or np.size(self.coordinates) == 0:  # not given
            self.coordinates = np.zeros((n, len(self.coordinate_names)))
        self.coordinates = np.asarray(self.coordinates, dtype=float)
        if self.markers is None or np.size(self.markers) == 0:  # not given
            self.markers = np.zeros((n, len(self.marker_names), 3))
        self.markers = np.asarray(self.markers, dtype=float)
        where = self.source or "motion"
        if self.coordinates.shape != (n, len(self.coordinate_names)):
            raise DataError(
                f"{where}: coordinates have shape {self.coordinates.shape}, expected "
                f"({n}, {len(self.coordinate_names)}) (frames, coordinate names)"
            )
        if self.markers.shape != (n, len(self.marker_names), 3):
            raise DataError(
                f"{where}: markers have shape {self.markers.shape}, expected "
                f"({n}, {len(self.marker_names)}, 3) (frames, marker names, xyz)"
            )
        if n > 1 and not np.all(np.diff(self.time) > 0):
            k = int(np.argmax(np.diff(self.time) <= 0))
            raise DataError(
                f"{where}: time is not strictly increasing at sample {k + 1} "
                f"({self.time[k]:.6g} s -> {self.time[k + 1]:.6g} s)"
            )

    @property
    def n_frames(self) -> int:
        """Number of samples N."""
        return int(self.time.size)

    @property
    def duration(self) -> float:
        """Time from first to last sample [s]."""
        return float(self.time[-1] - self.time[0]) if self.n_frames else 0.0

    @property
    def rate_hz(self) -> float:
        """Sampling rate from the median sample interval [Hz] (NaN with < 2 samples)."""
        if self.n_frames < 2:
            return float("nan")
        return float(1.0 / np.median(np.diff(self.time)))

    @property
    def mask(self) -> np.ndarray:
        """Which coordinate samples are measured (N, K) [bool]: ``isfinite(coordinates)``."""
        return np.isfinite(self.coordinates)

    @property
    def marker_mask(self) -> np.ndarray:
        """Which marker samples are measured (N, M) [bool]: all three components finite."""
        return np.all(np.isfinite(self.markers), axis=-1)

    def has_coordinate(self, name: str) -> bool:
        """Whether the motion has a coordinate of this name."""
        return name in self.coordinate_names

    def coordinate_index(self, name: str) -> int:
        """Column of a coordinate in :attr:`coordinates` (error lists valid names)."""
        try:
            return self.coordinate_names.index(name)
        except ValueError:
            raise DataError(
                unknown_name("coordinate", name, self.coordinate_names, self.source or "motion")
            ) from None

    def coordinate(self, name: str) -> np.ndarray:
        """Values of one coordinate (N,) [rad or m], NaN = missing.

        Raises:
            DataError: Unknown name (the message lists the valid names).
        """
        return self.coordinates[:, self.coordinate_index(name)]

    def marker(self, name: str) -> np.ndarray:
        """Positions of one marker (N, 3) [m], NaN = missing (error lists valid names)."""
        try:
            i = self.marker_names.index(name)
        except ValueError:
            raise DataError(
                unknown_name("marker", name, self.marker_names, self.source or "motion")
            ) from None
        return self.markers[:, i, :]

    def select(self, index) -> Motion:
        """A new motion with the samples ``index`` (slice, bool mask or index array).

        Time, landmark and metadata are kept as they are (no re-basing).
        """
        return Motion(
            time=self.time[index].copy(),
            coordinate_names=list(self.coordinate_names),
            coordinates=self.coordinates[index].copy(),
            marker_names=list(self.marker_names),
            markers=self.markers[index].copy(),
            source=self.source,
            landmark_time=self.landmark_time,
            meta=dict(self.meta),
        )
