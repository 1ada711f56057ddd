"""How many force plates an input has, and which of them carry a load: what ``legfoot replay``
and ``legfoot live`` read by default (every plate), and what the sources state in their ready
document (``wire.ready_text``: ``plates``, ``plates_loaded``).

Plates are numbered 1, 2, ... in the input's order, as the sources number them (the ``plate``
field of the plate cloud, ``wire.PLATE_CLOUD_FIELDS``; the per-plate topics,
``wire.forceplate_topic``). A rosbag2 recording's plates are read from its plate cloud, or from
the per-plate topics of a recording made before the cloud (``recording.read_recording_plates``).
No ROS here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from os import PathLike
from typing import Any

import numpy as np

CONTACT_THRESHOLD_N = 20.0
"""A plate is *loaded* when its vertical force reaches this at some sample: the contact
threshold of the filter and dynamics nodes (``threshold_n``) and of ``legfoot process``."""


@dataclass(frozen=True)
class PlateInventory:
    """``count`` plates (numbers 1..count), ``loaded`` the numbers of those that carry a
    load (None: not known, e.g. a live stream before it has sent a frame); ``source`` says where
    the count comes from."""

    count: int
    loaded: tuple[int, ...] | None
    source: str

    def not_read(self, n: int) -> tuple[int, ...]:
        """The plates a graph reading plates 1..``n`` leaves out: the loaded ones above ``n``
        (every one above ``n`` when it is not known which are loaded)."""
        above = range(n + 1, self.count + 1)
        return tuple(k for k in above if self.loaded is None or k in self.loaded)


def loaded_plates(plates: Sequence[Any], threshold_n: float = CONTACT_THRESHOLD_N) -> tuple[int, ...]:
    """The numbers (1-based) of the ``ForcePlateData`` whose vertical force reaches ``threshold_n``."""
    out = []
    for n, plate in enumerate(plates, start=1):
        fz = np.asarray(plate.force_n, dtype=float)[:, 2] if len(plate.force_n) else np.zeros(0)
        if fz.size and np.nanmax(np.where(np.isfinite(fz), fz, -np.inf)) >= threshold_n:
            out.append(n)
    return tuple(out)


def trial_plates(trial: Any, threshold_n: float = CONTACT_THRESHOLD_N) -> PlateInventory:
    """The plates of a read ``Trial``."""
    return PlateInventory(len(trial.plates), loaded_plates(trial.plates, threshold_n), str(trial.source))


def input_plates(path: str | PathLike, threshold_n: float = CONTACT_THRESHOLD_N, *,
                 marker_units: str | None = None) -> PlateInventory:
    """The plates of a capture file or rosbag2 recording, read as the replay source reads it
    (``files.trials.read_trial``; ``marker_units`` as there)."""
    from legfoot_ros.files.trials import read_trial
    return trial_plates(read_trial(path, marker_units=marker_units), threshold_n)


def qtm_plates(parameters: Any, where: str = "QTM") -> PlateInventory:
    """The plates of QTM's force parameters (``qtm.client.QtmParameters``): their number
    is known, which ones will be loaded is not."""
    return PlateInventory(len(parameters.plates), None, where)
