"""A looping replay's and a looping QTM's seams (issue #23 point 3): the marker source with
``loop`` and ``loop_for_s`` (``legfoot replay --loop-for``), and the QTM emulator with ``loop``
(``legfoot qtm-emulator --loop``, the soak's input), play the trial again from its start, the
stamps going on, so every marker jumps back by the walkway's length between two frames. The dynamics
node (in this process, over DDS) restarts its estimates there (``core.jumps``): one restart per
seam, counted as a marker jump, the frames after it settling; no moment beyond the single pass's
(before: the seam's 4.3 m step went through the filters and derivatives as one frame, and the
moments read hundreds of N·m there)."""

from __future__ import annotations

from pathlib import Path

import pytest

from inprocess import Nodes

BAGS = Path(__file__).resolve().parents[1] / "bags"


@pytest.fixture(scope="module")
def subject(synthetic_subject):
    return synthetic_subject


def _replay(subject: Path, **loop: float | bool) -> tuple[dict, dict]:
    """The synthetic walk replayed at 10 times real time into a dynamics node: (the node's
    statistics, the source's summary)."""
    from legfoot_ros.nodes.dynamics import DynamicsNode
    from legfoot_ros.nodes.marker_source import MarkerSourceNode

    with Nodes() as nodes:
        dyn = nodes.add(DynamicsNode, subject=subject, plates=2)
        source = nodes.add(MarkerSourceNode, input=BAGS / "synthetic_walk.tsv", markers="legfoot_synthetic",
                           rate=10.0, wait_for_subscribers=1, exit_when_done=True, **loop)
        nodes.spin_until(lambda: source.finished, 60, "the source's end")
        nodes.spin_until(lambda: dyn.done, 30, "the dynamics node's end of stream")
        return dyn.stats(), source._summary()


def test_each_loop_of_a_replay_is_a_seam_the_estimates_restart_at(subject):
    """The walk played once, then looped for 0.5 s of wall time (2 or more passes): every frame
    in and out, each joint's peak moment that of the single pass (before, on main: the
    talocalcaneal 12.0 N·m for 5.1, the leg rotation 5.2 for 0.13), the frames without kinetics
    and those settling those of the single pass times the passes, one restart per seam."""
    once, one = _replay(subject)
    looped, src = _replay(subject, loop=True, loop_for_s=0.5)
    passes = src["passes"]
    assert one["passes"] == 1 and passes >= 2
    assert looped["frames_in"] == looped["frames_out"] == passes * once["frames_in"]
    for dof, single in once["peak_moments_nm"].items():
        got = looped["peak_moments_nm"][dof]
        # each pass's frame times are later ones (the stamps go on): the derivatives' rounding differs
        # at 1e-6 of a moment; a seam through the filters read hundreds of N·m
        assert got <= single + 1e-4 * max(1.0, abs(single)), \
            f"{dof}: a moment of {got:.2f} N·m over {passes} passes (single pass {single:.2f} N·m)"
    assert looped["frames_without_kinetics"] == passes * once["frames_without_kinetics"]
    assert looped["marker_jumps"] == looped["stream_restarts"] == passes - 1
    assert once["marker_jumps"] == once["stream_restarts"] == 0
    assert looped["frames_settling"] == passes * once["frames_settling"]


MAP = Path(__file__).resolve().parents[1] / "config" / "markers" / "legfoot_synthetic.yaml"


def _live(subject: Path, **loop: bool | int) -> dict:
    """The synthetic walk served by the QTM emulator at 5 times real time into the QTM source and a
    dynamics node (in this process, over DDS) until the emulator's last frame: the dynamics node's
    statistics."""
    from legfoot_ros.files.trials import read_trial
    from legfoot_ros.nodes.dynamics import DynamicsNode
    from legfoot_ros.nodes.qtm_source import QtmSourceNode
    from legfoot_ros.qtm.emulator import QtmEmulator

    emu = QtmEmulator(read_trial(BAGS / "synthetic_walk.tsv"), rate_scale=5.0, **loop)
    port = emu.start()
    try:
        with Nodes() as nodes:
            dyn = nodes.add(DynamicsNode, subject=subject, plates=2, late_ms=60000.0)
            source = nodes.add(QtmSourceNode, qtm_host="127.0.0.1", qtm_port=port, markers=str(MAP), plates=2,
                               wait_for_subscribers=1)
            nodes.spin_until(lambda: emu.stats["frames_sent"] > 0, 40, "the emulator's first frame")
            nodes.spin_until(lambda: not emu.running, 40, "the emulator's last frame")
            nodes.spin_for(0.5)
            source.finish()  # as at Ctrl-C: the done message with the frame count
            nodes.spin_until(lambda: dyn.done, 30, "the dynamics node's end of stream")
            stats = dyn.stats()
            nodes.finish(dyn)
            nodes.finish(source)
            return stats
    finally:
        emu.stop()


def test_each_loop_of_the_qtm_emulator_is_a_seam_the_estimates_restart_at(subject):
    """The live path at a loop of QTM (the emulator playing the walk twice, frame numbers and
    timestamps going on): one restart at the seam, counted as a marker jump, every frame in and
    out, and no joint's peak moment beyond the single pass's (before, on main: a looping emulator
    gave 243 N·m against a single pass's largest 148)."""
    once = _live(subject)
    twice = _live(subject, loop=True, passes=2)
    assert twice["frames_in"] == twice["frames_out"] == 2 * once["frames_in"] > 600
    assert twice["marker_jumps"] == twice["stream_restarts"] == 1
    assert once["marker_jumps"] == once["stream_restarts"] == 0
    for dof, single in once["peak_moments_nm"].items():
        got = twice["peak_moments_nm"][dof]
        # float32 mm on QTM's wire: each pass's numbers are those of the single pass to rounding
        assert got <= single + 1e-3 * max(1.0, abs(single)), \
            f"{dof}: a moment of {got:.2f} N·m over two passes (single pass {single:.2f} N·m)"
