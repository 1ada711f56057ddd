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
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from itertools import combinations
from typing import Final, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .calibration import Calibration
from .conventions import side_sign
from .errors import LegfootError
from .protocol import LANDMARKS, ProtocolMarkers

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
    "rigid_segment_fault": "in some frames a marker leaves its rigid segment (a label swap or a jump): those "
                           "frames' kinematics are wrong",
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
frame; taking every frame's own line, 1-5 % of the chiba frames voted for the wrong side."""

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
"""The gap-filling groups of ``pipeline.RIGID_GROUPS``, with tolerances from the real trials.
A marker's departure is the larger of (a) the change of its distance to a group partner from
that distance's trial median and (b) its distance from where the group's other markers (>= 3,
rigid fit to the group's typical frame) put it. Largest departures in the shared trials
(clean trials: chiba both legs, rehazenter, OpenSim right): leg 1.0 cm (a) / 1.7 cm (b), the
child at 150 Hz (soft tissue at the fibular head); rearfoot 0.7 cm (a); forefoot 1.4 / 2.1 cm
(the tarsometatarsal joints are not quite rigid); toes 1.6 / 2.8 cm (the group spans the MTP
joint: the hallux marker M1 rotates with the toes against M3, M4). The tolerances are 1.4-3.6
times those: 2.5, 2.5, 3.0, 4.0 cm. A label swap inside a segment moves markers by their
spacing (4-35 cm); a jump of 5 cm is caught on the leg and fore-foot in any direction."""

LOO_MIN_SPREAD_M: Final[float] = 0.01
"""The markers that predict a left-out one must span a plane: their second principal RMS extent
must be at least 1 cm (OpenSim's M2 is M1 itself, so M1, M2, M4 lie on a line and cannot)."""

MIN_REFERENCE_FRAMES: Final[int] = 3
"""A rigid group needs at least 3 frames with all its markers to have a trial median shape."""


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

    def to_dict(self) -> dict:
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
        leg = float(np.linalg.norm(pts["P9"] - pts["P8"]))
        measured = [s for s in positions.measured if s.startswith("foot length")]
        if measured:
            return SegmentLengths(positions.anthropometry.subject.foot_length_m, measured[0], leg)
        foot = float(np.linalg.norm(pts["P3"] - pts["P6"])) / HEEL_TO_MTP_FRACTION
        return SegmentLengths(foot, f"calcaneus P6 to MTP centre P3 / {HEEL_TO_MTP_FRACTION}", leg)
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


def _kabsch(ref: Array, cur: Array) -> tuple[Array, Array]:
    """Rotations (n, 3, 3) and translations (n, 3) with cur[t] ≈ R[t] @ ref + t[t] in the least-
    squares sense; ref (k, 3), cur (n, k, 3)."""
    ca = ref.mean(axis=0)
    cb = cur.mean(axis=1)
    h = np.einsum("ki,nkj->nij", ref - ca, cur - cb[:, None, :])
    u, _, vt = np.linalg.svd(h)
    v = np.transpose(vt, (0, 2, 1))
    ut = np.transpose(u, (0, 2, 1))
    d = np.sign(np.linalg.det(v @ ut))
    d[d == 0] = 1.0
    dmat = np.zeros((len(cur), 3, 3))
    dmat[:, 0, 0] = dmat[:, 1, 1] = 1.0
    dmat[:, 2, 2] = d
    r = v @ dmat @ ut
    return r, cb - np.einsum("nij,j->ni", r, ca)


def _group_departures(p: dict[str, Array], n: int, group: RigidGroup) -> tuple[list[str], Array, Array] | None:
    """(markers, distance departures (n, k), leave-one-out departures (n, k)) of one group, m,
    NaN where not measured; None when fewer than 2 markers or ``MIN_REFERENCE_FRAMES`` frames."""
    ms = [m for m in group.markers if m in p]
    if len(ms) < 2:
        return None
    x = np.stack([p[m] for m in ms], axis=1)  # (n, k, 3)
    complete = np.all(np.isfinite(x).reshape(n, -1), axis=1)
    if complete.sum() < MIN_REFERENCE_FRAMES:
        return None
    k = len(ms)
    pairs = list(combinations(range(k), 2))
    dist = np.stack([np.linalg.norm(x[:, i] - x[:, j], axis=1) for i, j in pairs], axis=1)  # (n, pairs)
    median = np.nanmedian(np.where(np.isfinite(dist), dist, np.nan), axis=0)
    dev = np.abs(dist - median)
    by_dist = np.full((n, k), np.nan)
    for c, (i, j) in enumerate(pairs):
        for m_idx in (i, j):
            by_dist[:, m_idx] = np.fmax(by_dist[:, m_idx], dev[:, c])
    loo = np.full((n, k), np.nan)
    if k >= 4:
        # the group's typical frame: the complete frame whose distances are nearest the medians
        ref = x[np.flatnonzero(complete)[np.argmin(np.nansum(dev[complete], axis=1))]]
        for j in range(k):
            others = [i for i in range(k) if i != j]
            sv = np.linalg.svd(ref[others] - ref[others].mean(axis=0), compute_uv=False)
            if sv[1] / math.sqrt(len(others)) < LOO_MIN_SPREAD_M:
                continue
            rows = np.flatnonzero(np.all(np.isfinite(x[:, others + [j]]).reshape(n, -1), axis=1))
            if rows.size == 0:
                continue
            r, t = _kabsch(ref[others], x[rows][:, others])
            predicted = np.einsum("nij,j->ni", r, ref[j]) + t
            loo[rows, j] = np.linalg.norm(predicted - x[rows, j], axis=1)
    return ms, by_dist, loo


