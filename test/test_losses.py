"""What a graph run lost, by cause (``legfoot_ros.run.losses``, issue #15 point 7): the rule behind the
last console lines and the exit status of ``legfoot replay`` and ``legfoot live``. Summaries are
written here as the nodes write them."""

from __future__ import annotations

from legfoot_ros.run.losses import graph_losses, input_faults_of, loss_lines


def _summary(**dynamics) -> dict:
    return {"frames_missing": {"frames": 0}, "dynamics_node": {"frames_in": 300, **dynamics},
            "filter_node": {"incomplete_frames": 0}, "recorder_node": {"missed": {}, "skipped": {}, "received": {}}}


def test_a_clean_run_lost_nothing():
    assert graph_losses(_summary()) == {}
    assert loss_lines(_summary()) == ["  lost      nothing"]


def test_frames_that_went_without_their_late_plates_are_a_loss():
    """The case the console used to hide: 'missing 0' while 12 frames lost their kinetics."""
    losses = graph_losses(_summary(incomplete_frames=12, messages_late=30))
    assert losses == {"dynamics: frames that went without their late plate messages (no kinetics)": 12,
                      "dynamics: plate messages after their frame had gone": 30}
    assert loss_lines(_summary(incomplete_frames=12))[0].startswith("  lost      dynamics: frames that went")


def test_recorder_misses_and_frames_without_joint_states_are_losses():
    s = _summary()
    s["frames_missing"] = {"frames": 4}
    s["recorder_node"] = {"missed": {"/legfoot/markers": 380, "/legfoot/joint_states": 2},
                          "skipped": {"/legfoot/markers": 1, "/orthosis/ankle_torque_command": 0},
                          "received": {"/legfoot/markers": 620}}
    assert graph_losses(s) == {"frames without a joint state": 4, "recorder: messages not recorded": 382,
                               "recorder: messages it could not write": 1}


def test_both_legs_are_counted_per_leg():
    s = {"frames_missing": {"frames": 0}, "legs": {
        "right": {"dynamics_node": {"incomplete_frames": 2}},
        "left": {"dynamics_node": {"frames_failed": {"ConvergenceError": 1}}}}}
    assert graph_losses(s) == {"dynamics right: frames that went without their late plate messages (no kinetics)": 2,
                               "dynamics left: frames that failed": 1}


def test_the_input_s_faults_are_reported_apart_and_are_not_losses():
    s = _summary(messages_malformed_by_topic={"markers": 2}, frames_screened={"marker_non_finite": 1,
                                                                             "plate_beyond_bound": 0})
    assert graph_losses(s) == {}
    assert input_faults_of(s) == {"dynamics: unreadable markers messages": 2,
                                  "dynamics: frames with marker non finite": 1}
    assert loss_lines(s)[1].startswith("  input     ")


# ---- issue 23 point 1: every stage's summary enters the rule; what cannot be counted is a loss

def _run(**parts) -> dict:
    """A whole replay's summary as the launcher builds it (``nodes``: the stages that ran here)."""
    s = {"nodes": ["source", "dynamics", "recorder"], "frames_missing": {"frames": 0, "runs": []},
         "source_node": {"marker_frames": 387, "frames_dropped": 0}, "dynamics_node": {"frames_in": 387},
         "filter_node": {}, "recorder_node": {"missed": {}, "skipped": {}, "received": {"/legfoot/markers": 387}}}
    s.update(parts)
    return s


