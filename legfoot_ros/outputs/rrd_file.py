"""Writing a ``.rrd`` (rerun) file from plain arrays: :class:`RrdColumns` (made by
``process_rerun.rrd_columns`` from a processed leg) to :func:`log_rrd`.

This module imports only numpy (rerun in :func:`log_rrd`), not the compiled core: the child
process ``legfoot process`` forks at its start imports rerun (0.4 s) on another core while the
parent processes the trial, without loading numba too, and the columns are pickled to it; the
parent itself never imports rerun.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["RrdColumns", "RrdSummary", "log_rrd"]


@dataclass(frozen=True)
class RrdSummary:
    """What :func:`log_rrd` wrote: the file, its frames and strides, the seconds it took."""

    path: Path
    frames: int
    strides: int
    seconds: float


@dataclass(frozen=True)
class RrdColumns:
    """What a leg's ``.rrd`` shows, as plain arrays (picklable, no rerun import): time ``t`` (s),
    per frame."""

    title: str
    side: str
    t: np.ndarray
    marker_labels: list[str]
    markers_m: np.ndarray
    """(frames, markers, 3), lab."""
    segment_names: list[str]
    """The bodies of the poses (``wire.SEGMENT_BODIES``)."""
    origins_m: np.ndarray
    quaternions_xyzw: np.ndarray
    force_n: np.ndarray
    """(frames, 3): the foot's ground reaction force."""
    cop_m: np.ndarray
    reactions: list[tuple[str, np.ndarray, np.ndarray]]
    """(joint, force (frames, 3) N, point (frames, 3) m)."""
    plots: list[tuple[str, str, np.ndarray]]
    """(entity, name, values (frames,)) of the scalar series on ``capture``."""
    strides: list[tuple[np.ndarray, np.ndarray]]
    """Per stride: (its frames' mask, their gait phase %)."""


def log_rrd(columns: RrdColumns, path: Path) -> RrdSummary:
    """Write ``path`` (a ``.rrd``, replaced if it exists) from :func:`rrd_columns`. Opens with
    ``rerun PATH``."""
    from legfoot_ros.outputs.rerun_log import RerunLog

    t0 = time.perf_counter()
    path = Path(path)
    if path.exists():
        path.unlink()
    c, t = columns, columns.t
    log = RerunLog(path, application_id="legfoot_process", powers=True, recording_name=c.title)
    try:
        log.markers_columns(t, c.marker_labels, c.markers_m)
        log.segments_columns(t, c.segment_names, c.origins_m, c.quaternions_xyzw)
        log.grf_columns(f"{c.side}_foot", t, c.force_n, c.cop_m)
        for joint, force, point in c.reactions:
            log.reaction_columns(joint, t, force, point)
        for entity, name, values in c.plots:
            log.series_columns(entity, name, t, values)
        plots = [*c.plots, (f"/plates/fz_n/{c.side}_foot", f"{c.side} foot", c.force_n[:, 2])]  # sent by grf_columns
        for k, (inside, phase) in enumerate(c.strides):
            if not inside.any():
                continue
            for entity, name, values in plots:
                log.cycle_columns(f"{entity}/stride{k + 1}", f"{name} stride {k + 1}", phase, values[inside])
    finally:
        log.close()
    return RrdSummary(path, len(t), len(c.strides), time.perf_counter() - t0)
