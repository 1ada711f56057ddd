"""The filter node's outputs dated right (issue: its causal outputs were stamped with the newest
frame though they describe a state the markers' group delay older, 52 ms at 100 Hz, 6 Hz, and
the plates' 18 ms), in one process without a graph: frames handed to the node's own batch
handler, the published bytes captured by replacing the publishers' publish. A marker gliding at
constant speed and a plate force rising as a ramp: a causal Butterworth delays a ramp by exactly
its 0 Hz group delay (scipy's design, ``filters.group_delay_frames``), so each published value
is the input of the frame its stamp names within the rounding of that delay to whole frames.
Every input frame is published once, in order, the end of the stream and a restart included."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from legfoot_ros.core.filters import group_delay_frames
from legfoot_ros.core.leg import causal_delays
from inprocess import Nodes

RATE = 100.0
N = 300
SPEED = 0.5  # m/s along x
FORCE_STEP = 10.0  # N per frame
STAMP0 = 1_700_000_000 * 10**9
DT_NS = int(round(1e9 / RATE))


def _frames(stamps_ns):
    """PendingFrames of 3 markers gliding at ``SPEED`` and one plate whose vertical force rises by
    ``FORCE_STEP`` per frame, COP fixed; the inputs (x of marker 0, Fz) by stamp."""
    from legfoot_ros.nodes._framing import PendingFrame

    out, truth = [], {}
    for s in stamps_ns:
        k = (s - STAMP0) / DT_NS
        m = np.zeros((3, 3))
        m[:, 0] = SPEED * k / RATE
        m[:, 1] = [0.0, 0.1, 0.2]
        p = np.zeros((1, 9))
        p[0, 2], p[0, 3] = 300.0 + FORCE_STEP * k, 0.1
        out.append(PendingFrame(int(s), m, p))
        truth[int(s)] = (m[0, 0], p[0, 2])
    return out, truth


def _run(mode: str, stamps_ns, **params):
    """The node fed ``stamps_ns`` one frame at a time, then told the source is done: (the marker
    and plate messages it published as (stamp, x of marker 0, Fz), the node's stats)."""
    from legfoot_ros.nodes import messages as mm
    from legfoot_ros.nodes.filter import FilterNode

    with Nodes() as nodes:
        node = nodes.add(FilterNode, mode=mode, plates=1, rate_hz=RATE, **params)
        markers, plates = [], []
        node.pub_markers.publish = markers.append
        node.pub_plates.publish = plates.append
        frames, truth = _frames(stamps_ns)
        for f in frames:
            assert node._accept_markers(f.stamp_ns, f.markers)
            node._process_batch([f])
        node.end.announce(json.dumps({"frames_out": len(frames)}), time.monotonic())
        node._check_done()
        out_m = [(mm.header_of_raw(b)[0], mm.cloud_from_raw(b)[1][0, 0]) for b in markers]
        out_p = [(s, p[0, 2]) for s, p in (mm.plates_from_raw(b, 1) for b in plates)]
        stats = node.stats()
    return out_m, out_p, truth, stats


def test_the_causal_node_stamps_each_output_with_the_frame_it_describes():
    """mode causal: every frame published once, in stamp order, markers and plates alike; past the
    filters' start transient, each published marker position is the input of its stamp's frame
    within (D_m - tau_m) frames of the motion and each force within (D_p - tau_p) frames of the
    ramp (D: the whole-frame delays of ``causal_delays``; 0.24 and -0.18 frames at 100 Hz), where
    stamped with the newest frame they were tau_m = 5.24 and tau_p = 1.82 frames old."""
    stamps = [STAMP0 + k * DT_NS for k in range(N)]
    out_m, out_p, truth, stats = _run("causal", stamps)
    assert [s for s, _ in out_m] == stamps and [s for s, _ in out_p] == stamps
    d_m, d_p = causal_delays(RATE, 6.0, 16.0)
    err_m, err_p = d_m - group_delay_frames(RATE, 6.0), d_p - group_delay_frames(RATE, 16.0)
    settled = slice(100, None)  # 1 s: the start transients are gone; the end's odd extension of a ramp is the ramp
    dx = np.array([x - truth[s][0] for s, x in out_m[settled]])
    dfz = np.array([fz - truth[s][1] for s, fz in out_p[settled]])
    step_m = SPEED / RATE
    assert np.allclose(dx, err_m * step_m, atol=0.01 * step_m), (dx.min() / step_m, dx.max() / step_m)
    assert np.allclose(dfz, err_p * FORCE_STEP, atol=0.01 * FORCE_STEP), (dfz.min(), dfz.max())
    assert stats["delay_frames"] == d_m and stats["frames_in"] == stats["frames_out"] == N


def test_the_fixed_lag_node_publishes_every_frame_once_through_a_restart():
    """mode fixed_lag, lag 10 frames: 20 frames never arrive mid-stream (a step in the stamps): the
    stream restarts once there (the frames held are published first, their window ending at the
    step), and every frame that came is published once, in order, stamped with its own capture
    time: a ramp comes out of the zero-phase smoother as the ramp, away from each stream's ends
    within 0.1 of a frame's motion (measured 0.046: the window's end taken as the signal's), so a
    stamp one frame off (an error of 1) would show."""
    ks = list(range(0, 150)) + list(range(170, N))
    stamps = [STAMP0 + k * DT_NS for k in ks]
    out_m, out_p, truth, stats = _run("fixed_lag", stamps, lag_frames=10)
    assert [s for s, _ in out_m] == stamps and [s for s, _ in out_p] == stamps
    assert stats["stream_restarts"] == 1 and stats["lag_frames"] == stats["delay_frames"] == 10
    assert stats["frames_in"] == stats["frames_out"] == len(stamps)
    step_m = SPEED / RATE
    for s, x in out_m:
        k = (s - STAMP0) // DT_NS
        if 30 <= k < 140 or 200 <= k < 290:
            assert x - truth[s][0] == pytest.approx(0.0, abs=0.1 * step_m), k