def test_a_killed_recorder_s_run_is_not_lost_nothing():
    """What today's launcher gathered after a recorder's kill -9 mid-replay (no recorder summary,
    the cut recording unreadable, so frames_missing null): it used to say 'lost nothing' (exit 0).
    Each unknown is a loss, naming the stage, and the cut bag's hint to recover it."""
    cut = ("/o/recording/recording.mcap: end of file: expected the MCAP summary and footer (a closed recording), "
           "got ... a recording cut short; run `legfoot recording recover /o/recording`")
    s = _run(recorder_node={}, frames_missing={"frames": None, "runs": [], "error": cut})
    losses = graph_losses(s)
    assert losses == {"frames without a joint state": f"not counted ({cut})",
                      "recorder: no summary (recorder_summary.json not written; its counts are unknown)": "no summary"}
    line = loss_lines(s)[0]
    assert line != "  lost      nothing" and "legfoot recording recover /o/recording" in line


def test_a_restarted_recorder_s_gap_and_its_unfinished_first_bag_are_losses():
    """The recorder restarted: what its segments together lack of what the source announced is
    counted (not the last segment's own shortfall), and the bag left unfinished is named with
    the command that finishes it."""
    s = _run(recorder_node={"missed": {"/legfoot/markers": 387}, "skipped": {}, "received": {}},
             recorder_segments={"segments": [], "unfinished": ["/o/recording"],
                                "missed": {"/legfoot/markers": 41, "/legfoot/joint_states": 44}},
             frames_missing={"frames": 44, "runs": [[1.0, 1.3, 44]]})
    assert graph_losses(s) == {
        "frames without a joint state": 44, "recorder: messages not recorded": 85,
        "recorder: /o/recording left unfinished (run `legfoot recording recover /o/recording`)": "unfinished"}


def test_a_summary_that_cannot_be_read_is_a_loss_naming_its_stage():
    s = _run(dynamics_node={"summary_error": "/o/dynamics_summary.json: an empty file"})
    assert graph_losses(s) == {"dynamics: summary unreadable (/o/dynamics_summary.json: an empty file; its counts "
                               "are unknown)": "summary unreadable"}
    s = _run(filter_node={}, nodes=["source", "filter", "dynamics", "recorder"])
    assert list(graph_losses(s)) == ["filter: no summary (filter_summary.json not written; its counts are unknown)"]


def test_the_source_s_counters_reach_the_rule():
    """The QTM case: 60 of 1589 frames published, the rest failed to be stamped (frames_failed),
    used to end 'lost nothing'; the marker source's failed publishes (frames_dropped) likewise."""
    s = _run(source_node={"marker_frames": 60, "frames_received": 1589, "frames_failed": 1529, "queue_dropped": 3})
    assert graph_losses(s) == {"source: frames it could not publish": 1529,
                               "source: frames dropped from its full queue": 3}
    assert graph_losses(_run(source_node={"marker_frames": 380, "frames_dropped": 7})) == {
        "source: frames it failed to publish": 7}


def test_no_source_timing_marks_is_a_loss_when_the_source_ran_here():
    s = _run(frames_missing={"frames": None, "runs": [], "why": "no source timing marks (/o/logs/source_timing.npy "
                                                                "not written)"})
    assert graph_losses(s) == {"frames without a joint state": "not counted (no source timing marks "
                                                               "(/o/logs/source_timing.npy not written))"}


def test_stages_on_another_host_need_no_summary_here():
    """--nodes dynamics: the source and recorder run elsewhere, so their summaries are not
    expected here, and frames missing are measured by the recorder's host."""
    s = {"nodes": ["dynamics"], "frames_missing": {"frames": None, "runs": [], "from": "not measured on this host "
                                                                                     "(no recorder here)"},
         "source_node": {}, "filter_node": {}, "recorder_node": {}, "dynamics_node": {"frames_in": 300}}
    assert graph_losses(s) == {}


def test_a_recorder_stopped_by_a_full_disk_says_so():
    s = _run(recorder_node={"missed": {}, "skipped": {}, "received": {"/legfoot/markers": 387},
                            "write_error": "[Errno 28] No space left on device", "not_written": {"/legfoot/markers": 200}})
    assert graph_losses(s) == {"recorder: writing stopped ([Errno 28] No space left on device)": "stopped",
                               "recorder: messages not written after it stopped": 200}
