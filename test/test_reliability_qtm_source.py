"""Issue #23 point 2: the live source (``legfoot_qtm_source``, in this process: ``inprocess``)
counts every frame QTM sent that it did not publish, by cause, under its summary's
``frames_not_published``, and those counts are losses of the run (``run.losses``: ``legfoot live``
then exits 1 naming them). The emulator injects the faults; the expected counts follow from
which frames were faulted."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("qtm_rt")
pytest.importorskip("rclpy")

from inprocess import Nodes  # noqa: E402
from legfoot_ros.files.trials import read_trial  # noqa: E402
from legfoot_ros.qtm.emulator import FrameFault, QtmEmulator  # noqa: E402
from legfoot_ros.run.losses import graph_losses, loss_lines  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
WALK = ROOT / "bags" / "synthetic_walk.tsv"                     # 331 frames at 100 Hz
MAP = ROOT / "config" / "markers" / "legfoot_synthetic.yaml"


@pytest.fixture(scope="module")
def trial():
    return read_trial(WALK)


def _source_run(trial, faults: dict[int, FrameFault], rate_scale: float = 8.0) -> dict:
    """The source against the emulator (faults injected) from its first frame to its last; the
    source's summary."""
    from legfoot_ros.nodes.qtm_source import QtmSourceNode
    emu = QtmEmulator(trial, rate_scale=rate_scale)
    emu.faults.update(faults)
    with emu, Nodes() as nodes:
        src = nodes.add(QtmSourceNode, qtm_host="127.0.0.1", qtm_port=emu.port, markers=str(MAP))
        nodes.spin_until(lambda: emu.stats["frames_sent"] > 0 and not emu.running, 20.0, "the emulator's last frame")

        def settled() -> bool:  # the source has taken every frame it will: no new one for 0.5 s
            before = src.frames_received
            nodes.spin_for(0.5)
            return src.frames_received == before

        nodes.spin_until(settled, 20.0, "the source's last frame")
        src.stop()
        src.drain()
        return src.summary()


def test_frames_whose_stamps_cannot_be_published_are_counted_and_are_losses(trial):
    """From frame 61 on QTM's timestamps are 3e9 s later (beyond the int32 seconds of a ROS Time,
    2^31 s since the epoch): frames 61 .. 331 cannot be stamped. They are not published and
    counted under 'stamp_out_of_range' (not an exception per frame counted nowhere the loss rule
    reads), frames 1 .. 60 are published, and the loss rule names them."""
    n = len(trial.markers.time_s)
    s = _source_run(trial, {61: FrameFault(timestamp_step_us=3_000_000_000_000_000)})
    assert s["marker_frames"] == 60 and s["frames_received"] == n
    losses = graph_losses({"source_node": s, "frames_missing": {"frames": 0}})
    assert losses == {"source: frames not published (stamp out of range)": n - 60}
    assert s["frames_not_published"]["stamp_out_of_range"] == n - 60
    assert s["frames_failed"] == 0 and sum(s["frames_not_published"].values()) == n - 60
    assert "stamp out of range" in loss_lines({"source_node": s, "frames_missing": {"frames": 0}})[0]


def test_non_finite_short_component_and_stuck_frame_numbers_are_counted_by_cause(trial):
    """Frame 20 has an infinite marker coordinate, frame 40's 3D component lacks a marker, and
    from frame 300 on QTM's frame counter sticks at 0 (timestamps going on): 1 + 1 + 32 frames not
    published, each under its cause, the 297 others published; all of them losses."""
    n = len(trial.markers.time_s)
    s = _source_run(trial, {20: FrameFault(marker_value=float("inf")), 40: FrameFault(markers_missing=1),
                            300: FrameFault(frame_numbers_stuck_at=0)})
    nd = s["frames_not_published"]
    assert (nd["non_finite"], nd["marker_count"], nd["frame_number_stuck"]) == (1, 1, n - 299)
    assert sum(nd.values()) == 2 + n - 299 and s["marker_frames"] == n - sum(nd.values())
    losses = graph_losses({"source_node": s, "frames_missing": {"frames": 0}})
    assert losses == {"source: frames not published (non finite)": 1,
                      "source: frames not published (marker count)": 1,
                      "source: frames not published (frame number stuck)": n - 299}


def test_a_clean_stream_loses_nothing(trial):
    """No fault: every frame published, every cause listed at 0, no loss."""
    s = _source_run(trial, {})
    assert s["marker_frames"] == len(trial.markers.time_s)
    assert set(s["frames_not_published"]) >= {"stamp_out_of_range", "non_finite", "marker_count",
                                              "frame_number_stuck", "undecodable", "failed"}
    assert not any(s["frames_not_published"].values())
    assert graph_losses({"source_node": s, "frames_missing": {"frames": 0}}) == {}