def rigid_segment_faults(positions: PositionsLike, rate_hz: float, *,
                         source: str = "") -> tuple[NDArray[np.bool_], list[InputWarning]]:
    """Frames with a label swap or a jump inside a rigid segment, and one warning summarising them.

    For each group of ``RIGID_SEGMENTS`` a marker departs from its segment by the larger of the
    change of its distances to its partners from their trial medians and, in groups of four,
    its distance from where the other three put it (rigid fit to the group's typical frame). A
    frame is flagged when a departure exceeds the group's tolerance, or when a medial/lateral
    pair (``SIDE_PAIRS``) is reversed relative to its trial-long order by more than
    ``PAIR_MIN_OFFSET_M`` (a medial/lateral swap leaves every distance unchanged). Frames
    with occluded markers are judged on the markers they have. Returns the (frames,) mask and
    ``[InputWarning('rigid_segment_fault', ...)]``, or an empty list when no frame is flagged.
    The medians make a fault lasting less than half the trial stand out."""
    if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
        raise GuardArgumentError(f"rate_hz: expected a finite positive marker rate in Hz, got {rate_hz!r}")
    p, n = _as_positions(positions)
    mask = np.zeros(n, dtype=bool)
    per_marker: dict[str, NDArray[np.bool_]] = {}
    worst: dict[str, tuple[float, str]] = {}
    for group in RIGID_SEGMENTS:
        got = _group_departures(p, n, group)
        if got is None:
            continue
        ms, by_dist, loo = got
        dep = np.fmax(by_dist, loo)  # (n, k)
        with np.errstate(invalid="ignore"):
            over = dep > group.tolerance_m
        frames = np.flatnonzero(over.any(axis=1))
        if frames.size == 0:
            continue
        mask[frames] = True
        # the markers involved: those departing at least half as far as the frame's worst one
        frame_max = np.nanmax(np.where(over, dep, np.nan)[frames], axis=1)
        for j, m in enumerate(ms):
            blamed = over[frames, j] & (dep[frames, j] >= 0.5 * frame_max)
            if blamed.any():
                hit = per_marker.setdefault(m, np.zeros(n, dtype=bool))
                hit[frames[blamed]] = True
                top = float(np.nanmax(dep[frames[blamed], j]))
                if top > worst.get(m, (0.0, ""))[0]:
                    worst[m] = (top, f"{group.name}: up to {100 * top:.1f} cm off its segment's shape, "
                                     f"tolerance {100 * group.tolerance_m:g} cm")
    # a fault at the heel or metatarsal heads would turn the forward direction: those frames
    # take their neighbours' direction
    offsets, _ = _lateral_offsets(p, n, exclude=mask.copy())
    reversed_pairs: dict[str, int] = {}
    for name, (med, lat, d) in offsets.items():
        ok = np.isfinite(d)
        if not ok.any():
            continue
        median = float(np.median(d[ok]))
        if abs(median) <= PAIR_MIN_OFFSET_M:
            continue
        with np.errstate(invalid="ignore"):
            flip = np.isfinite(d) & (d * math.copysign(1.0, median) < -PAIR_MIN_OFFSET_M)
        if flip.any():
            mask |= flip
            reversed_pairs[name] = int(flip.sum())
            for m in (med, lat):
                per_marker.setdefault(m, np.zeros(n, dtype=bool))[flip] = True
    if not mask.any():
        return mask, []
    flagged = np.flatnonzero(mask)
    parts = [f"{m} {int(per_marker[m].sum())} frames ({worst[m][1]})" if m in worst else
             f"{m} {int(per_marker[m].sum())} frames" for m in sorted(per_marker, key=lambda s: int(s[1:]))]
    parts += [f"medial/lateral order of {k} reversed in {c} frames" for k, c in reversed_pairs.items()]
    msg = (f"{_where(source)}: {flagged.size} of {n} frames (frames {_frame_ranges(flagged)}, "
           f"{flagged[0] / rate_hz:.2f}-{flagged[-1] / rate_hz:.2f} s after the first) have a marker that leaves its rigid segment "
           f"(label swap or jump); markers involved: {'; '.join(parts)}")
    return mask, [InputWarning("rigid_segment_fault", msg)]


__all__: Sequence[str] = [
    "InputWarning", "WARNING_CODES", "GuardArgumentError", "InputRefusedError", "WrongSideError",
    "MovingStaticError", "SIDE_PAIRS", "PairVote", "SideEvidence", "detect_side", "check_side", "StaticMotion",
    "static_motion", "check_static", "SegmentLengths", "segment_lengths", "check_segment_lengths", "RigidGroup",
    "RIGID_SEGMENTS", "rigid_segment_faults",
]
