"""Plausibility checks of the inputs: wrong side, a moving "static" trial, segment lengths that
do not fit the subject's numbers, and label swaps or jumps inside a rigid segment.

Without them a wrong input gives a confident wrong answer: a right foot processed as a left
one mirrors every joint axis, a walking trial used as the static one makes a walking pose the
model's zero, a height in the wrong unit scales every segment. Each check is a pure function
of the protocol marker trajectories (``positions``: protocol marker -> (frames, 3) lab
positions in m, NaN where occluded, z up; e.g. ``ProtocolMarkers.positions`` right after
``apply_marker_map``, before gap filling and filtering, which would smooth a jump away).

Two kinds of outcome: a refusal (``InputRefusedError`` and its subclasses, the message names
the file, side and markers) when the results would be meaningless, and a flag
(``InputWarning``, a stable ``code`` and a one-line message) when they are doubtful. Every
threshold is a module constant whose docstring says why it has that value; the values were
checked against the real trials of ``../shared/data`` (docs/guards.md lists what they gave).

The rigid-segment rule is a compiled per-frame kernel, ``rigid_frame_departures``, against a
reference shape built once from the subject's calibration pose (``rigid_reference``): it needs
no other frame, so the streaming leg processor and the whole-trial ``rigid_segment_faults`` (a
compiled loop of the same code) apply one rule.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Final, NamedTuple, Union

import numpy as np
from legfoot_ros.core.kernels.compiled import kernel
from numpy.typing import ArrayLike, NDArray

from .calibration import Calibration
from .conventions import side_sign
from .errors import LegfootError
from .protocol import LANDMARKS, PROTOCOL_MARKERS, ProtocolMarkers

Array = NDArray[np.float64]
PositionsLike = Union[Mapping[str, ArrayLike], ProtocolMarkers]
"""Protocol marker -> (frames, 3) positions in m (lab frame, z up, NaN where occluded), or a
``ProtocolMarkers`` (its ``positions`` are used)."""

# --------------------------------------------------------------------------------------------
# results and errors


@dataclass(frozen=True)
class InputWarning:
    """A flagged, non-fatal finding about the inputs."""

    code: str
    """Stable snake_case id (``WARNING_CODES`` lists them)."""
    message: str
    """One line naming the file, marker or side and the numbers."""

    def to_dict(self) -> dict[str, str]:
        return {"code": self.code, "message": self.message}


WARNING_CODES: Final[dict[str, str]] = {
    "foot_length_vs_height": "the foot length the model is scaled with is outside the plausible fraction of the "
                             "height (wrong height or foot length, e.g. a unit error or another subject's numbers)",
    "foot_length_vs_markers": "the given foot length disagrees with the heel-to-toe distance of the markers",
    "leg_length_vs_height": "the knee-to-ankle distance of the markers is outside the plausible fraction of the "
                            "height (wrong height, or knee/ankle markers misplaced)",
    "no_static_trial": "no static trial was given: the joint angles are zero where adjacent segments' marker frames "
                       "align, so they include the subject's standing offsets (e.g. tibial torsion)",
    "side_auto": "--side auto chose the leg (which one and why is in the message)",
    "contact_off_plates": "frames where the foot is on the ground off every plate read: no kinetics there",
    "cop_outside_foot": "frames where this foot's plates have their centre of pressure outside the foot: no kinetics",
    "shared_plate": "frames where both feet stand on one plate: the load cannot be split, no kinetics",
    "plate_force_unknown": "frames where a plate this foot stands on has no known force (a dropout of its signal): "
                           "no kinetics",
    "implausible_input": "frames with a marker or plate value that is infinite or beyond the bounds of a "
                         "measurement (core.screen): removed as a gap, no kinetics",
    "model_not_solved": "frames whose drivers no pose of the model meets (no convergence, a singular "
                        "configuration): no kinetics",
    "rigid_segment_fault": "in some frames a marker leaves its rigid segment (a label swap or a jump): those "
                           "frames' kinematics are wrong",
    "marker_jump": "the markers jumped between two frames further than a walking leg moves (core.jumps: a seam, "
                   "such as a recording looped back to its start): the estimates restart there, the frames after "
                   "it settle without kinetics",
    "event_label_unmapped": "file events whose labels map to neither IC nor TO (nor the map's ignore list): not "
                            "used; name them in the marker map's events: section or with --event-labels",
    "event_unusable": "file events outside the trial's frames, or (with --events detect) with a context that "
                      "names no foot: left out",
    "events_disagree": "file events whose nearest detected event of the same foot and kind (within 0.25 s) is "
                       "more than 50 ms away: the file and the detection disagree on when the foot lands or "
                       "leaves",
    # core.event_checks: events dropped or doubtful, strides excluded from the means and curves
    "event_off_ground": "kinematic gait events where the foot is off the ground (no heel, metatarsal or toe "
                        "marker near its floor and slow within 50 ms; e.g. a false trough in mid-swing): dropped",
    "event_out_of_sequence": "a second IC (TO) of a foot too soon after the first, with no TO (IC) between: the "
                             "less reliable one dropped (equally reliable: both doubtful, their strides excluded)",
    "event_too_close": "a stance or swing far shorter than the trial's stride time allows: the less reliable of "
                       "its two events dropped (equally reliable: both doubtful, their strides excluded)",
    "event_unchecked": "kinematic gait events whose foot has no sole marker tracked around them: kept, their "
                       "strides excluded",
    "stride_event_doubtful": "strides made of a doubtful event: excluded from the means and curves",
    "stride_spans_gap": "strides holding two toe-offs of their foot (an initial contact between was not found): "
                        "excluded from the means and curves",
    "stride_time_implausible": "strides whose time is outside 0.70-1.43 x the trial's own stride time (a missed or "
                               "false event): excluded from the means and curves",
    "stance_implausible": "strides whose stance is outside 40-90 % of the stride: excluded from the means and "
                          "curves",
}
"""Every ``InputWarning.code`` this module emits, with what it means for the user."""


class GuardArgumentError(LegfootError, ValueError):
    """A guard was called with malformed arguments (shapes, rates, heights)."""


class InputRefusedError(LegfootError, ValueError):
    """The input is refused: processing it would give meaningless results (the message names
    the file, marker or side, what was expected and what came)."""


class WrongSideError(InputRefusedError):
    """The markers' medial/lateral geometry contradicts the requested side: the other leg was
    asked for, or the marker map's medial and lateral labels are swapped."""

    def __init__(self, message: str, *, side: str, detected: str | None, pairs: tuple[str, ...],
                 evidence: "SideEvidence") -> None:
        self.side = side
        self.detected = detected
        self.pairs = pairs
        self.evidence = evidence
        super().__init__(message)


class MovingStaticError(InputRefusedError):
    """The "static" trial moves: its mean pose is not a standing pose."""

    def __init__(self, message: str, *, motion: "StaticMotion") -> None:
        self.motion = motion
        super().__init__(message)


# --------------------------------------------------------------------------------------------
# thresholds

SIDE_PAIRS: Final[tuple[tuple[str, str], ...]] = (("M3", "M4"), ("M5", "M6"), ("M7", "M8"), ("M12", "M13"))
"""(medial, lateral) protocol marker pairs (table 5.1): metatarsal heads I/V, navicular/cuboid,
malleoli, tibial head/fibular head."""

FOOT_FLAT_MAX_PITCH_DEG: Final[float] = 45.0
"""The heel -> MTP-centre line gives the forward direction in frames where it is within 45 deg
of horizontal; then its horizontal part is at least 0.7 of the 14-32 cm heel-to-MTP length,
far more than a foot's transverse tilt can turn. Steeper frames (push-off, early swing: the
chiba trials reach 89 deg, heel straight above the MTP) take the direction of the nearest flat
frame; taking every frame's own line, 1-5 % of the chiba frames voted for the wrong side.
``rigid_frame_departures`` judges a frame alone: in a steeper frame it does not judge the
medial/lateral order (20-26 % of chiba's frames, 19 % of OpenSim's, 3-7 % of rehazenter's)."""

MIN_HEEL_TO_MTP_M: Final[float] = 0.05
"""A heel -> MTP-centre line shorter than 5 cm (a real one is 14-32 cm) gives no direction."""

