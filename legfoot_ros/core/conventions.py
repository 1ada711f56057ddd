"""The one table of names and sign conventions (thesis chapter VI, MODEL-NOTES item 5).

Every joint coordinate of the model is a rotation of a distal body relative to a proximal
body about one joint axis, measured from the reference pose of the scaled model (all
segment frames aligned with the foot frame: x forward along the medial foot line, z up,
y completing a right-handed frame; a left foot is the mirror image).

Angles: dorsiflexion +, abduction +, inversion +, rotation about the long axis + when the
distal segment's anterior/dorsal face moves from medial to lateral.
Moments (Winter): the net moment that the proximal segment (muscles, ligaments) exerts on the
distal segment, positive when it acts against the positive angle: plantarflexion moment +,
adduction moment +, eversion moment +, axial-rotation moment lateral->medial +.

``axis_sign`` maps a right-handed rotation about the model's joint axis vector (right foot)
onto the anatomical positive direction; for a left foot the mirrored axis flips the sense once
more (``side_sign``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final


@dataclass(frozen=True)
class JointConvention:
    """How one degree of freedom is named, measured and signed."""

    name: str
    joint: str
    proximal: str
    distal: str
    axis: str
    positive_angle: str
    positive_moment: str
    axis_sign: int


DOF_CONVENTIONS: Final[tuple[JointConvention, ...]] = (
    JointConvention("mtp_flexion", "mtp", "midfoot_a", "toes",
                    "v1 metatarsophalangeal axis (lateral, slightly backward)",
                    "dorsiflexion (toes up)", "plantarflexion", +1),
    JointConvention("midtarsal_flexion", "midtarsal", "rearfoot", "midfoot",
                    "v4 midtarsal horizontal axis (lateral)",
                    "dorsiflexion (fore-foot up)", "plantarflexion", +1),
    JointConvention("midtarsal_abduction", "midtarsal", "rearfoot", "midfoot",
                    "v3 midtarsal vertical axis (up, normal to the mid/fore-foot long axis)",
                    "abduction (fore-foot toward lateral)", "adduction", -1),
    JointConvention("midfoot_rotation", "midfoot", "midfoot_b", "midfoot_a",
                    "P4->P3 mid/fore-foot long axis (forward)",
                    "dorsum moves medial -> lateral", "lateral -> medial", +1),
    JointConvention("talocrural_flexion", "talocrural", "leg_b", "talus",
                    "v6 talocrural axis (lateral, down, back)",
                    "dorsiflexion", "plantarflexion", +1),
    JointConvention("talocalcaneal_inversion", "talocalcaneal", "talus", "rearfoot",
                    "v5 talocalcaneal axis (forward, medial, up)",
                    "inversion", "eversion", +1),
    JointConvention("leg_rotation", "leg", "leg_a", "leg_b",
                    "P9->P8 leg long axis (down)",
                    "anterior face of the distal leg moves medial -> lateral",
                    "lateral -> medial", +1),
)

DOF_NAMES: Final[tuple[str, ...]] = tuple(c.name for c in DOF_CONVENTIONS)
"""The seven joint degrees of freedom, in the order used in every array and message."""

REACTION_JOINTS: Final[tuple[str, ...]] = ("mtp", "midtarsal", "talocalcaneal", "talocrural")
"""Joints whose internal reaction force is reported (force of the proximal body on the distal)."""

REACTION_PROXIMAL_FRAME: Final[dict[str, str]] = {
    "mtp": "midfoot_a",
    "midtarsal": "rearfoot",
    "talocalcaneal": "talus",
    "talocrural": "leg_b",
}
"""Frame in which each reaction force is also reported (the proximal body of the joint)."""

QUANTITY_CONVENTIONS: Final[tuple[tuple[str, str, str], ...]] = (
    ("joint angular velocity `<dof>_velocity_deg_s`", "deg/s", "the angle's + direction"),
    ("joint power `<dof>_power_w`, `_w_per_kg`", "W, W/kg",
     "generation: the net joint moment does positive work on the segments (moment and joint rotation in "
     "the same sense; power = -moment x angle rate with the signs above)"),
    ("joint work per stride `positive_j`, `negative_j`", "J, J/kg", "generated (positive), absorbed (negative)"),
    ("`grf_ap_n`, `<joint>_force_ap_n`", "N", "forward, along the walking direction (progression frame)"),
    ("`grf_ml_n`, `<joint>_force_ml_n`", "N", "to the walker's left (vertical x ap), for both legs"),
    ("`grf_vertical_n`, `<joint>_force_vertical_n`", "N", "up (the lab's z)"),
    ("`grf_{x,y,z}_n`, `<joint>_force_{x,y,z}_n`", "N", "the lab's axes (z up)"),
    ("`<joint>_force_proximal_{x,y,z}_n`", "N", "the proximal body's axes (the foot frame in the reference pose)"),
)
"""Signs of the derived quantities (name, unit, + direction): the second table of
``conventions_markdown`` and of docs/conventions.md."""

JOINT_STATE_CONVENTIONS: Final[tuple[tuple[str, str, str], ...]] = (
    ("`position`", "rad", "the angle's + direction (the table above)"),
    ("`velocity`", "rad/s", "the angle's + direction"),
    ("`effort`", "N·m", "the angle's + direction (the ROS convention: the torque that drives `position` up, "
     "= -moment); results.csv's `<dof>_moment_nm` keep the moment's (Winter's) sign"),
)
"""Signs of the fields of every ``sensor_msgs/JointState`` the package publishes or records."""


def joint_effort(moment_nm):
    """JointState ``effort`` (N·m) from Winter's joint moments (the table's "moment +" sense):
    the torque about the joint in the sense of its positive angle, the generalized force of the
    ``position`` coordinate, which is ``-moment`` for every DOF (a plantarflexion moment is a
    negative effort on a dorsiflexion-positive angle). Arrays of any shape, or a float."""
    return -moment_nm


def moment_from_joint_effort(effort_nm):
    """Winter's joint moment (N·m) from a JointState ``effort`` (the inverse of :func:`joint_effort`)."""
    return -effort_nm


SIDES: Final[tuple[str, ...]] = ("right", "left")


def side_sign(side: str) -> int:
    """+1 for a right leg, -1 for a left leg (mirror image: rotations change sense)."""
    if side == "right":
        return 1
    if side == "left":
        return -1
    raise ValueError(f"side: expected 'right' or 'left', got {side!r}")


def conventions_markdown() -> str:
    """The convention table as Markdown (docs/conventions.md prints the same table)."""
    lines = [
        "| DOF | proximal → distal | axis (right foot) | angle + | moment + |",
        "|---|---|---|---|---|",
    ]
    for c in DOF_CONVENTIONS:
        lines.append(
            f"| `{c.name}` | {c.proximal} → {c.distal} | {c.axis} | {c.positive_angle} | {c.positive_moment} |"
        )
    lines += ["", "| quantity | unit | + |", "|---|---|---|"]
    lines += [f"| {name} | {unit} | {plus} |" for name, unit, plus in QUANTITY_CONVENTIONS]
    lines += ["", "| JointState field | unit | + |", "|---|---|---|"]
    lines += [f"| {name} | {unit} | {plus} |" for name, unit, plus in JOINT_STATE_CONVENTIONS]
    return "\n".join(lines)
