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