MIN_WALK_TRAVEL_M: Final[float] = 0.5
"""Without heel and metatarsal markers, forward is the ankle centre's net horizontal travel over
the trial when it exceeds 0.5 m (a stride is ~1.3 m); less (standing, a treadmill) gives none."""

PAIR_MIN_OFFSET_M: Final[float] = 0.01
"""A pair votes (and a frame counts as reversed) when the lateral marker is more than 1 cm to one
side of the medial one along the subject's left-right axis. 1 cm is above marker noise and skin
motion and far below the pairs' widths: in the shared trials the median offsets are 4.9-21 cm and
the smallest single-frame offset 2.9 cm (a child's tibial tuberosity/fibular head)."""

STATIC_SPEED_SPAN_S: Final[float] = 0.1
"""Speeds are displacements over 0.1 s spans: 1 mm marker noise then reads as ~0.014 m/s instead
of ~0.14 m/s frame to frame at 100 Hz, while walking (1-4 m/s) is unaffected."""

STATIC_SPEED_PERCENTILE: Final[float] = 90.0
"""Per marker, the 90th percentile of its speeds: a glitch in under a tenth of the frames does not
count, a subject who walks during more than a tenth of the trial does."""

STATIC_MAX_SPEED_M_S: Final[float] = 0.10
"""A standing subject sways at about 1 cm/s; the real static trials give 0.014-0.028 m/s (the
synthetic one 0.020 m/s, its noise), the walking trials 1.2-4.0 m/s (the slowest, rehazenter
C1, 1.25 m/s; its slowest marker 0.75 m/s). 0.10 m/s sits far from both."""

STATIC_MAX_SPREAD_M: Final[float] = 0.025
"""The static trial's mean pose becomes the reference pose (every joint angle zero): a marker
whose position varies by more than 2.5 cm RMS about its mean blurs the joint centres by more than
marker placement does (1-2 cm). Quiet standing keeps leg markers within a few mm (real statics:
1.4-2.0 mm RMS); the walking trials spread 0.27-1.3 m."""

WINTER_FOOT_TO_HEIGHT: Final[float] = 0.152
"""Foot length / body height, Winter (2009) Biomechanics and Motor Control of Human Movement,
4th ed., fig. 4.1 (segment lengths as fractions of height H, after Drillis & Contini 1966)."""

FOOT_TO_HEIGHT_BOUNDS: Final[tuple[float, float]] = (0.12, 0.19)
"""Flag a foot length outside 0.12-0.19 H: Winter's 0.152 H -21/+25 %. Adults' feet are
0.14-0.16 H, children's relatively longer (to ~0.17 H), and the marker estimates (M9 -> M1
+2 cm, or M9 -> MTP / 0.73) differ from each other by up to 10 % (0.97-1.10 in the shared
trials), i.e. up to 0.017 H; the shared trials give 0.133-0.177 H. A height or foot length off
by 10-50 % (depending on where the subject sits in the band; another subject's numbers) and
every unit slip (2.54, 10, 100) is flagged. The core refuses
outside 0.10-0.20 (``anthropometry.FOOT_TO_HEIGHT_RANGE``)."""

WINTER_LEG_TO_HEIGHT: Final[float] = 0.246
"""Leg (knee to ankle) / body height, Winter (2009) fig. 4.1: knee height 0.285 H minus ankle
height 0.039 H (the thesis's table 3.18 takes 0.24 H)."""

LEG_TO_HEIGHT_BOUNDS: Final[tuple[float, float]] = (0.17, 0.30)
"""Flag a marker knee-ankle distance outside 0.17-0.30 H. The protocol's knee markers are the
tibial and fibular heads (M12, M13), 1.5-4 cm below the femoral condyles Winter measures from,
so marker legs run short of 0.246 H: the shared trials give 0.187-0.205 H (tibial
tuberosity/fibular head) and 0.236-0.246 H (OpenSim, femoral epicondyles). 0.17 leaves 9 % below
the shortest, 0.30 is 0.246 H +22 %. With tibial/fibular-head knee markers a height 20 % too
large is flagged, with epicondyle markers (OpenSim) 45 %. Calibration refuses outside
0.15-0.35 H."""

FOOT_GIVEN_TO_MARKERS_BOUNDS: Final[tuple[float, float]] = (0.80, 1.25)
"""Flag a given foot length outside 0.80-1.25 times the markers' estimate: twice the 10 % by
which the two marker estimates can differ; unit slips (factor 10, 2.54) and a foot length of
someone else are caught."""

FOOT_TIP_MARKER_OFFSET_M: Final[float] = 0.02
"""Added to M9 -> M1 for the foot length, as ``calibration.calibrate`` does: the heel and hallux
markers sit about 1 cm inside the foot's ends."""

HEEL_TO_MTP_FRACTION: Final[float] = 0.73
"""Heel -> MTP centre as a fraction of foot length (thesis table 3.10), as in ``calibrate``."""


@dataclass(frozen=True)
class RigidGroup:
    """Markers taken as one rigid segment by ``rigid_segment_faults``, and the tolerance on how
    far a marker may depart from the segment's shape (m)."""

    name: str
    markers: tuple[str, ...]
    tolerance_m: float


RIGID_SEGMENTS: Final[tuple[RigidGroup, ...]] = (
    RigidGroup("leg", ("M7", "M8", "M12", "M13"), 0.025),
    RigidGroup("rearfoot", ("M5", "M6", "M9"), 0.025),
    RigidGroup("forefoot", ("M3", "M4", "M5", "M6"), 0.030),
    RigidGroup("toes", ("M1", "M2", "M3", "M4"), 0.040),
)
"""The rigid groups (``pipeline.RIGID_GROUPS``, gap filling, is made of them), with tolerances from the real trials.
A marker's departure is the larger of (a) the change of its distance to a group partner from
the reference distance and (b) its distance from where the group's other markers (>= 3, rigid
fit of the reference shape) put it. The reference is the subject's calibration pose (a static
trial's mean; chiba has no static trial: the walk's quietest stance frame) or, without one,
the trial's own typical shape (distance medians, typical frame). Largest departures in the
clean shared trials (chiba both legs, rehazenter both legs, OpenSim right), (a) / (b), against
the calibration pose | the trial's shape: leg 1.1 / 2.0 | 1.0 / 1.7 cm (the child at 150 Hz:
soft tissue at the fibular head; OpenSim's leg markers are carried by one cluster: 0); rearfoot
0.8 | 0.7 cm (a); forefoot 1.6 / 1.8 | 1.4 / 2.1 cm (the tarsometatarsal joints are not quite
rigid); toes 2.1 / 2.3 | 1.6 / 1.8 cm (the group spans the MTP joint: the hallux marker M1
rotates with the toes against M3, M4). A quiet stance frame or a static standing pose as the
reference does not make them larger than the tolerances, which stay 2.5, 2.5, 3.0, 4.0 cm:
1.25-3 times the largest. Above them: a label swap inside a segment moves markers by their
spacing (4-35 cm); a 5 cm jump of a leg or fore-foot marker in any axis direction, in any frame
of those trials, departs at least 3.0 cm (M8; leg) and 3.3 cm (M5; fore-foot) from the
calibration pose's shape."""

LOO_MIN_SPREAD_M: Final[float] = 0.01
"""The markers that predict a left-out one must span a plane: their second principal RMS extent
must be at least 1 cm (OpenSim's M2 is M1 itself, so M1, M2, M4 lie on a line and cannot)."""

MIN_REFERENCE_FRAMES: Final[int] = 3
"""Without a reference pose, a rigid group needs at least 3 frames with all its markers to have
a trial median shape."""


# --------------------------------------------------------------------------------------------
# helpers


def _where(source: str) -> str:
    return source if source else "the trial"


def _as_positions(positions: PositionsLike) -> tuple[dict[str, Array], int]:
    """Positions as float (frames, 3) arrays of one common length, and that length."""
    raw = positions.positions if isinstance(positions, ProtocolMarkers) else positions
    out: dict[str, Array] = {}
    n: int | None = None
    for m, p in raw.items():
        a = np.asarray(p, dtype=float)
        if a.ndim == 1 and a.shape == (3,):
            a = a[None, :]
        if a.ndim != 2 or a.shape[1] != 3:
            raise GuardArgumentError(f"positions[{m!r}]: expected (frames, 3) positions in m, got shape {a.shape}")
        if n is None:
            n = a.shape[0]
        elif a.shape[0] != n:
            raise GuardArgumentError(f"positions[{m!r}]: {a.shape[0]} frames, the other markers have {n}")
        out[m] = a
    return out, (n or 0)


