"""Which joint angles the markers measure: one rule for every path (``pipeline.process_trial``).

A joint angle is the rotation between two bodies, each carried by a table 5.2 marker frame
(``calibration.BODY_FRAME``). It is **not measured** when:

- ``one_marker_frame``: both bodies are carried by the same marker frame (no toe marker: the
  toes are carried by the mid/fore-foot's frame), so the angle is held at its reference value;
- ``rigid_by_construction``: every protocol marker of both frames is made (by the marker map:
  a label, a combination of labels, a static-cluster marker) from the same three lab markers or
  fewer. Three points define one rigid body, so the two frames turn together; what the angle
  still shows is the skin and noise deformation of that triangle, not the joint (rehazenter's
  M5/M6, constructed on the heel-to-metatarsal-head lines, span 0.18° of "midtarsal abduction");
- ``range_below_floor``: the angle spans less than :data:`MIN_ANGLE_RANGE_DEG` over the trial's
  frames: no motion that can be told from marker noise.

A joint that is not measured is not drawn, not scored against a normative band and not pooled
into one; ``summary.json`` ``measured.not_measured`` lists it with the code and the reason.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import NDArray

from .conventions import DOF_NAMES
from .guards import InputWarning
from .protocol import MarkerSource

Array = NDArray[np.float64]

MIN_ANGLE_RANGE_DEG: Final[float] = 1.0
"""Least range (max - min over the trial's frames, deg) of a measured joint angle. The joints
of walking move several degrees (the smallest range on the shared chiba trials: 4.0°, mid-foot
rotation; docs/normative.md); a joint whose markers cannot move it shows the noise of its
marker triangle, a fraction of a degree (rehazenter's constructed midtarsal abduction:
0.16-0.18°; opensim's one-cluster leg rotation: 0.03-0.05°)."""

DOF_BODIES: Final[dict[str, tuple[str, str]]] = {
    "mtp_flexion": ("midfoot_a", "toes"),
    "midtarsal_flexion": ("rearfoot", "midfoot_b"),
    "midtarsal_abduction": ("rearfoot", "midfoot_b"),
    "midfoot_rotation": ("midfoot_b", "midfoot_a"),
    "talocrural_flexion": ("leg_b", "rearfoot"),
    "talocalcaneal_inversion": ("leg_b", "rearfoot"),
    "leg_rotation": ("leg_a", "leg_b"),
}
"""The two bodies whose vectors each driver angle compares (``drivers.raw_driver_angles``; the
talus is a massless link whose axes are the leg's v6 and the rear-foot's v5)."""

FRAME_MARKERS: Final[dict[str, tuple[str, ...]]] = {
    "leg": ("M7", "M8", "M12", "M13"),
    "leg_malleoli": ("M7", "M8", "M12", "M13"),
    "rearfoot": ("M5", "M6", "M9"),
    "midfoot_1": ("M3", "M4", "M5", "M6"),
    "midfoot_2": ("M3", "M4", "M5", "M6"),
    "toes": ("M2", "M3", "M4"),
}
"""The protocol markers each table 5.2 frame is built from (``protocol.segment_frames``; the
toes' frame takes M1 where the map has no M2)."""

ONE_MARKER_FRAME = "one_marker_frame"
RIGID_BY_CONSTRUCTION = "rigid_by_construction"
RANGE_BELOW_FLOOR = "range_below_floor"
NOT_MEASURED_CODES: Final[dict[str, str]] = {
    ONE_MARKER_FRAME: "both bodies of the joint are carried by one marker frame: the angle is held at its "
                      "reference value",
    RIGID_BY_CONSTRUCTION: "the marker map builds both segments' frames from the same three lab markers (or "
                           "fewer): the markers make the two segments one rigid body",
    RANGE_BELOW_FLOOR: f"the angle spans less than {MIN_ANGLE_RANGE_DEG:g}° over the trial: no motion to tell from "
                       f"marker noise",
}
"""Why a joint is not measured (``NotMeasured.code``)."""

JOINT_NOT_MEASURED = "joint_not_measured"
"""The warning code of a joint left out by its range (the marker set could measure it)."""


@dataclass(frozen=True)
class NotMeasured:
    """Why one joint angle is not measured: ``code`` (:data:`NOT_MEASURED_CODES`) and a
    sentence naming the frames, markers or range."""

    code: str
    reason: str

    def to_dict(self) -> dict[str, str]:
        return {"code": self.code, "reason": self.reason}


def marker_labels(source: MarkerSource) -> frozenset[str]:
    """The lab labels a protocol marker is made from (a combination's labels of non-zero weight,
    a static-cluster marker's cluster labels)."""
    if source.kind == "combination":
        return frozenset(lab for lab, w in zip(source.labels, source.weights) if w != 0.0)
    if source.kind in ("label", "static_cluster"):
        return frozenset(source.labels)
    return frozenset()


def frame_labels(side_map: Mapping[str, MarkerSource]) -> dict[str, frozenset[str]]:
    """Per table 5.2 frame, the lab labels its protocol markers are made from (frames whose
    markers the map lacks are absent)."""
    out = {}
    for frame, markers in FRAME_MARKERS.items():
        if frame == "toes" and "M2" not in side_map:
            markers = ("M1", "M3", "M4")
        if all(m in side_map and side_map[m].kind != "none" for m in markers):
            out[frame] = frozenset().union(*(marker_labels(side_map[m]) for m in markers))
    return out


def rigid_joints(side_map: Mapping[str, MarkerSource], body_frame: Mapping[str, str]) -> dict[str, NotMeasured]:
    """The joints the marker map makes rigid (``one_marker_frame``, ``rigid_by_construction``),
    by DOF name. ``side_map``: one side of a ``MarkerMap``; ``body_frame``: body -> marker frame
    (``Calibration.body_frame``)."""
    labels = frame_labels(side_map)
    out: dict[str, NotMeasured] = {}
    for dof in DOF_NAMES:
        a, b = (body_frame[x] for x in DOF_BODIES[dof])
        if a == b:
            out[dof] = NotMeasured(ONE_MARKER_FRAME, f"the {DOF_BODIES[dof][0]} and {DOF_BODIES[dof][1]} bodies are "
                                                     f"both carried by the {a} marker frame (no marker of their "
                                                     f"own): held at its reference value")
            continue
        if a not in labels or b not in labels:
            continue
        union = labels[a] | labels[b]
        if len(union) <= 3:
            out[dof] = NotMeasured(RIGID_BY_CONSTRUCTION,
                                   f"the marker map builds the {a} frame ({', '.join(FRAME_MARKERS[a])}) and the "
                                   f"{b} frame ({', '.join(FRAME_MARKERS[b])}) from the same lab markers "
                                   f"({', '.join(sorted(union))}): one rigid body, the markers cannot move this "
                                   f"joint")
    return out


def angle_ranges_deg(angles_rad: Array) -> Array:
    """(7,) range (max - min, deg) of each joint angle over the frames where it is known
    (NaN for an angle no frame has)."""
    a = np.degrees(np.asarray(angles_rad, dtype=float))
    out = np.full(a.shape[1], np.nan)
    for j in range(a.shape[1]):
        col = a[np.isfinite(a[:, j]), j]
        if col.size:
            out[j] = float(col.max() - col.min())
    return out


def not_measured_joints(side_map: Mapping[str, MarkerSource], body_frame: Mapping[str, str], angles_rad: Array, *,
                        min_range_deg: float = MIN_ANGLE_RANGE_DEG) -> dict[str, NotMeasured]:
    """Every joint that is not measured, by DOF name in ``DOF_NAMES`` order: those the marker map
    makes rigid (:func:`rigid_joints`), then those whose angle (``angles_rad`` (frames, 7), the
    reported angles) spans less than ``min_range_deg`` over the trial."""
    out = rigid_joints(side_map, body_frame)
    ranges = angle_ranges_deg(angles_rad)
    for j, dof in enumerate(DOF_NAMES):
        if dof not in out and np.isfinite(ranges[j]) and ranges[j] < min_range_deg:
            out[dof] = NotMeasured(RANGE_BELOW_FLOOR, f"its angle spans {ranges[j]:.3g}° over the trial, less than "
                                                      f"the {min_range_deg:g}° a measured joint moves")
    return {d: out[d] for d in DOF_NAMES if d in out}


def not_measured_warnings(not_measured: Mapping[str, NotMeasured], side: str, source: str) -> list[InputWarning]:
    """A ``joint_not_measured`` warning per joint left out by its range (the map could measure
    it, the trial did not move it); the map's rigid joints are the marker set's design and are
    only listed (summary.json ``measured.not_measured``)."""
    return [InputWarning(JOINT_NOT_MEASURED, f"{source}: {side} {dof} not measured: {nm.reason}; it is not drawn "
                                             f"or scored")
            for dof, nm in not_measured.items() if nm.code == RANGE_BELOW_FLOOR]
