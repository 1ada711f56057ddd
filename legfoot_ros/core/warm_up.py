"""The per-frame work of the nodes run once over synthetic frames before a stream starts (also
part of the workload the kernel build records, ``cli.build_kernels.STAGES``). ROS-free.

Built ahead of time, the kernels are loaded with the package; under the JIT fallback a kernel is
loaded on its first call (a few ms each from numba's cache, up to seconds when it has to be
compiled). Either way a node runs every per-frame code path once before it says it is ready (the
first frames of each Python path are slower too): the first real frames then wait for nothing. :func:`leg_stream` is the
dynamics node's (the leg processor over enough frames of a standing subject with a heel load
that every stage settles and solves: filter, plate rules, drivers, inverse dynamics, segment
quaternions), :func:`filter_stream` the filter node's; the QTM source has its own
(``nodes.qtm_source._warm_up``). ``test_warm_up`` checks that a real stream after each
loads no further kernel.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

WARM_UP_RATE_HZ = 100.0
"""Frame rate of the synthetic warm-up frames (the kernels' types do not depend on it)."""


@dataclass(frozen=True)
class WarmUp:
    """What a warm-up ran: its wall time (s), frames pushed and frames solved (inverse dynamics)."""

    seconds: float
    frames: int
    solved: int


def _standing_plates(heel_xy: Sequence[float] | np.ndarray, n_plates: int) -> tuple[np.ndarray, list[np.ndarray | None]]:
    """Plates of one frame (P, 9) with 600 N on plate 1 at 3 cm ahead of the heel marker, and the
    plates' corners (plate 1, 0.5 x 0.16 m, under this foot only; the others ahead of it)."""
    plates = np.zeros((n_plates, 9))
    x, y = float(heel_xy[0]), float(heel_xy[1])
    plates[0] = [0.0, 0.0, 600.0, x + 0.03, y, 0.0, 0.0, 0.0, 0.0]
    outlines: list[np.ndarray | None] = []
    for i in range(n_plates):
        cx = x + 0.15 + 0.6 * i
        outlines.append(np.array([[cx + 0.25, y - 0.08, 0.0], [cx - 0.25, y - 0.08, 0.0],
                                  [cx - 0.25, y + 0.08, 0.0], [cx + 0.25, y + 0.08, 0.0]]))
    return plates, outlines


def leg_stream(calibration: Any, *, stage: str, n_plates: int, lag_frames: int | None = None,
               lag_ms: float | None = None, upstream_settle_frames: int | None = None) -> WarmUp:
    """Run a throw-away ``LegProcessor`` (``stage``, ``lag_frames`` or ``lag_ms`` as one of the
    dynamics node's processors: fixed_lag, causal, none or controller) over the subject standing
    still in its own reference pose (the
    calibration's markers: the rigid-segment and plausibility checks pass, the foot is planted)
    with a heel load on a plate that has an outline, long enough that the stage settles and
    frames are solved, and take each solved frame's segment quaternions
    (``LegFootModel.frame_quaternions``) as the node publishes them."""
    from legfoot_ros.core.leg import LegProcessor
    from legfoot_ros.core.protocol import PROTOCOL_MARKERS

    t0 = time.perf_counter()
    n_pl = max(int(n_plates), 1)
    proc = LegProcessor(calibration, rate_hz=WARM_UP_RATE_HZ, stage=stage, lag_frames=lag_frames, lag_ms=lag_ms,
                        n_plates=n_pl, upstream_settle_frames=upstream_settle_frames)
    frames = proc.settle_frames + proc.lag_frames + 8
    pose = calibration.reference_markers_m
    own = np.array([np.asarray(pose[m], dtype=float).reshape(3) if m in pose else np.full(3, np.nan)
                    for m in PROTOCOL_MARKERS])
    heel = own[PROTOCOL_MARKERS.index("M9")]
    plates, outlines = _standing_plates(heel[:2] if np.isfinite(heel).all() else np.nanmean(own, axis=0)[:2], n_pl)
    proc.set_plate_outlines(outlines)
    outs = []
    for k in range(frames):
        outs += proc.push_all(k / WARM_UP_RATE_HZ, own, None, plates)
    outs += proc.flush()
    solved = 0
    for out in outs:
        if out.result is not None:
            solved += 1
            proc.model.frame_quaternions(out.result.q)
    return WarmUp(time.perf_counter() - t0, frames, solved)


def filter_stream(lag_frames: int, n_plates: int = 2) -> WarmUp:
    """The filter node's per-frame work over synthetic frames: its filter stage
    (``core.leg.FilterStage``: the frame screen, the plates' filter input, the filters), in both
    of its modes, through a gap, a restart and the end of the stream."""
    from legfoot_ros.core.leg import FilterStage

    t0 = time.perf_counter()
    n_pl = max(int(n_plates), 1)
    plates = np.zeros((n_pl, 9))
    plates[0, 2] = 600.0
    lag = max(int(lag_frames), 1)
    frames = 3 * lag + 40
    for stage in ("causal", "fixed_lag"):
        warm = FilterStage(26, n_pl, rate_hz=WARM_UP_RATE_HZ, stage=stage, lag_frames=lag, threshold_n=20.0)
        for k in range(frames):
            t = k / WARM_UP_RATE_HZ + (0.5 if k > frames // 2 else 0.0)  # a step in the frame times: a restart
            warm.push(t, np.full((26, 3), np.nan if k == 5 else float(k)), plates)
        warm.flush()
    return WarmUp(time.perf_counter() - t0, frames, 0)