def _frame_ranges(frames: NDArray[np.int_], limit: int = 6) -> str:
    """'100-119, 250, 300-302' (0-based frame indices), the first ``limit`` runs."""
    if frames.size == 0:
        return "none"
    breaks = np.flatnonzero(np.diff(frames) > 1)
    starts = np.r_[frames[0], frames[breaks + 1]]
    ends = np.r_[frames[breaks], frames[-1]]
    runs = [f"{a}" if a == b else f"{a}-{b}" for a, b in zip(starts, ends)]
    more = f", ... ({len(runs) - limit} more runs)" if len(runs) > limit else ""
    return ", ".join(runs[:limit]) + more


def _forward(p: dict[str, Array], n: int, exclude: NDArray[np.bool_] | None = None) -> tuple[Array, str]:
    """Unit horizontal forward direction per frame (frames, 3), NaN where unknown, and how it
    was found: the heel -> MTP-centre line where the foot is within ``FOOT_FLAT_MAX_PITCH_DEG``
    of flat, the nearest such frame's line elsewhere; without those markers the ankle's walking
    direction over the trial. ``exclude``: frames whose own line is not to be trusted (faults)."""
    fwd = np.full((n, 3), np.nan)
    if n and all(m in p for m in ("M9", "M3", "M4")):
        f = 0.5 * (p["M3"] + p["M4"]) - p["M9"]
        horizontal = np.hypot(f[:, 0], f[:, 1])
        with np.errstate(invalid="ignore"):
            flat = (horizontal * math.tan(math.radians(FOOT_FLAT_MAX_PITCH_DEG)) >= np.abs(f[:, 2])) \
                & (np.linalg.norm(f, axis=1) >= MIN_HEEL_TO_MTP_M)
        flat &= np.isfinite(horizontal)
        if exclude is not None:
            flat &= ~exclude
        good = np.flatnonzero(flat)
        if good.size:
            unit = np.zeros((good.size, 3))
            unit[:, :2] = f[good, :2] / horizontal[good, None]
            # every frame takes the line of the nearest flat frame (itself when flat)
            idx = np.arange(n)
            pos = np.searchsorted(good, idx)
            lo = np.clip(pos - 1, 0, good.size - 1)
            hi = np.clip(pos, 0, good.size - 1)
            nearest = np.where(np.abs(idx - good[lo]) <= np.abs(good[hi] - idx), lo, hi)
            return unit[nearest], "heel to MTP centre (M9 -> (M3+M4)/2)"
    ankle = None
    if "M7" in p and "M8" in p:
        ankle = 0.5 * (p["M7"] + p["M8"])
    elif "M9" in p:
        ankle = p["M9"]
    if ankle is not None and n:
        ok = np.flatnonzero(np.all(np.isfinite(ankle), axis=1))
        if ok.size >= 2:
            travel = ankle[ok[-1]] - ankle[ok[0]]
            travel[2] = 0.0
            dist = float(np.linalg.norm(travel))
            if dist > MIN_WALK_TRAVEL_M:
                fwd[:] = travel / dist
                return fwd, f"walking direction of the ankle ({dist:.2f} m over the trial)"
    return fwd, "none (no heel and metatarsal markers, and the ankle does not travel)"


def _lateral_offsets(p: dict[str, Array], n: int, exclude: NDArray[np.bool_] | None = None
                     ) -> tuple[dict[str, tuple[str, str, Array]], str]:
    """Per side pair present: (medial, lateral, (lateral - medial) · (up × forward)) per frame,
    m: negative for a right leg (the subject's left is +), positive for a left leg."""
    fwd, how = _forward(p, n, exclude)
    left = np.stack([-fwd[:, 1], fwd[:, 0], np.zeros(n)], axis=1)  # z × forward
    out: dict[str, tuple[str, str, Array]] = {}
    for med, lat in SIDE_PAIRS:
        if med in p and lat in p:
            out[f"{med}/{lat}"] = (med, lat, np.einsum("ni,ni->n", p[lat] - p[med], left))
    return out, how


# --------------------------------------------------------------------------------------------
# 1. side


@dataclass(frozen=True)
class PairVote:
    """What one medial/lateral pair says about the side."""

    medial: str
    lateral: str
    side: str | None
    """'right', 'left', or None when the median offset is within ``PAIR_MIN_OFFSET_M``."""
    median_offset_m: float
    """Median over frames of (lateral - medial) · (up × forward), m: negative for a right leg."""
    agreement: float
    """Fraction of the frames whose offset has the sign of the median."""
    frames: int

    @property
    def name(self) -> str:
        return f"{self.medial}/{self.lateral}"

    def describe(self) -> str:
        return f"{self.name} {100 * self.median_offset_m:+.1f} cm"


@dataclass(frozen=True)
class SideEvidence:
    """Which leg the markers' geometry says they are on."""

    side: str | None
    """'right', 'left', or None when undecidable (no pair votes, or as many say each side)."""
    votes: dict[str, PairVote] = field(default_factory=dict)
    """Pair name ('M7/M8') -> its vote, for every pair present."""
    agreement: float = float("nan")
    """Fraction of the frames whose majority over pairs says ``side`` (NaN when undecidable)."""
    forward: str = ""
    """How the forward direction was found."""
    source: str = ""

    def pairs_for(self, side: str) -> list[str]:
        return [k for k, v in self.votes.items() if v.side == side]

    def pairs_against(self, side: str) -> list[str]:
        return [k for k, v in self.votes.items() if v.side is not None and v.side != side]

    def to_dict(self) -> dict[str, Any]:
        return {"side": self.side, "agreement": self.agreement, "forward": self.forward,
                "votes": {k: {"side": v.side, "median_offset_m": v.median_offset_m, "agreement": v.agreement,
                              "frames": v.frames} for k, v in self.votes.items()}}


def detect_side(positions: PositionsLike, *, source: str = "") -> SideEvidence:
    """The leg the markers are on, from geometry alone.

    Forward is the horizontal heel -> MTP-centre direction (see ``_forward``), up is +z, the
    subject's left is up × forward. For a right leg every lateral marker lies to the right of
    its medial partner, (lateral - medial) · left < 0; for a left leg > 0. Each pair present
    votes by the sign of its median over frames (no vote within ``PAIR_MIN_OFFSET_M``); the
    majority of the pairs decides, a tie or no vote gives ``side=None``."""
    p, n = _as_positions(positions)
    offsets, how = _lateral_offsets(p, n)
    votes: dict[str, PairVote] = {}
    frame_sum = np.zeros(n)
    for name, (med, lat, d) in offsets.items():
        ok = np.isfinite(d)
        if not ok.any():
            continue
        median = float(np.median(d[ok]))
        side = "right" if median < -PAIR_MIN_OFFSET_M else "left" if median > PAIR_MIN_OFFSET_M else None
        agreement = float(np.mean(np.sign(d[ok]) == np.sign(median)))
        votes[name] = PairVote(med, lat, side, median, agreement, int(ok.sum()))
        frame_sum[ok] += np.sign(d[ok])
    n_right = sum(v.side == "right" for v in votes.values())
    n_left = sum(v.side == "left" for v in votes.values())
    side = "right" if n_right > n_left else "left" if n_left > n_right else None
    agreement = float("nan")
    if side is not None:
        counted = np.zeros(n, dtype=bool)
        for name in votes:
            counted |= np.isfinite(offsets[name][2])
        expected = -1.0 if side == "right" else 1.0
        agreement = float(np.mean(np.sign(frame_sum[counted]) == expected)) if counted.any() else float("nan")
    return SideEvidence(side, votes, agreement, how, source)


def _landmark(m: str) -> str:
    return LANDMARKS.get(m, m)


