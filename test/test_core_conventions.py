"""The sign-convention table, checked on the geometry it describes (both sides)."""

from __future__ import annotations

import numpy as np
import pytest

from legfoot_ros.core import DOF_NAMES, LegFootModel, scale_subject
from legfoot_ros.core.conventions import DOF_CONVENTIONS, conventions_markdown
from legfoot_ros.core.model import SLOTS


def _posed(model: LegFootModel, dof: str, angle: float) -> dict[str, np.ndarray]:
    ref = model.reference_slots
    angles = np.zeros(7)
    angles[DOF_NAMES.index(dof)] = angle
    q = model.forward_kinematics(angles, ref["P9"], ref["v7"], ref["v8"]).reshape(-1, 3)
    return {s: q[i] for i, s in enumerate(SLOTS)}


@pytest.mark.parametrize("side", ["right", "left"])
def test_positive_angles_move_the_foot_as_the_table_says(side):
    """+0.2 rad of each DOF from the reference pose: MTP and talocrural dorsiflexion lift the toe
    tip, midtarsal dorsiflexion lifts the MTP joint, abduction moves the fore-foot laterally,
    inversion lowers the lateral side of the rear-foot, and the two long-axis rotations move the
    distal segment's dorsal/anterior face from medial to lateral."""
    model = LegFootModel(scale_subject(80.0, 1.8, 0.26, side))
    lateral = np.array([0.0, -1.0 if side == "right" else 1.0, 0.0])
    ref = model.reference_slots
    moved = {dof: _posed(model, dof, 0.2) for dof in DOF_NAMES}
    assert moved["mtp_flexion"]["P1"][2] > ref["P1"][2] + 0.005
    assert moved["talocrural_flexion"]["P1"][2] > ref["P1"][2] + 0.02
    assert moved["midtarsal_flexion"]["P3"][2] > ref["P3"][2] + 0.005
    assert (moved["midtarsal_abduction"]["P3"] - ref["P3"]) @ lateral > 0.005
    v4 = moved["talocalcaneal_inversion"]["v4"]  # v4 points laterally in the reference pose
    assert v4 @ lateral > 0.9 and v4[2] < -0.05
    assert (moved["midfoot_rotation"]["v10"] - ref["v10"]) @ lateral > 0.05
    assert (moved["leg_rotation"]["v12"] - ref["v12"]) @ lateral > 0.05


def test_table_names_and_moment_rule():
    """The table lists the seven DOF in the order of every array, and each moment's positive
    sense is the opposite of its angle's (Winter)."""
    assert tuple(c.name for c in DOF_CONVENTIONS) == DOF_NAMES
    text = conventions_markdown()
    for name in DOF_NAMES:
        assert f"`{name}`" in text
    opposite = {"dorsiflexion": "plantarflexion", "abduction": "adduction", "inversion": "eversion"}
    for c in DOF_CONVENTIONS:
        for a, m in opposite.items():
            if c.positive_angle.startswith(a):
                assert c.positive_moment == m
        if "medial -> lateral" in c.positive_angle:
            assert c.positive_moment == "lateral -> medial"
