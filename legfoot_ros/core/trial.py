"""In-memory containers of a recorded trial (markers, force plates, subject data, events).

Readers of file formats live in ``legfoot_ros.files``; they return these containers with
every quantity already in SI units and in a right-handed, Z-up lab frame (a Y-up lab is rotated
into it; ``Trial.lab_to_file`` records the rotation). Occluded marker samples are NaN.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass
class MarkerData:
    """Marker trajectories: ``positions_m`` (frames, markers, 3) in the lab frame, m; NaN where a
    marker is occluded. ``time_s`` (frames) starts at the first frame of the file."""

    labels: list[str]
    positions_m: Array
    rate_hz: float
    time_s: Array

    def index(self, label: str) -> int:
        try:
            return self.labels.index(label)
        except ValueError:
            raise KeyError(f"marker {label!r} not in the trial; labels are {self.labels}") from None

    def trajectory(self, label: str) -> Array:
        """(frames, 3) of one marker, m."""
        return self.positions_m[:, self.index(label), :]


@dataclass
class ForcePlateData:
    """One force plate's samples in the lab frame (Z up), at the plate's own rate.

    ``force_n`` is the force that the ground (plate) exerts on the foot, N; ``cop_m`` the centre
    of pressure on the plate surface, m (NaN while the plate is unloaded); ``free_moment_nm``
    the free moment about the vertical through the COP, N·m (as a 3-vector, lab frame);
    ``corners_m`` (4, 3) the plate's corners in the lab frame (for deciding which foot is on it).
    """

    name: str
    rate_hz: float
    time_s: Array
    force_n: Array
    cop_m: Array
    free_moment_nm: Array
    corners_m: Array


@dataclass
class TrialEvent:
    """A gait event stored in the file (e.g. C3D EVENT group): label such as 'Foot Strike' or
    'Foot Off', context 'Left'/'Right'/'' and time in s from the first frame."""

    label: str
    context: str
    time_s: float


@dataclass
class Trial:
    """A recorded trial, ready for the pipeline."""

    source: str
    markers: MarkerData
    plates: list[ForcePlateData] = field(default_factory=list)
    subject: dict[str, float] = field(default_factory=dict)
    """What the file says about the subject, SI: e.g. {'mass_kg': 71.0, 'height_m': 1.77}."""
    events: list[TrialEvent] = field(default_factory=list)
    lab_to_file: Array = field(default_factory=lambda: np.eye(3))
    """Rotation R with p_file = R p_lab (identity for a Z-up file)."""
    notes: list[str] = field(default_factory=list)
    """What the reader converted or assumed (units, axes, filled values)."""