def check_side(positions: PositionsLike, side: str, *, source: str = "") -> SideEvidence:
    """``detect_side``, refusing markers that contradict ``side``.

    Raises ``WrongSideError`` when every voting pair says the other side (the other leg, or
    a map with all medial and lateral labels swapped), or when some pairs say the other side
    while the rest agree (those pairs' medial and lateral labels are swapped: named), or as
    many pairs say each side. Returns the evidence otherwise; an undecidable ``side=None``
    with no pair against (no pairs, no forward direction) passes: nothing contradicts it."""
    try:
        side_sign(side)
    except ValueError as exc:
        raise GuardArgumentError(str(exc)) from None
    ev = detect_side(positions, source=source)
    against = ev.pairs_against(side)
    if not against:
        return ev
    other = "left" if side == "right" else "right"
    agreeing = ev.pairs_for(side)
    where = _where(source)
    expect = "negative: each lateral marker to the right of its medial one" if side == "right" else \
        "positive: each lateral marker to the left of its medial one"
    offsets = ", ".join(ev.votes[k].describe() for k in against)
    if not agreeing:
        msg = (f"{where}: the {side} leg was asked for, but the markers are on a {other} leg: the lateral-minus-"
               f"medial offsets towards the subject's left are {offsets} (a {side} leg has them {expect}). "
               f"Give the other side, or fix the marker map if its medial and lateral labels are all swapped")
    else:
        swaps = "; ".join(f"{ev.votes[k].lateral} ({_landmark(ev.votes[k].lateral)}) lies "
                          f"{100 * abs(ev.votes[k].median_offset_m):.1f} cm medial of {ev.votes[k].medial} "
                          f"({_landmark(ev.votes[k].medial)})" for k in against)
        if len(agreeing) > len(against):
            msg = (f"{where}: {side} leg: the medial and lateral labels of {', '.join(against)} are swapped: {swaps}, "
                   f"while {', '.join(agreeing)} say {side} leg ({', '.join(ev.votes[k].describe() for k in agreeing)}); "
                   f"fix the marker map's labels of {', '.join(against)}")
        else:
            msg = (f"{where}: {side} leg: contradictory medial/lateral markers: {', '.join(against)} say {other} leg "
                   f"({swaps}), {', '.join(agreeing)} say {side}; check the side and the marker map's medial and "
                   f"lateral labels")
    raise WrongSideError(msg, side=side, detected=ev.side, pairs=tuple(against), evidence=ev)


# --------------------------------------------------------------------------------------------
# 2. static trial


@dataclass(frozen=True)
class StaticMotion:
    """How much a trial moves: the fastest marker's speed (``STATIC_SPEED_PERCENTILE`` of its
    speeds over ``STATIC_SPEED_SPAN_S`` spans, m/s; NaN when the trial is shorter than a span)
    and the largest RMS distance of a marker from its mean position (m)."""

    speed_m_s: float
    speed_marker: str
    spread_m: float
    spread_marker: str
    frames: int


def static_motion(positions: PositionsLike, rate_hz: float) -> StaticMotion:
    """The motion numbers ``check_static`` judges (see ``StaticMotion``)."""
    if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
        raise GuardArgumentError(f"rate_hz: expected a finite positive marker rate in Hz, got {rate_hz!r}")
    p, n = _as_positions(positions)
    span = max(1, int(round(STATIC_SPEED_SPAN_S * rate_hz)))
    speed, speed_marker, spread, spread_marker = float("nan"), "", 0.0, ""
    for m, a in p.items():
        if n > span:
            v = np.linalg.norm(a[span:] - a[:-span], axis=1) * (rate_hz / span)
            v = v[np.isfinite(v)]
            if v.size:
                s = float(np.percentile(v, STATIC_SPEED_PERCENTILE))
                if not s <= speed:  # also replaces NaN
                    speed, speed_marker = s, m
        ok = a[np.all(np.isfinite(a), axis=1)]
        if len(ok) > 1:
            rms = float(np.sqrt(np.sum(np.var(ok, axis=0))))
            if rms > spread:
                spread, spread_marker = rms, m
    return StaticMotion(speed, speed_marker, spread, spread_marker, n)


def check_static(positions: PositionsLike, rate_hz: float, *, source: str = "") -> None:
    """Refuse a "static" trial that moves (``MovingStaticError``): a marker faster than
    ``STATIC_MAX_SPEED_M_S`` or spread more than ``STATIC_MAX_SPREAD_M`` RMS about its mean. A
    one-frame static trial has no speed and no spread and passes."""
    sm = static_motion(positions, rate_hz)
    fast = math.isfinite(sm.speed_m_s) and sm.speed_m_s > STATIC_MAX_SPEED_M_S
    wide = sm.spread_m > STATIC_MAX_SPREAD_M
    if not (fast or wide):
        return
    parts = []
    if fast:
        parts.append(f"marker {sm.speed_marker} moves at {sm.speed_m_s:.2f} m/s ({STATIC_SPEED_PERCENTILE:g}th "
                     f"percentile over {STATIC_SPEED_SPAN_S:g} s spans; standing still stays under "
                     f"{STATIC_MAX_SPEED_M_S:g} m/s)")
    if wide:
        parts.append(f"marker {sm.spread_marker} spreads {100 * sm.spread_m:.1f} cm RMS about its mean position "
                     f"(at most {100 * STATIC_MAX_SPREAD_M:g} cm)")
    raise MovingStaticError(f"{_where(source)}: not a static trial: {' and '.join(parts)} over {sm.frames} frames at "
                            f"{rate_hz:g} Hz; its mean pose cannot be the reference pose. Was a walking trial "
                            f"given as the static trial?", motion=sm)


# --------------------------------------------------------------------------------------------
# 3. segment lengths


@dataclass(frozen=True)
class SegmentLengths:
    """Foot and leg lengths from the markers (m; None when their markers are missing)."""

    foot_length_m: float | None
    foot_from: str
    leg_length_m: float | None


def _median_distance(a: Array, b: Array) -> float | None:
    d = np.linalg.norm(a - b, axis=-1)
    d = d[np.isfinite(d)]
    return float(np.median(d)) if d.size else None


def segment_lengths(positions: PositionsLike | Calibration) -> SegmentLengths:
    """Foot length M9 -> M1 + ``FOOT_TIP_MARKER_OFFSET_M`` (else M9 -> MTP centre /
    ``HEEL_TO_MTP_FRACTION``) and leg length knee centre (M12+M13)/2 -> ankle centre (M7+M8)/2,
    medians over frames of 3-D distances; from a ``Calibration``: its P6 -> P3 / 0.73 (or the
    foot length it measured) and P9 -> P8."""
    if isinstance(positions, Calibration):
        pts = positions.anthropometry.points
        leg_m = float(np.linalg.norm(pts["P9"] - pts["P8"]))
        measured = [s for s in positions.measured if s.startswith("foot length")]
        if measured:
            return SegmentLengths(positions.anthropometry.subject.foot_length_m, measured[0], leg_m)
        foot_m = float(np.linalg.norm(pts["P3"] - pts["P6"])) / HEEL_TO_MTP_FRACTION
        return SegmentLengths(foot_m, f"calcaneus P6 to MTP centre P3 / {HEEL_TO_MTP_FRACTION}", leg_m)
    p, _ = _as_positions(positions)
    foot, how = None, "no heel and toe markers"
    if "M9" in p and "M1" in p:
        d = _median_distance(p["M1"], p["M9"])
        if d is not None:
            foot, how = d + FOOT_TIP_MARKER_OFFSET_M, f"M9 -> M1 + {100 * FOOT_TIP_MARKER_OFFSET_M:g} cm"
    if foot is None and all(m in p for m in ("M9", "M3", "M4")):
        d = _median_distance(0.5 * (p["M3"] + p["M4"]), p["M9"])
        if d is not None:
            foot, how = d / HEEL_TO_MTP_FRACTION, f"M9 -> MTP centre / {HEEL_TO_MTP_FRACTION}"
    leg = None
    if all(m in p for m in ("M7", "M8", "M12", "M13")):
        leg = _median_distance(0.5 * (p["M12"] + p["M13"]), 0.5 * (p["M7"] + p["M8"]))
    return SegmentLengths(foot, how, leg)


