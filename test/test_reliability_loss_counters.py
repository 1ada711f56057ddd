"""Every counter a stage reports reaches the loss rule (issue #23 point 1): each node, made in
this process, gives its summary (the dynamics and filter nodes' ``stats()``, the marker and QTM
sources' summaries, the recorder's at its close), and every key of it that holds a count is
either read by ``run.losses`` (a loss or an input fault) or stated there as neither
(``NOT_LOSSES``). A counter added to a node without a place in the rule fails here. Today the
QTM source's ``frames_failed`` (frames it could not stamp) and the marker source's
``frames_dropped`` were read by nothing."""

from __future__ import annotations

from pathlib import Path

import pytest

from inprocess import Nodes
from legfoot_ros.run.losses import unclassified_counters

BAGS = Path(__file__).resolve().parents[1] / "bags"


@pytest.fixture(scope="module")
def subject(synthetic_subject):
    return synthetic_subject


def test_every_counter_of_every_stage_has_a_place_in_the_loss_rule(subject, tmp_path):
    from legfoot_ros.nodes.dynamics import DynamicsNode
    from legfoot_ros.nodes.filter import FilterNode
    from legfoot_ros.nodes.marker_source import MarkerSourceNode
    from legfoot_ros.nodes.qtm_source import QtmSourceNode
    from legfoot_ros.nodes.recorder import RecorderNode

    with Nodes() as nodes:
        docs = {
            "dynamics": nodes.add(DynamicsNode, subject=str(subject)).stats(),
            "filter": nodes.add(FilterNode).stats(),
            "source": nodes.add(MarkerSourceNode, input=str(BAGS / "synthetic_walk.tsv"), markers="legfoot_synthetic",
                                wait_for_subscribers=1)._summary(),
            "qtm source": nodes.add(QtmSourceNode, markers="legfoot_synthetic", wait_for_subscribers=1).summary(),
            "recorder": nodes.add(RecorderNode, out=str(tmp_path / "rec")).close(),
        }
    found = {stage: unclassified_counters("source" if stage == "qtm source" else stage, doc)
             for stage, doc in docs.items()}
    assert found == {stage: [] for stage in docs}
    assert "frames_failed" in docs["qtm source"] and "frames_dropped" in docs["source"]  # what is checked exists