def check_segment_lengths(positions: PositionsLike | Calibration, *, height_m: float,
                          foot_length_m: float | None = None, source: str = "") -> list[InputWarning]:
    """Flags (never refuses) segment lengths that do not fit the subject's numbers.

    ``foot_length_m``: the foot length the model will be scaled with when one is given (the
    ``--foot-length`` argument; None: measured from the markers, as ``calibrate`` does). Codes:
    ``foot_length_vs_markers`` (given / markers outside ``FOOT_GIVEN_TO_MARKERS_BOUNDS``),
    ``foot_length_vs_height`` (the foot used / height outside ``FOOT_TO_HEIGHT_BOUNDS``),
    ``leg_length_vs_height`` (marker leg / height outside ``LEG_TO_HEIGHT_BOUNDS``)."""
    if not (isinstance(height_m, (int, float)) and math.isfinite(height_m) and height_m > 0):
        raise GuardArgumentError(f"height_m: expected a finite positive height in m, got {height_m!r}")
    if foot_length_m is not None and not (math.isfinite(foot_length_m) and foot_length_m > 0):
        raise GuardArgumentError(f"foot_length_m: expected a finite positive length in m or None, got {foot_length_m!r}")
    if isinstance(positions, Calibration) and foot_length_m is None and \
            not any(s.startswith("foot length") for s in positions.measured):
        foot_length_m = positions.anthropometry.subject.foot_length_m  # the calibration was given it
    lengths = segment_lengths(positions)
    where = _where(source)
    out: list[InputWarning] = []
    h = float(height_m)
    markers_foot = lengths.foot_length_m
    if foot_length_m is not None and markers_foot is not None:
        r = foot_length_m / markers_foot
        lo, hi = FOOT_GIVEN_TO_MARKERS_BOUNDS
        if not lo <= r <= hi:
            out.append(InputWarning("foot_length_vs_markers",
                                    f"{where}: the given foot length {foot_length_m:.3f} m is {r:.2f} times the "
                                    f"markers' {markers_foot:.3f} m ({lengths.foot_from}); expected {lo:g}-{hi:g} "
                                    f"times: check --foot-length (unit, subject)"))
    used = foot_length_m if foot_length_m is not None else markers_foot
    if used is not None:
        r = used / h
        lo, hi = FOOT_TO_HEIGHT_BOUNDS
        if not lo <= r <= hi:
            what = "given foot length" if foot_length_m is not None else f"foot length {lengths.foot_from}"
            out.append(InputWarning("foot_length_vs_height",
                                    f"{where}: {what} {used:.3f} m is {r:.3f} of the height {h:.3f} m; expected "
                                    f"{lo:g}-{hi:g} (Winter: {WINTER_FOOT_TO_HEIGHT:g}): check the height and foot "
                                    f"length (unit, subject)"))
    if lengths.leg_length_m is not None:
        r = lengths.leg_length_m / h
        lo, hi = LEG_TO_HEIGHT_BOUNDS
        if not lo <= r <= hi:
            out.append(InputWarning("leg_length_vs_height",
                                    f"{where}: knee-ankle distance (M12+M13)/2 -> (M7+M8)/2 {lengths.leg_length_m:.3f} m "
                                    f"is {r:.3f} of the height {h:.3f} m; expected {lo:g}-{hi:g} (Winter: "
                                    f"{WINTER_LEG_TO_HEIGHT:g}): check the height (unit, subject) and the knee and "
                                    f"ankle markers"))
    return out


# --------------------------------------------------------------------------------------------
# 4. rigid segments
#
# One rule for every path: ``rigid_frame_departures`` judges one frame (13 protocol markers)
# against a ``RigidReference`` built once from a reference pose; ``rigid_segment_faults`` is a
# compiled loop of the same per-frame code over a trial; the streaming leg processor can call
# the kernel frame by frame (the future is not needed).

_M3, _M4, _M9 = PROTOCOL_MARKERS.index("M3"), PROTOCOL_MARKERS.index("M4"), PROTOCOL_MARKERS.index("M9")
_N_MARKERS = len(PROTOCOL_MARKERS)
_MAX_GROUP = max(len(g.markers) for g in RIGID_SEGMENTS)
_TAN_FLAT = math.tan(math.radians(FOOT_FLAT_MAX_PITCH_DEG))
_WORK = 15  # scratch floats of ``_frame``


class RigidReference(NamedTuple):
    """The reference shape of the rigid segments, built once (``rigid_reference``) and passed
    to the compiled kernel ``rigid_frame_departures``: plain numpy arrays, G groups (those of
    ``RIGID_SEGMENTS`` with at least two markers in the reference) of up to four slots each,
    P medial/lateral pairs. Marker indices are positions in ``PROTOCOL_MARKERS`` (M1 = 0)."""

    groups: NDArray[np.int64]
    """(G,) index of each group in ``RIGID_SEGMENTS``."""
    markers: NDArray[np.int64]
    """(G, 4) the group's markers (-1 in unused slots)."""
    counts: NDArray[np.int64]
    """(G,) markers per group (2-4)."""
    positions: Array
    """(G, 4, 3) reference positions, m (NaN in unused slots)."""
    distances: Array
    """(G, 4, 4) reference distance of each pair of slots, m (NaN on the diagonal and unused)."""
    tolerances: Array
    """(G,) how far a marker may depart from its group's shape, m (``RigidGroup.tolerance_m``)."""
    loo: NDArray[np.bool_]
    """(G, 4) whether the slot's group partners (>= 3) span a plane (``LOO_MIN_SPREAD_M``) in
    the reference, so that they can put it by a rigid fit."""
    pairs: NDArray[np.int64]
    """(P, 2) medial and lateral marker of each pair of ``SIDE_PAIRS`` in the reference."""
    pair_signs: Array
    """(P,) the sign (lateral - medial) · (up × forward) must have: -1 right leg, +1 left, 0 for
    a pair that is not checked."""

    def marker_names(self, g: int) -> list[str]:
        return [PROTOCOL_MARKERS[int(i)] for i in self.markers[g, :int(self.counts[g])]]


def _pair_sign(side: str) -> float:
    """The sign of (lateral - medial) · (up × forward) on ``side``: -1 right, +1 left."""
    try:
        return -float(side_sign(side))
    except ValueError as exc:
        raise GuardArgumentError(str(exc)) from None


def _build_reference(shapes: list[tuple[int, list[int], Array, Array]],
                     pairs: list[tuple[int, int, float]]) -> RigidReference:
    """``shapes``: (group index, marker indices, positions (k, 3), distances (k, k)) per group;
    ``pairs``: (medial, lateral, expected sign)."""
    g_n = len(shapes)
    markers = np.full((g_n, _MAX_GROUP), -1, dtype=np.int64)
    counts = np.zeros(g_n, dtype=np.int64)
    positions = np.full((g_n, _MAX_GROUP, 3), np.nan)
    distances = np.full((g_n, _MAX_GROUP, _MAX_GROUP), np.nan)
    tolerances = np.zeros(g_n)
    loo = np.zeros((g_n, _MAX_GROUP), dtype=np.bool_)
    groups = np.zeros(g_n, dtype=np.int64)
    for g, (gi, idx, pos, dist) in enumerate(shapes):
        k = len(idx)
        groups[g], counts[g], tolerances[g] = gi, k, RIGID_SEGMENTS[gi].tolerance_m
        markers[g, :k] = idx
        positions[g, :k] = pos
        distances[g, :k, :k] = dist
        np.fill_diagonal(distances[g], np.nan)
        if k >= 4:
            for j in range(k):
                others = pos[[i for i in range(k) if i != j]]
                sv = np.linalg.svd(others - others.mean(axis=0), compute_uv=False)
                loo[g, j] = sv[1] / math.sqrt(len(others)) >= LOO_MIN_SPREAD_M
    pr = np.array([(a, b) for a, b, _ in pairs], dtype=np.int64).reshape(-1, 2)
    signs = np.array([s for _, _, s in pairs], dtype=float)
    return RigidReference(groups, markers, counts, positions, distances, tolerances, loo, pr, signs)


def rigid_reference(pose: Mapping[str, ArrayLike] | Calibration, side: str) -> RigidReference:
    """The reference shape of each rigid segment from one reference pose.

    ``pose``: protocol marker -> (3,) position, m, lab frame: the subject's calibration pose
    (``Calibration.reference_markers_m``: a static trial's mean, or the quietest stance frame
    of a walk; a ``Calibration`` is taken for its pose). Markers missing from it (absent or not
    finite) are left out of the groups; a group keeps the markers it has if they are at least
    two. ``side`` gives the sign every medial/lateral pair of ``SIDE_PAIRS`` present must
    have."""
    sign = _pair_sign(side)
    if isinstance(pose, Calibration):
        pose = pose.reference_markers_m
    have: dict[str, Array] = {}
    for m, v in pose.items():
        if m not in PROTOCOL_MARKERS:
            raise GuardArgumentError(f"reference pose: {m!r} is not a protocol marker (M1..M13)")
        a = np.asarray(v, dtype=float).reshape(-1)
        if a.shape != (3,):
            raise GuardArgumentError(f"reference pose[{m!r}]: expected a (3,) position in m, got shape "
                                     f"{np.shape(v)}")
        if np.all(np.isfinite(a)):
            have[m] = a
    shapes = []
    for gi, group in enumerate(RIGID_SEGMENTS):
        ms = [m for m in group.markers if m in have]
        if len(ms) < 2:
            continue
        pos = np.stack([have[m] for m in ms])
        shapes.append((gi, [PROTOCOL_MARKERS.index(m) for m in ms], pos,
                       np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=2)))
    pairs = [(PROTOCOL_MARKERS.index(a), PROTOCOL_MARKERS.index(b), sign) for a, b in SIDE_PAIRS
             if a in have and b in have]
    return _build_reference(shapes, pairs)


def _trial_reference(p: dict[str, Array], n: int, side: str | None) -> RigidReference:
    """A trial's own reference: per group, the trial medians of its distances and the positions
    of its typical frame (the complete frame whose distances are nearest the medians); the
    pairs' signs from ``side``, else from each pair's trial-long median order (a pair whose
    median is within ``PAIR_MIN_OFFSET_M`` is not checked). A group needs
    ``MIN_REFERENCE_FRAMES`` complete frames."""
    shapes = []
    for gi, group in enumerate(RIGID_SEGMENTS):
        ms = [m for m in group.markers if m in p]
        if len(ms) < 2:
            continue
        x = np.stack([p[m] for m in ms], axis=1)  # (n, k, 3)
        complete = np.all(np.isfinite(x).reshape(n, 3 * len(ms)), axis=1)
        if complete.sum() < MIN_REFERENCE_FRAMES:
            continue
        dist = np.linalg.norm(x[:, :, None, :] - x[:, None, :, :], axis=3)  # (n, k, k)
        median = np.median(dist[complete], axis=0)
        typical = np.flatnonzero(complete)[np.argmin(np.abs(dist[complete] - median).sum(axis=(1, 2)))]
        shapes.append((gi, [PROTOCOL_MARKERS.index(m) for m in ms], x[typical], median))
    if side is not None:
        sign = _pair_sign(side)
        pairs = [(PROTOCOL_MARKERS.index(a), PROTOCOL_MARKERS.index(b), sign) for a, b in SIDE_PAIRS
                 if a in p and b in p]
    else:
        pairs = []
        offsets, _ = _lateral_offsets(p, n)
        for med, lat, d in offsets.values():
            ok = np.isfinite(d)
            median_offset = float(np.median(d[ok])) if ok.any() else 0.0
            s = math.copysign(1.0, median_offset) if abs(median_offset) > PAIR_MIN_OFFSET_M else 0.0
            pairs.append((PROTOCOL_MARKERS.index(med), PROTOCOL_MARKERS.index(lat), s))
    return _build_reference(shapes, pairs)


@kernel
def _jacobi_rotation(app, aqq, apq):
    """(c, s, t) of the Jacobi rotation that zeroes a_pq of a symmetric matrix."""
    theta = (aqq - app) / (2.0 * apq)
    t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
    if theta < 0.0:
        t = -t
    c = 1.0 / math.sqrt(t * t + 1.0)
    return c, t * c, t


@kernel
def _sym3_eigen(a00, a01, a02, a11, a12, a22):
    """Eigen-decomposition of a symmetric 3x3 matrix by cyclic Jacobi rotations (scalars, no
    arrays): (w0, w1, w2, v00, v01, v02, v10, v11, v12, v20, v21, v22), the eigenvalues w_j and
    the eigenvectors as the columns j of v_ij."""
    v00, v01, v02, v10, v11, v12, v20, v21, v22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    for _sweep in range(50):
        off = a01 * a01 + a02 * a02 + a12 * a12
        if off == 0.0 or off <= 1e-30 * (a00 * a00 + a11 * a11 + a22 * a22):
            break
        if a01 != 0.0:  # (p, q) = (0, 1), r = 2
            c, s, t = _jacobi_rotation(a00, a11, a01)
            a00, a11, a01 = a00 - t * a01, a11 + t * a01, 0.0
            a02, a12 = c * a02 - s * a12, s * a02 + c * a12
            v00, v01 = c * v00 - s * v01, s * v00 + c * v01
            v10, v11 = c * v10 - s * v11, s * v10 + c * v11
            v20, v21 = c * v20 - s * v21, s * v20 + c * v21
        if a02 != 0.0:  # (0, 2), r = 1
            c, s, t = _jacobi_rotation(a00, a22, a02)
            a00, a22, a02 = a00 - t * a02, a22 + t * a02, 0.0
            a01, a12 = c * a01 - s * a12, s * a01 + c * a12
            v00, v02 = c * v00 - s * v02, s * v00 + c * v02
            v10, v12 = c * v10 - s * v12, s * v10 + c * v12
            v20, v22 = c * v20 - s * v22, s * v20 + c * v22
        if a12 != 0.0:  # (1, 2), r = 0
            c, s, t = _jacobi_rotation(a11, a22, a12)
            a11, a22, a12 = a11 - t * a12, a22 + t * a12, 0.0
            a01, a02 = c * a01 - s * a02, s * a01 + c * a02
            v01, v02 = c * v01 - s * v02, s * v01 + c * v02
            v11, v12 = c * v11 - s * v12, s * v11 + c * v12
            v21, v22 = c * v21 - s * v22, s * v21 + c * v22
    return a00, a11, a22, v00, v01, v02, v10, v11, v12, v20, v21, v22


@kernel
def _kabsch_predict(ref, cur, count, skip, out):
    """Least-squares rigid fit (Kabsch: a rotation, no reflection) of the reference points
    ``ref[s]`` onto ``cur[s]`` for the slots s < ``count`` other than ``skip`` (at least 3;
    ``ref``, ``cur`` (slots, 3)), applied to ``ref[skip]``: where the others put that point,
    into ``out`` (3,). False when the current points do not span a plane (no defined fit).

    With H = sum_i (a_i - mean a)(b_i - mean b)^T = U S V^T (a reference, b current) the
    rotation is V U^T, built as v1 u1^T + v2 u2^T + (v1 x v2)(u1 x u2)^T from the two largest
    singular pairs (eigenvectors v of H^T H by Jacobi, u = H v / s): a proper rotation, also
    when H has rank 2, as it always has for three points. Scalars only: no allocation."""
    k = 0
    ca0 = ca1 = ca2 = cb0 = cb1 = cb2 = 0.0
    for i in range(count):
        if i != skip:
            k += 1
            ca0 += ref[i, 0]
            ca1 += ref[i, 1]
            ca2 += ref[i, 2]
            cb0 += cur[i, 0]
            cb1 += cur[i, 1]
            cb2 += cur[i, 2]
    ca0 /= k
    ca1 /= k
    ca2 /= k
    cb0 /= k
    cb1 /= k
    cb2 /= k
    h00 = h01 = h02 = h10 = h11 = h12 = h20 = h21 = h22 = 0.0
    for i in range(count):
        if i != skip:
            a0, a1, a2 = ref[i, 0] - ca0, ref[i, 1] - ca1, ref[i, 2] - ca2
            b0, b1, b2 = cur[i, 0] - cb0, cur[i, 1] - cb1, cur[i, 2] - cb2
            h00 += a0 * b0
            h01 += a0 * b1
            h02 += a0 * b2
            h10 += a1 * b0
            h11 += a1 * b1
            h12 += a1 * b2
            h20 += a2 * b0
            h21 += a2 * b1
            h22 += a2 * b2
    # H^T H = V S^2 V^T
    w0, w1, w2, e00, e01, e02, e10, e11, e12, e20, e21, e22 = _sym3_eigen(
        h00 * h00 + h10 * h10 + h20 * h20, h00 * h01 + h10 * h11 + h20 * h21, h00 * h02 + h10 * h12 + h20 * h22,
        h01 * h01 + h11 * h11 + h21 * h21, h01 * h02 + h11 * h12 + h21 * h22, h02 * h02 + h12 * h12 + h22 * h22)
    # the two largest: (w_a, column a), (w_b, column b)
    if w0 >= w1 and w0 >= w2:
        wa, va0, va1, va2 = w0, e00, e10, e20
        wb, vb0, vb1, vb2 = (w1, e01, e11, e21) if w1 >= w2 else (w2, e02, e12, e22)
    elif w1 >= w2:
        wa, va0, va1, va2 = w1, e01, e11, e21
        wb, vb0, vb1, vb2 = (w0, e00, e10, e20) if w0 >= w2 else (w2, e02, e12, e22)
    else:
        wa, va0, va1, va2 = w2, e02, e12, e22
        wb, vb0, vb1, vb2 = (w0, e00, e10, e20) if w0 >= w1 else (w1, e01, e11, e21)
    if not (wa > 0.0 and wb > 1e-12 * wa):
        return False
    sa, sb = math.sqrt(wa), math.sqrt(wb)
    ua0 = (h00 * va0 + h01 * va1 + h02 * va2) / sa
    ua1 = (h10 * va0 + h11 * va1 + h12 * va2) / sa
    ua2 = (h20 * va0 + h21 * va1 + h22 * va2) / sa
    ub0 = (h00 * vb0 + h01 * vb1 + h02 * vb2) / sb
    ub1 = (h10 * vb0 + h11 * vb1 + h12 * vb2) / sb
    ub2 = (h20 * vb0 + h21 * vb1 + h22 * vb2) / sb
    uc0, uc1, uc2 = ua1 * ub2 - ua2 * ub1, ua2 * ub0 - ua0 * ub2, ua0 * ub1 - ua1 * ub0
    vc0, vc1, vc2 = va1 * vb2 - va2 * vb1, va2 * vb0 - va0 * vb2, va0 * vb1 - va1 * vb0
    c0, c1, c2 = ref[skip, 0] - ca0, ref[skip, 1] - ca1, ref[skip, 2] - ca2
    da = ua0 * c0 + ua1 * c1 + ua2 * c2
    db = ub0 * c0 + ub1 * c1 + ub2 * c2
    dc = uc0 * c0 + uc1 * c1 + uc2 * c2
    out[0] = cb0 + va0 * da + vb0 * db + vc0 * dc
    out[1] = cb1 + va1 * da + vb1 * db + vc1 * dc
    out[2] = cb2 + va2 * da + vb2 * db + vc2 * dc
    return True


@kernel
def _frame(p, ref, dep, offsets, work):
    """The rule, for one frame: ``p`` (13, 3) protocol markers (NaN missing); per group slot
    its departure into ``dep`` (G, 4) (m, NaN unknown), per pair its (lateral - medial) ·
    (up × forward) into ``offsets`` (P,) (m, NaN where not judged); returns the code of
    ``rigid_frame_departures``. ``work``: >= ``_WORK`` scratch floats."""
    g_n = ref.markers.shape[0]
    cur = work[:12].reshape((_MAX_GROUP, 3))
    pred = work[12:15]
    code = 0
    forward_suspect = False
    for g in range(g_n):
        k = ref.counts[g]
        tol = ref.tolerances[g]
        for s in range(_MAX_GROUP):
            dep[g, s] = np.nan
        complete = True
        for s in range(k):
            m = ref.markers[g, s]
            ok = True
            for c in range(3):
                cur[s, c] = p[m, c]
                if not math.isfinite(p[m, c]):
                    ok = False
            if not ok:
                complete = False
                for c in range(3):
                    cur[s, c] = np.nan
        # (a) distance to each partner against the reference distance
        for i in range(k):
            if not math.isfinite(cur[i, 0]):
                continue
            for j in range(i + 1, k):
                if not math.isfinite(cur[j, 0]):
                    continue
                d = math.sqrt((cur[i, 0] - cur[j, 0]) ** 2 + (cur[i, 1] - cur[j, 1]) ** 2
                              + (cur[i, 2] - cur[j, 2]) ** 2)
                e = abs(d - ref.distances[g, i, j])
                if not (dep[g, i] >= e):
                    dep[g, i] = e
                if not (dep[g, j] >= e):
                    dep[g, j] = e
        # (b) distance from where the other markers put it (rigid fit of the reference)
        if k >= 4 and complete:
            for j in range(k):
                if not ref.loo[g, j]:
                    continue
                if _kabsch_predict(ref.positions[g], cur, k, j, pred):
                    e = math.sqrt((pred[0] - cur[j, 0]) ** 2 + (pred[1] - cur[j, 1]) ** 2
                                  + (pred[2] - cur[j, 2]) ** 2)
                    if not (dep[g, j] >= e):
                        dep[g, j] = e
        for s in range(k):
            if dep[g, s] > tol:
                code |= 1
                m = ref.markers[g, s]
                if m == _M3 or m == _M4 or m == _M9:
                    forward_suspect = True
    # medial/lateral order along up × forward, forward this frame's horizontal heel -> MTP
    # centre when the foot is within FOOT_FLAT_MAX_PITCH_DEG of flat (not from markers that
    # have just left their segment)
    p_n = ref.pairs.shape[0]
    for r in range(p_n):
        offsets[r] = np.nan
    f0 = 0.5 * (p[_M3, 0] + p[_M4, 0]) - p[_M9, 0]
    f1 = 0.5 * (p[_M3, 1] + p[_M4, 1]) - p[_M9, 1]
    f2 = 0.5 * (p[_M3, 2] + p[_M4, 2]) - p[_M9, 2]
    horizontal = math.sqrt(f0 * f0 + f1 * f1)
    flat = (not forward_suspect and math.isfinite(horizontal) and math.isfinite(f2)
            and horizontal * _TAN_FLAT >= abs(f2)
            and horizontal * horizontal + f2 * f2 >= MIN_HEEL_TO_MTP_M * MIN_HEEL_TO_MTP_M)
    if flat:
        l0, l1 = -f1 / horizontal, f0 / horizontal  # up × forward: the subject's left
        for r in range(p_n):
            a, b = ref.pairs[r, 0], ref.pairs[r, 1]
            d = (p[b, 0] - p[a, 0]) * l0 + (p[b, 1] - p[a, 1]) * l1
            if math.isfinite(d):
                offsets[r] = d
                if d * ref.pair_signs[r] < -PAIR_MIN_OFFSET_M:
                    code |= 2
    return code


@kernel
def rigid_frame_departures(p, ref, out):
    """Judge one frame against the reference shape (compiled; cost: docs/guards.md).

    ``p``: (13, 3) float64 protocol marker positions M1..M13 (``PROTOCOL_MARKERS`` order), m,
    NaN where missing; ``ref``: a ``RigidReference``; ``out`` (13,) float64 receives each
    marker's departure from its rigid segment, m (the largest over its groups; NaN unknown:
    missing, not in a group, or no partner present): the larger of the change of its distance
    to each group partner from the reference distance and, in groups of four, its distance
    from where the other three put it (Kabsch fit of the reference shape). Returns a code:
    0 ok; bit 1 (1) a departure over its group's tolerance; bit 2 (2) a medial/lateral pair
    of the wrong order for the side by more than ``PAIR_MIN_OFFSET_M`` along up × forward,
    forward being this frame's horizontal heel M9 -> MTP centre (M3+M4)/2 when the foot is
    within ``FOOT_FLAT_MAX_PITCH_DEG`` of flat (not judged otherwise, nor when M3, M4 or M9
    departs from its segment: the frame is flagged then anyway); 3 both. ``ref`` may also be
    its ``kernels.packed`` tuple (the per-frame form)."""
    if p.shape[0] < _N_MARKERS or p.shape[1] < 3 or out.shape[0] < _N_MARKERS:
        raise ValueError("rigid_frame_departures: p must be (13, 3) and out (13,)")
    ref = RigidReference(*ref)  # either form: per-frame callers pass kernels.packed(ref)
    g_n = ref.markers.shape[0]
    p_n = ref.pairs.shape[0]
    buf = np.empty(g_n * _MAX_GROUP + p_n + _WORK)
    dep = buf[:g_n * _MAX_GROUP].reshape((g_n, _MAX_GROUP))
    offsets = buf[g_n * _MAX_GROUP:g_n * _MAX_GROUP + p_n]
    code = _frame(p, ref, dep, offsets, buf[g_n * _MAX_GROUP + p_n:])
    for m in range(_N_MARKERS):
        out[m] = np.nan
    for g in range(g_n):
        for s in range(ref.counts[g]):
            m = ref.markers[g, s]
            e = dep[g, s]
            if math.isfinite(e) and not (out[m] >= e):
                out[m] = e
    return code


@kernel
def _trial_departures(x, ref, dep, offsets, codes):
    """``_frame`` over the frames of ``x`` (n, 13, 3): ``dep`` (n, G, 4), ``offsets`` (n, P),
    ``codes`` (n,)."""
    work = np.empty(_WORK)
    for t in range(x.shape[0]):
        codes[t] = _frame(x[t], ref, dep[t], offsets[t], work)


def _stack13(p: dict[str, Array], n: int) -> Array:
    x = np.full((n, _N_MARKERS, 3), np.nan)
    for i, m in enumerate(PROTOCOL_MARKERS):
        if m in p:
            x[:, i] = p[m]
    return x


def rigid_segment_faults(positions: PositionsLike, rate_hz: float, *,
                         reference_pose: Mapping[str, ArrayLike] | Calibration | RigidReference | None = None,
                         side: str | None = None,
                         source: str = "") -> tuple[NDArray[np.bool_], list[InputWarning]]:
    """Frames with a label swap or a jump inside a rigid segment, and one warning summarising them.

    Each frame is judged by ``rigid_frame_departures`` (a compiled loop over the frames: the
    rule the streaming leg processor applies frame by frame) against a fixed reference shape:

    * ``reference_pose`` given (the subject's calibration pose, protocol marker -> (3,) m, e.g.
      ``Calibration.reference_markers_m`` or the ``Calibration``): the shape of that pose
      (``rigid_reference(reference_pose, side)``; ``side`` is then required), or a
      ``RigidReference`` already built (``side`` unused);
    * None: the trial's own typical shape (per group the trial medians of its distances and
      the positions of its typical frame, the complete frame nearest those medians; a group
      needs ``MIN_REFERENCE_FRAMES`` complete frames), and the medial/lateral order ``side``
      says or, without ``side``, each pair's trial-long order. The medians make a fault lasting
      less than half the trial stand out.

    A frame is flagged when a marker's departure exceeds its group's tolerance or a
    medial/lateral pair (``SIDE_PAIRS``) has the wrong order by more than ``PAIR_MIN_OFFSET_M``
    (a medial/lateral swap leaves every distance unchanged). Frames with occluded markers are
    judged on the markers they have. Returns the (frames,) mask and
    ``[InputWarning('rigid_segment_fault', ...)]``, or an empty list when no frame is flagged."""
    if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
        raise GuardArgumentError(f"rate_hz: expected a finite positive marker rate in Hz, got {rate_hz!r}")
    p, n = _as_positions(positions)
    if isinstance(reference_pose, RigidReference):
        ref = reference_pose
    elif reference_pose is not None:
        if side is None:
            raise GuardArgumentError("side: a reference pose needs the side ('right' or 'left') its "
                                     "medial/lateral pairs are judged for")
        ref = rigid_reference(reference_pose, side)
    else:
        ref = _trial_reference(p, n, side)
    g_n, p_n = len(ref.groups), len(ref.pairs)
    dep = np.full((n, g_n, _MAX_GROUP), np.nan)
    offsets = np.full((n, p_n), np.nan)
    codes = np.zeros(n, dtype=np.int64)
    if n:
        _trial_departures(_stack13(p, n), ref, dep, offsets, codes)
    mask = codes != 0
    if not mask.any():
        return mask, []
    per_marker: dict[str, NDArray[np.bool_]] = {}
    worst: dict[str, tuple[float, str]] = {}
    for g in range(g_n):
        group = RIGID_SEGMENTS[int(ref.groups[g])]
        ms = ref.marker_names(g)
        d = dep[:, g, :len(ms)]
        with np.errstate(invalid="ignore"):
            over = d > ref.tolerances[g]
        frames = np.flatnonzero(over.any(axis=1))
        if frames.size == 0:
            continue
        # the markers involved: those departing at least half as far as the frame's worst one
        frame_max = np.nanmax(np.where(over, d, np.nan)[frames], axis=1)
        for j, m in enumerate(ms):
            blamed = over[frames, j] & (d[frames, j] >= 0.5 * frame_max)
            if blamed.any():
                hit = per_marker.setdefault(m, np.zeros(n, dtype=bool))
                hit[frames[blamed]] = True
                top = float(np.nanmax(d[frames[blamed], j]))
                if top > worst.get(m, (0.0, ""))[0]:
                    worst[m] = (top, f"{group.name}: up to {100 * top:.1f} cm off its segment's shape, "
                                     f"tolerance {100 * ref.tolerances[g]:g} cm")
    reversed_pairs: dict[str, int] = {}
    for r in range(p_n):
        with np.errstate(invalid="ignore"):
            flip = offsets[:, r] * ref.pair_signs[r] < -PAIR_MIN_OFFSET_M
        if flip.any():
            med, lat = PROTOCOL_MARKERS[int(ref.pairs[r, 0])], PROTOCOL_MARKERS[int(ref.pairs[r, 1])]
            reversed_pairs[f"{med}/{lat}"] = int(flip.sum())
            for m in (med, lat):
                per_marker.setdefault(m, np.zeros(n, dtype=bool))[flip] = True
    flagged = np.flatnonzero(mask)
    parts = [f"{m} {int(per_marker[m].sum())} frames ({worst[m][1]})" if m in worst else
             f"{m} {int(per_marker[m].sum())} frames" for m in sorted(per_marker, key=lambda s: int(s[1:]))]
    parts += [f"medial/lateral order of {k} reversed in {c} frames" for k, c in reversed_pairs.items()]
    against = "the reference pose" if reference_pose is not None else "the trial's typical shape"
    msg = (f"{_where(source)}: {flagged.size} of {n} frames (frames {_frame_ranges(flagged)}, "
           f"{flagged[0] / rate_hz:.2f}-{flagged[-1] / rate_hz:.2f} s after the first) have a marker that leaves its "
           f"rigid segment (label swap or jump; judged against {against}); markers involved: {'; '.join(parts)}")
    return mask, [InputWarning("rigid_segment_fault", msg)]


NO_STATIC_TRIAL: Final[str] = "no_static_trial"


def calibration_warnings(calibration: Calibration, *, foot_length_m: float | None = None,
                         source: str = "") -> list[InputWarning]:
    """What a subject's model flags about the inputs it was made from, wherever it is used
    (``legfoot process``, ``calibrate``, the dynamics node of replay and live): segment lengths
    against the subject's height (``check_segment_lengths``) and, without a static trial,
    ``no_static_trial`` (the angles are zero where adjacent segments' marker frames align)."""
    from .calibration import ANGLE_ZERO_FRAMES

    where = _where(source or calibration.reference)
    out = []
    if calibration.angle_zero == ANGLE_ZERO_FRAMES:
        out.append(InputWarning(NO_STATIC_TRIAL, (
            f"{where}: no static trial: the model's geometry comes from {calibration.reference}; the joint angles "
            f"are zero where adjacent segments' marker frames align, so they include the subject's standing "
            f"offsets (e.g. tibial torsion in leg_rotation); give a static trial for angles from a standing pose")))
    return out + check_segment_lengths(calibration, height_m=calibration.anthropometry.subject.height_m,
                                       foot_length_m=foot_length_m, source=source or calibration.reference)


__all__: Sequence[str] = [
    "InputWarning", "WARNING_CODES", "GuardArgumentError", "InputRefusedError", "WrongSideError",
    "MovingStaticError", "SIDE_PAIRS", "PairVote", "SideEvidence", "detect_side", "check_side", "StaticMotion",
    "static_motion", "check_static", "SegmentLengths", "segment_lengths", "check_segment_lengths", "RigidGroup",
    "RIGID_SEGMENTS", "RigidReference", "rigid_reference", "rigid_frame_departures", "rigid_segment_faults",
    "calibration_warnings", "NO_STATIC_TRIAL",
]
