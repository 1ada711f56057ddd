"""One leg processor: protocol markers of both legs and every force plate in, this leg's joint
kinetics out, frame by frame. ``legfoot process`` (a whole trial), ``legfoot replay`` and
``legfoot live`` (the dynamics node) all run it; only its filter stage differs.

Per camera frame (``push``): the 13 protocol markers of this leg and of the other leg (NaN where
occluded) and each plate's box-averaged wrench (force N, COP m, free moment N·m, lab frame, the
ground on the foot) come in. Then, once each:

1. **Filter stage** (``stage``): markers low-pass at ``marker_cutoff_hz``, each plate's force and
   free moment at ``force_cutoff_hz`` over the whole stream and its COP within contact only
   (3rd-order Butterworth). ``zero_phase`` (the whole trial at once, ``run_trial``), ``fixed_lag``
   (zero phase over a sliding window, a lag of ``lag_frames`` or ``lag_ms``), ``causal`` (one
   pass, no look-ahead; the plates held back to the markers' group delay and each output dated
   by it, ``causal_delays``), ``none`` (inputs filtered upstream) or ``controller`` (the newest
   frame's markers and plates unfiltered: the estimate a controller gets; its velocities and
   accelerations from a causal filter of the markers, ``derivative_delay_frames`` older).
   The streaming stages run ``FilterStage`` (screening, the restart rule, the fixed-lag tail,
   the causal compensation), the one the filter node publishes too.
2. **Drivers**: joint angles and knee pose from the filtered markers (compiled
   ``segment_frames`` + driver angles), derivatives by central differences over the neighbouring
   frames (one frame of lag; one-sided at the ends of a stream).

An output describes the input frame ``LegFrame.frame`` (captured at ``LegFrame.time_s``),
``lag_frames`` before the newest input: a consumer stamps it with that frame's capture time.
3. **Plates to this foot**: per plate, the ownership rule ``forceplates.PlateOwnership`` (which
   foot stands on it, hysteresis, shared plates) on the filtered plate and both feet's sole
   outlines; this foot's plates combined (``combine_wrenches``); contact = the combined vertical
   force at the threshold; the loaded body from where the COP falls (``loaded_region``).
4. **Planted** (``contact.planted``): a foot on the ground off the plates has an unmeasured load.
5. **Inverse dynamics** of the frames that have drivers and a known load (each from the
   forward kinematics of its drivers); skipped on request (``push(..., solve=False)``).

Each frame gets a ``quality`` word (``QUALITY_*``): why it has no kinetics, or that it is
flagged. Memory is fixed (ring buffers only). ``flush`` ends a stream and gives the frames still
held, as a whole trial ends; ``push_all`` also gives the stream's first frame, so every input
frame comes out of ``push_all`` + ``flush``, in order.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any, Final, Iterator

import numpy as np
from legfoot_ros.core.kernels.compiled import kernel
from numpy.typing import NDArray

from .calibration import Calibration
from .contact import (GROUND_SPEED_M_S, ON_PLATE_SPEED_M_S, PLANTED_HEIGHT_M, SOLE_CONTACT_MARKERS,
                      planted_frame)
from .conventions import side_sign
from .drivers import angle_zero_offset, raw_driver_angles
from .dynamics import ExternalLoad, FrameResult, InverseDynamicsSolver
from .errors import (ConvergenceError, InvalidDriverError, InvalidForceError, LegfootError,
                     SingularConfigurationError)
from .filters import (CausalButterworth, DelayLine, FilterConfigError, FixedLagSmoother, group_delay_frames,
                      lag_frames_for, zero_phase)
from .kernels import packed, streaming as stream_kernels
from .kernels.streaming import StreamDriverTables, loaded_region
from .guards import InputWarning, RigidReference, rigid_frame_departures, rigid_reference
from .jumps import jump_bound_m, jump_frames, jumped
from .forceplates import (SOLE_MARKERS, _distances, _hulls, _overlaps, combine_wrenches, cop_outside_frame,
                          ownership_step)
from .kinematics import DriverSample
from .model import LegFootModel
from .protocol import PROTOCOL_MARKERS, SEGMENT_FRAMES
from .screen import FrameScreen

Array = NDArray[np.float64]

STAGES: Final[tuple[str, ...]] = ("zero_phase", "fixed_lag", "causal", "none", "controller")
"""Filter stages: ``zero_phase`` only through ``run_trial`` (it needs the whole trial);
``controller`` the estimate of the newest frame for a controller (``LegProcessor``)."""

DEFAULT_LAG_MS: Final[float] = 300.0
"""The fixed-lag smoother's lag when neither ``lag_frames`` nor ``lag_ms`` is given, ms: the
shortest (in 25 ms steps) that keeps every joint moment within about 1 % RMS of its peak of
``legfoot process`` at 100, 150 and 300 Hz on the chiba and synthetic trials (worst 0.81 %,
talocrural 0.04 %; docs/validation.md, benchmarks/bench_lag_error.py)."""

QUALITY_MISSING_MARKERS: Final[int] = 1
"""A marker the drivers or the load's body need is missing: no kinetics."""
QUALITY_FILLED: Final[int] = 2
"""A marker sample of this frame was gap-filled (whole trials only; kinetics computed, flagged)."""
QUALITY_SHARED_PLATE: Final[int] = 4
"""The foot stands on a plate the other foot also loads: load unknown, no kinetics."""
QUALITY_UNMEASURED_CONTACT: Final[int] = 8
"""The foot is on the ground off the plates: its load is not measured, no kinetics."""
QUALITY_COP_OUTSIDE_FOOT: Final[int] = 16
"""The centre of pressure lies outside the foot (``forceplates.cop_outside_foot``): the load
cannot be this foot's alone, no kinetics."""
QUALITY_RIGID_FAULT: Final[int] = 32
"""A marker leaves its rigid segment's reference shape, or a medial/lateral pair is reversed
(``guards.rigid_frame_departures`` against the calibration's reference pose: a label swap or a
jump): no kinetics."""

QUALITY_LOAD_UNKNOWN: Final[int] = 64
"""A plate this foot stands on has no known force in this frame (a dropout of the plate's
signal): its load is unknown, no kinetics."""

QUALITY_IMPLAUSIBLE_INPUT: Final[int] = 128
"""A marker or plate value of this frame was infinite or beyond the bounds of ``core.screen``
(not a measurement): removed as a gap, no kinetics."""
QUALITY_NOT_SOLVED: Final[int] = 512
"""The inverse dynamics found no solution for the frame's drivers (no convergence, a singular
constraint Jacobian, leg axes that are not orthonormal): no kinetics."""
QUALITY_NOT_REQUESTED: Final[int] = 1024
"""The frame was pushed with ``solve=False``: every rule advanced, the inverse dynamics were
skipped on request (no kinetics; not a fault of the data)."""
QUALITY_SETTLING: Final[int] = 256
"""The stream's filter and derivative estimates restart (the stream's start, after a gap in the
markers the drivers need, after a step in the frame times): no kinetics until they are valid
again (``settle_frames``)."""

REASONS: Final[dict[int, str]] = {
    QUALITY_MISSING_MARKERS: "markers missing", QUALITY_SHARED_PLATE: "plate shared with the other foot",
    QUALITY_UNMEASURED_CONTACT: "unmeasured contact", QUALITY_COP_OUTSIDE_FOOT: "COP outside the foot",
    QUALITY_RIGID_FAULT: "marker fault in a rigid segment", QUALITY_LOAD_UNKNOWN: "plate force unknown",
    QUALITY_IMPLAUSIBLE_INPUT: "input beyond bounds", QUALITY_SETTLING: "estimates settling after a restart",
    QUALITY_NOT_SOLVED: "no solution of the model", QUALITY_NOT_REQUESTED: "not solved on request (solve=False)"}
NO_KINETICS: Final[int] = (QUALITY_MISSING_MARKERS | QUALITY_SHARED_PLATE | QUALITY_UNMEASURED_CONTACT
                           | QUALITY_COP_OUTSIDE_FOOT | QUALITY_RIGID_FAULT | QUALITY_LOAD_UNKNOWN
                           | QUALITY_IMPLAUSIBLE_INPUT | QUALITY_SETTLING)

WARNING_OF: Final[dict[int, tuple[str, str]]] = {
    QUALITY_RIGID_FAULT: ("rigid_segment_fault", "have a marker that leaves its rigid segment (a label swap or a "
                                                 "jump): no kinetics there"),
    QUALITY_UNMEASURED_CONTACT: ("contact_off_plates", "have the foot on the ground off every plate read: its load "
                                                       "is not measured, no kinetics there"),
    QUALITY_COP_OUTSIDE_FOOT: ("cop_outside_foot", "have the centre of pressure of this foot's plates outside the "
                                                   "foot: the load cannot be this foot's alone, no kinetics there"),
    QUALITY_SHARED_PLATE: ("shared_plate", "have both feet on one plate: the load cannot be split, no kinetics there"),
    QUALITY_LOAD_UNKNOWN: ("plate_force_unknown", "have no known force on a plate this foot stands on (a dropout of "
                                                  "the plate's signal): no kinetics there"),
    QUALITY_IMPLAUSIBLE_INPUT: ("implausible_input", "have a marker or plate value that is infinite or beyond the "
                                                     "bounds of a measurement (removed): no kinetics there"),
    QUALITY_NOT_SOLVED: ("model_not_solved", "have drivers the model could not be solved for (no convergence or a "
                                             "singular configuration): no kinetics there"),
}
"""Frame flags that also make a warning (code, what the frames have)."""

PLATE_ACQUIRE_M: Final[float] = 0.05
"""A foot takes a plate when the COP is within this horizontal distance of its sole outline, m."""
PLATE_RELEASE_M: Final[float] = 0.10
"""The foot holding a plate keeps it while the COP stays within this distance, m."""
PLATE_MIN_OVERLAP: Final[float] = 0.15
"""A planted foot whose sole outline lies over a plate by this fraction of its area is on it."""

_BODIES = ("", "rearfoot", "midfoot", "toes")
_VECTORS = (("midfoot_a", "v2"), ("midfoot_a", "v10"), ("toes", "v9"), ("rearfoot", "v4"), ("midfoot_b", "v3"),
            ("rearfoot", ("P5", "P6")), ("midfoot_b", ("P3", "P4")), ("leg_b", "v6"), ("rearfoot", "v5"),
            ("leg_b", "v12"), ("leg_a", "v7"), ("leg_a", ("P8", "P9")))
"""The model vectors the driver kernel measures: (body, slot or (slot a, slot b) for a - b)."""
_NEWEST: Final[int] = 5
"""``LegProcessor._solve`` kind of the controller stage: the newest entry, derivatives from the causal rows."""
_IDX = {m: i for i, m in enumerate(PROTOCOL_MARKERS)}
_SOLE_OUTLINE = np.array([_IDX[m] for m in SOLE_MARKERS], dtype=np.int64)
_SOLE_CONTACT = np.array([_IDX[m] for m in SOLE_CONTACT_MARKERS], dtype=np.int64)


class LegConfigError(LegfootError, ValueError):
    """A leg processor setting is not acceptable."""


GAP_STEP: Final[float] = 1.5
"""A frame time more than 1.5 frame periods after the previous one is a step (frames were lost):
the stream restarts (``LegProcessor.push``)."""


def _lag_frames(lag_frames: int | None, lag_ms: float | None, rate_hz: float) -> int:
    """The smoother lag in frames from ``lag_frames`` or ``lag_ms`` (``filters.lag_frames_for``)."""
    if lag_frames is not None and lag_ms is not None:
        raise LegConfigError(f"lag: expected lag_frames or lag_ms, not both (got {lag_frames!r} frames and "
                             f"{lag_ms!r} ms)")
    if lag_ms is not None:
        try:
            return lag_frames_for(lag_ms, rate_hz)
        except FilterConfigError as exc:
            raise LegConfigError(str(exc)) from None
    if lag_frames is None:
        return lag_frames_for(DEFAULT_LAG_MS, rate_hz)
    if isinstance(lag_frames, bool) or not isinstance(lag_frames, (int, np.integer)) or lag_frames < 0:
        raise LegConfigError(f"lag_frames: expected a whole number of frames >= 0, got {lag_frames!r}")
    return int(lag_frames)


def causal_delays(rate_hz: float, marker_cutoff_hz: float, force_cutoff_hz: float) -> tuple[int, int]:
    """Whole frames by which the causal stage's markers and plates lag their inputs: each filter's
    group delay at 0 Hz (``filters.group_delay_frames``: a ramp lags by exactly that) rounded to
    the nearest frame. The compensated causal stage holds the plates back by the difference, so
    that a frame's load acts on the positions of the same instant, and dates each output by the
    markers' delay (at 100/150/300 Hz, 6 and 16 Hz: 5/8/16 and 2/3/6 frames)."""
    return (int(round(group_delay_frames(rate_hz, marker_cutoff_hz))),
            int(round(group_delay_frames(rate_hz, force_cutoff_hz))))


def settle_frames(stage: str, rate_hz: float, marker_cutoff_hz: float, lag_frames: int, padlen: int) -> int:
    """Frames after a stream (re)start whose estimates are not yet valid, by filter stage.

    ``fixed_lag``: until the smoother has redone a segment's start from its odd extension (it
    needs ``padlen + 1`` samples of the segment; before that it starts from the first sample's
    steady state), i.e. ``padlen + 1 - lag_frames`` frames, none from a lag of ``padlen + 1``.
    ``causal`` and ``controller`` (whose velocities and accelerations are the causal filter's): one
    period of the marker cutoff (``rate_hz / marker_cutoff_hz`` frames), the time the restarted
    filter's transient takes to die out. ``zero_phase``: none (every segment
    is filtered whole, with odd padding at both ends). Measured on chiba a03 (docs/guards.md):
    without it, joint moments after a gap were off by up to 36 N·m (fixed lag 10) and 130 N·m
    (causal) in the first frames, under 1 N·m past these counts."""
    if stage == "fixed_lag":
        return max(0, int(padlen) + 1 - int(lag_frames))
    if stage in ("causal", "controller"):  # controller: its derivatives come from a causal filter
        return int(math.ceil(rate_hz / marker_cutoff_hz))
    return 0


@dataclass(frozen=True)
class LegOptions:
    """Signal conditioning and contact settings (thesis defaults; SI)."""

    marker_cutoff_hz: float = 6.0
    force_cutoff_hz: float = 16.0
    contact_threshold_n: float = 20.0


@dataclass
class LegFrame:
    """This leg at one (delayed) frame."""

    time_s: float
    frame: int
    markers_m: Array
    """(13, 3) filtered protocol markers of this leg, NaN where unknown."""
    drivers: DriverSample | None
    """The model's drivers (angles from the model's reference pose), None without markers."""
    joint_angles: Array | None
    """(7,) rad, the reported anatomical angles (``drivers.angles`` + the calibration's offset)."""
    result: FrameResult | None
    """None when the frame has no kinetics (see ``quality``)."""
    load: ExternalLoad | None
    foot_load: Array
    """(9,) this foot's filtered load: force (N), COP (m), free moment (N·m); force 0 off the
    plates, NaN where unknown (a shared plate), COP NaN without contact."""
    contact: bool
    plate_index: int
    """The plate carrying most of this foot's vertical force, -1 for none."""
    plates_summed: int
    loaded_body: str
    planted: bool
    quality: int

    @property
    def reason(self) -> str:
        """'' or why the frame has no kinetics."""
        return "; ".join(r for bit, r in REASONS.items() if self.quality & bit)


@dataclass(eq=False)
class _Entry:
    """One filtered frame in the derivative window."""

    frame: int
    time_s: float
    own: Array
    other: Array
    plates: Array
    """(P, 9) filtered plates, COP NaN without contact."""
    row: Array | None
    """angles (7), knee point (3), knee frame (9, row-major); None without drivers."""
    raw_fault: bool = False
    """The frame's markers as they came in (before filtering) have a rigid-segment fault."""
    screened: bool = False
    """A value of the frame as it came in was removed by ``core.screen``."""
    settling: bool = False
    """The frame is within ``settle_frames`` of a restart of the estimates."""


class _Identity:
    """The ``none`` stage: inputs filtered upstream (or not to be filtered)."""

    frames_seen = 0

    def step(self, sample: Array) -> Array:
        return np.array(sample, dtype=float)

    def reset(self) -> None:
        """Nothing to forget."""


FILTER_STAGES: Final[tuple[str, ...]] = ("fixed_lag", "causal", "none")
"""What a ``FilterStage`` runs: the fixed-lag smoother, the causal filter, or nothing (the
``none``, ``controller`` and ``zero_phase`` stages of ``LegProcessor`` push unfiltered frames)."""


@dataclass(eq=False, slots=True)
class FilteredFrame:
    """One input frame out of the filter stage."""

    index: int
    """The input frame it describes: its place among the frames pushed into the stage (0 for the
    first; restarts and flushes do not renumber)."""
    time_s: float
    """That frame's capture time, s, as it was pushed."""
    markers_m: Array
    """(M, 3) filtered markers, m, NaN where unknown."""
    plates: Array
    """(P, 9) filtered plates as ``plate_filter_input`` takes them: force N, COP m (NaN out of
    contact), free moment N·m, lab frame; NaN where unknown."""
    screened: bool
    """A value of that input frame was removed by ``core.screen``."""


@dataclass(eq=False, slots=True)
class StagePush:
    """What one ``FilterStage.push`` gives."""

    markers_m: Array
    """(M, 3) the pushed frame's markers as screened (a removed value NaN), unfiltered; the
    stage keeps this array (read it, do not change it)."""
    screened: bool
    """A value of the pushed frame was removed (``core.screen``)."""
    restarted: bool
    """The pushed frame came after a step in the frame times or a marker jump (``core.jumps``): the
    stream ended before it."""
    ended: list[FilteredFrame]
    """On a restart, the frames the ended stream still held, as ``flush`` gives them."""
    frames: list[FilteredFrame]
    """The frames this push completes (of the stream it starts, on a restart), oldest first."""


class FilterStage:
    """The streaming filter stage of one stream of frames: per frame, M markers (M, 3) and P
    plates (P, 9) screened (``core.screen``: values no capture system measures become gaps,
    counted by kind in ``screen``) and low-pass filtered, 3rd-order Butterworth: the markers at
    ``marker_cutoff_hz``, each plate's force and free moment at ``force_cutoff_hz`` over the
    whole stream and its COP within contact only (``plate_filter_input``, ``threshold_n``).
    The leg processor (both legs' markers) and the filter node (every marker of the cloud) run it.

    ``stage`` (``FILTER_STAGES``):

    * ``fixed_lag``: zero phase over a sliding window (``FixedLagSmoother``); a frame comes out
      ``lag_frames`` (or ``lag_ms`` at the rate; neither: ``DEFAULT_LAG_MS``) pushes after it
      went in; at the end of a stream the smoother takes the newest frame as the signal's end
      (``FixedLagSmoother.tail``, as ``zero_phase`` ends a trial).
    * ``causal``: one pass (``CausalButterworth``). With ``compensate_delay`` the plates are held
      back by the difference of the two filters' group delays and each output describes the
      frame the markers' group delay back (``causal_delays``), so that its positions and load
      are of one instant; the end of a stream is continued by the odd extension of the inputs
      about the newest frame through the filters (as ``zero_phase`` pads a trial's end).
      Without it each output is the newest frame's, its state ``residual_delay_s`` older.
    * ``none``: the frames as screened, unfiltered, at once.

    A frame time not within (0, ``GAP_STEP``] periods after the previous one is a step (frames
    lost, or the clock stepped), and a marker that moves more than ``jump_bound_m`` from the
    previous frame is a jump (``core.jumps``: a seam, such as a recording or emulator looping
    back to its start): the stream ends there (``StagePush.ended``, counted in ``restarts``,
    jumps also in ``jumps``) and a new one starts with the frame, so the filters never bridge a
    step or a seam as one frame. Every frame pushed comes out once, in order, from ``push`` and ``flush``, dated
    by ``FilteredFrame.index`` / ``time_s``: ``delay_frames`` (``lag_s``) before the newest
    input. Memory is fixed (ring buffers)."""

    def __init__(self, n_markers: int, n_plates: int, *, rate_hz: float, stage: str = "fixed_lag",
                 lag_frames: int | None = None, lag_ms: float | None = None, marker_cutoff_hz: float = 6.0,
                 force_cutoff_hz: float = 16.0, threshold_n: float = 20.0, compensate_delay: bool = True) -> None:
        if stage not in FILTER_STAGES:
            raise LegConfigError(f"stage: expected one of {FILTER_STAGES}, got {stage!r}")
        if not (isinstance(rate_hz, (int, float, np.floating)) and not isinstance(rate_hz, bool)
                and math.isfinite(rate_hz) and rate_hz > 0):
            raise LegConfigError(f"rate_hz: expected a positive frame rate, got {rate_hz!r}")
        for name, n, least in (("n_markers", n_markers, 1), ("n_plates", n_plates, 0)):
            if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < least:
                raise LegConfigError(f"{name}: expected a whole number >= {least}, got {n!r}")
        if not (isinstance(threshold_n, (int, float, np.floating)) and threshold_n > 0):
            raise LegConfigError(f"threshold_n: expected > 0 N, got {threshold_n!r}")
        lag = _lag_frames(lag_frames, lag_ms, float(rate_hz))
        self.stage = stage
        self.rate_hz = float(rate_hz)
        self.n_markers, self.n_plates = int(n_markers), int(n_plates)
        self.threshold_n = float(threshold_n)
        n_m, n_p = 3 * self.n_markers, max(9 * self.n_plates, 1)
        self.compensate_delay = bool(compensate_delay) and stage == "causal"
        """causal: the plates lined up with the markers and each output dated by the markers' group
        delay (``causal_delays``); False: the causal stage uncompensated (for comparison)."""
        self._plate_delay: DelayLine | None = None
        self._raw_in: deque[tuple[Array, Array]] | None = None
        self._mf: FixedLagSmoother | CausalButterworth | _Identity
        self._pf: FixedLagSmoother | CausalButterworth | _Identity
        delay = 0
        if stage == "fixed_lag":
            self._mf = FixedLagSmoother(n_m, rate_hz, marker_cutoff_hz, lag)
            self._pf = FixedLagSmoother(n_p, rate_hz, force_cutoff_hz, lag)
            delay = lag
        elif stage == "causal":
            self._mf = CausalButterworth(n_m, rate_hz, marker_cutoff_hz)
            self._pf = CausalButterworth(n_p, rate_hz, force_cutoff_hz)
            if self.compensate_delay:
                delay, plate_delay = causal_delays(self.rate_hz, marker_cutoff_hz, force_cutoff_hz)
                self._plate_delay = DelayLine(n_p, delay - plate_delay)
                self._raw_in = deque(maxlen=delay + 1)  # the latest inputs, for the end of a stream
        else:
            self._mf = self._pf = _Identity()
        self.delay_frames = delay
        """Frames between the newest input and the input frame an output describes (fixed_lag: the
        lag; causal: the markers' group delay in whole frames, 0 uncompensated; none: 0)."""
        self.smoother_lag_frames = lag if stage == "fixed_lag" else 0
        """The fixed-lag smoother's lag (frames), 0 in other stages."""
        self.padlen = int(getattr(self._mf, "padlen", 0))
        """The smoother's odd-extension padding (frames; ``settle_frames``), 0 in other stages."""
        self.residual_delay_s = ((group_delay_frames(self.rate_hz, marker_cutoff_hz) - delay) / self.rate_hz
                                 if stage == "causal" else 0.0)
        """How much older (s) the state the filtered markers describe is than their frame's time:
        the causal filter's group delay less ``delay_frames``, 0 in other stages."""
        self._max_period_s = GAP_STEP / self.rate_hz  # a longer step between frame times restarts the stream
        self._times: deque[float] = deque(maxlen=delay + 3)
        self._screened: deque[bool] = deque(maxlen=delay + 3)
        self.screen = FrameScreen()
        """Counts, per kind, of the frames with a value removed (``core.screen``)."""
        self.restarts = 0
        """Restarts of the stream: steps in the frame times (more than ``GAP_STEP`` periods) and marker
        jumps (``jumps``)."""
        self.jump_bound_m = jump_bound_m(self.rate_hz)
        """A marker step between consecutive frames beyond this (m) is a seam (``core.jumps``)."""
        self.jumps = 0
        """Restarts at a marker jump (``core.jumps``: a step beyond ``jump_bound_m``), within ``restarts``."""
        self._last_markers: Array | None = None
        self.frames_in = 0
        self.frames_out = 0
        self.frames_dropped = 0
        """Frames a ``reset`` dropped before they came out (``flush`` gives them instead)."""

    @property
    def lag_s(self) -> float:
        """How far an output is behind the newest input, s: ``delay_frames / rate_hz``."""
        return self.delay_frames / self.rate_hz

    @property
    def pending(self) -> int:
        """Frames pushed that have not come out yet (``flush`` gives them)."""
        return self.frames_in - self.frames_out - self.frames_dropped

    def plate_input(self, plates: Array | None) -> tuple[Array, bool]:
        """What the filters take of one frame's plates (P, 9) (``plate_filter_input``: (P * 9,);
        (1,) zeros without plates; NaN for ``None``, plates not known), screened (True when a
        plate's values were removed; counted in ``screen``)."""
        p = self._plate_array(plates)
        if p is None:
            return (np.zeros(1) if self.n_plates == 0 else np.full(9 * self.n_plates, np.nan)), False
        screened = self.screen.plates(p, self.threshold_n)
        return plate_filter_input(p, self.threshold_n), screened

    def _plate_array(self, plates: Array | None) -> Array | None:
        """A copy of one frame's plates (P, 9), or None (no plates, or not known)."""
        if self.n_plates == 0 or plates is None:
            return None
        p = np.array(plates, dtype=float)
        if p.shape != (self.n_plates, 9):
            raise LegConfigError(f"plates: expected shape ({self.n_plates}, 9) (force, COP, free moment), "
                                 f"got {p.shape}")
        return p

    def push(self, time_s: float, markers_m: Array, plates: Array | None = None) -> StagePush:
        """Take one frame: its capture time (s), ``markers_m`` (M, 3) m (NaN when occluded),
        ``plates`` (P, 9) force N, COP m, free moment N·m, lab frame (NaN or None when unknown).
        Returns the frames it completes (``StagePush``). The inputs are copied, not changed."""
        x = np.array(markers_m, dtype=float).reshape(-1)
        if x.size != 3 * self.n_markers:
            raise LegConfigError(f"markers: expected ({self.n_markers}, 3), got {np.shape(markers_m)}")
        p = self._plate_array(plates)
        t = float(time_s)
        m = x.reshape(-1, 3)
        screened = self.screen.markers(m)
        if p is None:
            plate_in, plate_screened = self.plate_input(None)
        else:
            plate_screened = self.screen.plates(p, self.threshold_n)
            plate_in = plate_filter_input(p, self.threshold_n)
        screened = screened or plate_screened
        ended: list[FilteredFrame] = []
        going = bool(self._times)  # a stream is under way (not its first frame, nor the first after a flush)
        restarted = going and not 0.0 < t - self._times[-1] <= self._max_period_s
        if going and not restarted and self._last_markers is not None and jumped(self._last_markers, m,
                                                                                 self.jump_bound_m):
            restarted = True  # a seam: the markers jumped further than walking moves them in a frame
            self.jumps += 1
        if restarted:
            self.restarts += 1
            ended = self.flush()
        self._last_markers = m
        self.frames_in += 1
        self._times.append(t)
        self._screened.append(screened)
        if self._raw_in is not None:
            self._raw_in.append((x, plate_in))
        return StagePush(m, screened, restarted, ended, self._filtered(x, plate_in, 0))

    def _filtered(self, x: Array, plate_in: Array, ahead: int) -> list[FilteredFrame]:
        """One sample through the filters and, once the stage's delay has passed, the frame it
        describes; ``ahead``: samples of the stream's end extension (``flush``) already fed
        after the newest input."""
        mk = self._mf.step(x)
        pl = self._pf.step(plate_in)
        delay = self.delay_frames - ahead  # frames between the newest input and the described one
        if self._plate_delay is not None:  # the plates' (shorter) group delay made up to the markers'
            assert self._raw_in is not None  # kept whenever the plates are delayed
            pl = self._plate_delay.step(pl)
            if len(self._raw_in) > delay:
                # a plate value unknown as it came in is unknown in the frame it describes (a NaN passes the
                # filter at once, its values with the group delay)
                pl = np.where(np.isnan(self._raw_in[-1 - delay][1]), np.nan, pl)
        if len(self._times) <= delay:
            return []
        return [self._out(self.frames_in - 1 - delay, self._times[-1 - delay], mk, pl, self._screened[-1 - delay])]

    def _out(self, index: int, time_s: float, mk: Array, pl: Array, screened: bool) -> FilteredFrame:
        self.frames_out += 1
        return FilteredFrame(index, time_s, mk.reshape(-1, 3), pl[:9 * self.n_plates].reshape(self.n_plates, 9),
                             screened)

    def flush(self) -> list[FilteredFrame]:
        """End the stream: every frame still held, oldest first (fixed_lag: the smoother takes the
        newest sample as the end of the signal; causal, compensated: the inputs continued by
        their odd extension about the newest sample, about the stream's first where it is
        shorter, through the filters for the frames its delay holds). Then a new stream starts
        at the next ``push`` (frame indices go on)."""
        out: list[FilteredFrame] = []
        if isinstance(self._mf, FixedLagSmoother) and isinstance(self._pf, FixedLagSmoother) and self._mf.frames_seen:
            lag = self._mf.lag_frames
            mks, pls = self._mf.tail(), self._pf.tail()
            times, screened = list(self._times), list(self._screened)
            for j in range(max(0, lag - self._mf.frames_seen), lag):
                out.append(self._out(self.frames_in - lag + j, times[j - lag], mks[j], pls[j], screened[j - lag]))
        elif self._raw_in:
            raw = list(self._raw_in)
            newest_m, newest_p = raw[-1]
            for i in range(1, self.delay_frames + 1):
                back_m, back_p = raw[max(len(raw) - 1 - i, 0)]
                out += self._filtered(2.0 * newest_m - back_m, 2.0 * newest_p - back_p, i)
        self.reset()
        return out

    def reset(self) -> None:
        """Forget the stream (filters, delays, the latest times); the frames still held are
        dropped (counted in ``frames_dropped``); counters stay."""
        for f in (self._mf, self._pf, self._plate_delay):
            if f is not None:
                f.reset()
        self._times.clear()
        self._last_markers = None
        self._screened.clear()
        if self._raw_in is not None:
            self._raw_in.clear()
        self.frames_dropped += self.pending


class LegProcessor:
    """One leg, frame by frame (see the module docstring).

    ``n_plates`` plates come with every frame; ``plate_outlines`` (P entries of (4, 3) corners
    in m, or None) let a planted foot that covers a plate count as on it even with the COP
    between both feet (a plate without an outline uses the COP distance alone).

    ``stage`` (``STAGES``); the fixed-lag smoother's lag as ``lag_frames`` or as ``lag_ms``
    (``filters.lag_frames_for`` at ``rate_hz``; default ``DEFAULT_LAG_MS``); ``compensate_delay``
    (causal only; False: the causal stage without its group delay compensated, for comparison).
    What a consumer reads: ``lag_frames`` / ``lag_s`` (how far behind the newest input an output
    is; its ``LegFrame.frame`` / ``time_s`` are the described frame's), ``residual_delay_s``,
    ``derivative_delay_frames``, ``settle_frames``, ``frames_skipped``, ``counts``."""

    def __init__(self, calibration: Calibration, *, rate_hz: float, stage: str = "fixed_lag",
                 lag_frames: int | None = None, lag_ms: float | None = None,
                 n_plates: int = 0, plate_outlines: list[Array | None] | None = None,
                 options: LegOptions | None = None, upstream_settle_frames: int | None = None,
                 compensate_delay: bool = True) -> None:
        if stage not in STAGES:
            raise LegConfigError(f"stage: expected one of {STAGES}, got {stage!r}")
        if not (isinstance(rate_hz, (int, float, np.floating)) and rate_hz > 0):
            raise LegConfigError(f"rate_hz: expected a positive frame rate, got {rate_hz!r}")
        lag = _lag_frames(lag_frames, lag_ms, float(rate_hz))
        if isinstance(n_plates, bool) or not isinstance(n_plates, (int, np.integer)) or n_plates < 0:
            raise LegConfigError(f"n_plates: expected a whole number >= 0, got {n_plates!r}")
        self.options = options or LegOptions()
        if not self.options.contact_threshold_n > 0:
            raise LegConfigError(f"contact_threshold_n: expected > 0 N, got {self.options.contact_threshold_n!r}")
        self.calibration = calibration
        self.side = calibration.anthropometry.subject.side
        self.model = LegFootModel(calibration.anthropometry)
        # each frame from the closed-form forward kinematics of its drivers: measured faster than the previous
        # frame's extrapolation (fewer Newton steps), and a frame's answer does not depend on the frames before it
        self.solver = InverseDynamicsSolver(self.model, warm_start="forward_kinematics")
        self.rate_hz = float(rate_hz)
        self.stage = stage
        self.n_plates = int(n_plates)
        self.threshold_n = float(self.options.contact_threshold_n)
        o = self.options
        # none, controller: no filter; zero_phase filters the whole trial in run_trial, then pushes it through
        self.filter_stage = FilterStage(2 * len(PROTOCOL_MARKERS), self.n_plates, rate_hz=self.rate_hz,
                                        stage=stage if stage in ("fixed_lag", "causal") else "none", lag_frames=lag,
                                        marker_cutoff_hz=o.marker_cutoff_hz, force_cutoff_hz=o.force_cutoff_hz,
                                        threshold_n=self.threshold_n, compensate_delay=compensate_delay)
        """Both legs' markers and every plate, screened and filtered (``FilterStage``)."""
        self.compensate_delay = self.filter_stage.compensate_delay
        """The causal stage lines its plates up with its markers and dates its outputs by the markers'
        group delay (``causal_delays``); False gives the causal stage as it was (for comparison)."""
        self._deriv_filter: CausalButterworth | None = None
        if stage == "controller":  # velocities and accelerations from causally filtered markers of this leg
            self._deriv_filter = CausalButterworth(3 * len(PROTOCOL_MARKERS), rate_hz, o.marker_cutoff_hz)
        marker_delay = self.filter_stage.delay_frames  # between the newest input and the state the markers describe
        self.lag_frames = marker_delay + (0 if stage == "controller" else 1)
        """Frames between the newest input and the input frame an output describes (``LegFrame.frame``,
        whose capture time ``LegFrame.time_s`` is): the filter's delay plus the central differences' frame
        (fixed_lag: lag + 1; causal: the markers' group delay in frames + 1, or 1 without
        ``compensate_delay``; none: 1; controller: 0)."""
        self.smoother_lag_frames = self.filter_stage.smoother_lag_frames
        """The fixed-lag smoother's lag (frames; ``lag_frames`` or ``lag_ms`` at the rate), 0 in other stages."""
        self.derivative_delay_frames = (int(round(group_delay_frames(self.rate_hz, o.marker_cutoff_hz))) + 1
                                        if stage == "controller" else 0)
        """controller: how much older (frames) the state of the velocities and accelerations is than the
        frame (the causal filter's group delay + the central difference's frame); 0 in other stages."""
        self.residual_delay_s = self.filter_stage.residual_delay_s
        """How much older (s) the state the filtered markers describe is than the output's ``time_s``: the
        causal filter's group delay (its rounding to whole frames when compensated), 0 in other stages."""
        if stage == "none":  # the upstream filter's restarts show as gaps in its outputs
            up = (settle_frames("causal", rate_hz, o.marker_cutoff_hz, 0, 0) if upstream_settle_frames is None
                  else upstream_settle_frames)
            if isinstance(up, bool) or not isinstance(up, (int, np.integer)) or up < 0:
                raise LegConfigError(f"upstream_settle_frames: expected a whole number >= 0, got {up!r}")
            self.settle_frames = int(up)
        else:
            self.settle_frames = settle_frames(stage, rate_hz, o.marker_cutoff_hz, lag, self.filter_stage.padlen)
        """Frames after a restart of the estimates that get no kinetics (``settle_frames``;
        stage ``none``: the upstream filter's, ``upstream_settle_frames``, by default as if causal)."""
        self._settle_left = 0
        self._times: deque[float] = deque(maxlen=3)
        """The latest input frames' times (the controller's derivatives)."""
        self._faults: dict[int, bool] = {}
        """Input frame -> its raw markers have a rigid-segment fault, until the frame comes out of the filter stage."""
        self._trial_frames = 0
        """Frames ``run_trial`` took at once (zero_phase), past the filter stage: frame numbers go on after them."""
        self._window: deque[_Entry] = deque(maxlen=4)
        self._rows3, self._rows4 = np.empty((3, 19)), np.empty((4, 19))  # driver rows of a derivative stencil
        self._deriv_rows: deque[Array | None] = deque(maxlen=3)
        """controller: driver rows of the causally filtered markers of the latest frames."""
        self._emitted_first = False
        # driver kernel inputs: each model vector as (marker frame, its coordinates in that frame's reference pose)
        self._side_sign = float(side_sign(self.side))
        self._other_sign = -self._side_sign
        self._ref_phi = raw_driver_angles(self.model, {b: np.eye(3)[None] for b in calibration.body_frame})[0]
        self.angle_offset = angle_zero_offset(self.model, calibration)
        """(7,) rad added to the model's angles to report them from the calibration's zero."""
        ref = self.model.reference_slots
        fidx = {f: i for i, f in enumerate(SEGMENT_FRAMES)}
        self._vec_frame = np.array([fidx[calibration.body_frame[b]] for b, _ in _VECTORS], dtype=np.int64)
        self._vec_local = np.array([
            calibration.reference_frames[calibration.body_frame[b]].T
            @ (ref[v] if isinstance(v, str) else ref[v[0]] - ref[v[1]]) for b, v in _VECTORS])
        self._needed = np.array([f in calibration.body_frame.values() for f in SEGMENT_FRAMES])
        self._sign = np.ascontiguousarray(self.model.anatomical_sign, dtype=float)
        self._mtp_fixed = calibration.body_frame["toes"] != "toes"
        self._driver_tables = packed(StreamDriverTables(self._side_sign, self._vec_frame, self._vec_local, self._needed,
                                                        self._ref_phi, self._sign, self._mtp_fixed))
        # plates
        self._states = np.full(self.n_plates, -1, dtype=np.int64)  # foot holding each plate: 0 this, 1 the other
        self._rank = np.array([0, 1] if self.side < ("left" if self.side == "right" else "right") else [1, 0],
                              dtype=np.int64)  # ties between the feet go by side name, as in assign_plates
        self._owned = np.zeros(self.n_plates, dtype=np.bool_)
        self._contact_codes = np.zeros(7, dtype=np.int64)  # ``_contact_frame``'s
        self._outline_xy = np.full((max(self.n_plates, 1), 4, 2), np.nan)
        self._outline_n = np.zeros(max(self.n_plates, 1), dtype=np.int64)
        self.set_plate_outlines(plate_outlines)
        # floors under the sole markers (contact.planted): reference-pose heights, then running minima
        ref_heights = calibration.sole_heights_m
        self._floor_seed = np.array([ref_heights.get(m, np.nan) for m in SOLE_CONTACT_MARKERS]) \
            if ref_heights else np.full(len(SOLE_CONTACT_MARKERS), np.nan)
        self._floor_seed_outline = np.full(len(SOLE_MARKERS), np.nan)
        for i, m in enumerate(SOLE_MARKERS):
            if ref_heights and m in ref_heights:
                self._floor_seed_outline[i] = ref_heights[m]
        self._floor = np.full(len(SOLE_CONTACT_MARKERS), np.inf)
        self._floor_outline = np.full((2, len(SOLE_MARKERS)), np.inf)
        self._rigid = rigid_reference(calibration.reference_markers_m, self.side) \
            if calibration.reference_markers_m else None
        self._rigid_args = None if self._rigid is None else packed(self._rigid)
        self._departures = np.empty(len(PROTOCOL_MARKERS))
        self._fault_support = int(math.ceil(self.rate_hz / self.options.marker_cutoff_hz)) + self.lag_frames
        """Frames around a raw marker fault whose filtered markers may carry it (about the filter's
        impulse response, 1 / cutoff either side, plus the stage's lag)."""
        self._recent_faults: deque[int] = deque(maxlen=64)
        """Input frames of the latest raw marker faults (known as they come in, ahead of the output)."""
        self.frames_out = 0
        self.frames_without_kinetics = 0
        self.frames_skipped = 0
        """Frames that came out unsolved because they were pushed with ``solve=False``."""
        self.counts: dict[int, int] = {bit: 0 for bit in REASONS}
        self.reset()

    @property
    def frames_in(self) -> int:
        """Input frames taken so far (pushed, and whole trials of ``run_trial``)."""
        return self.filter_stage.frames_in + self._trial_frames

    @property
    def screen(self) -> FrameScreen:
        """Counts, per kind, of the frames with a value removed (``core.screen``; the filter stage's)."""
        return self.filter_stage.screen

    @property
    def restarts(self) -> int:
        """Steps in the frame times (more than ``GAP_STEP`` periods) after which the stream restarted."""
        return self.filter_stage.restarts

    @property
    def lag_s(self) -> float:
        """Delay of the outputs behind the inputs, s: ``lag_frames / rate_hz``, from the newest input
        frame's capture to that of the frame an output describes (causal without
        ``compensate_delay``: the state is older still by ``residual_delay_s``)."""
        return self.lag_frames / self.rate_hz

    def set_plate_outlines(self, plate_outlines: list[Array | None] | None) -> None:
        """The plates' outlines (P entries of (4, 3) corners, m, lab frame, or None each)."""
        outlines = list(plate_outlines) if plate_outlines is not None else [None] * self.n_plates
        if len(outlines) != self.n_plates:
            raise LegConfigError(f"plate_outlines: expected {self.n_plates} entries, got {len(outlines)}")
        self._outline_xy[...] = np.nan
        self._outline_n[...] = 0
        for i, c in enumerate(outlines):
            poly = _outline(c)
            if poly is not None:
                self._outline_xy[i, :len(poly)] = poly
                self._outline_n[i] = len(poly)

    # ------------------------------------------------------------------ streaming API
    def push(self, time_s: float, own_m: Array, other_m: Array | None = None,
             plates: Array | None = None, *, solve: bool = True) -> LegFrame | None:
        """Take one frame: ``own_m`` and ``other_m`` (13, 3) in ``PROTOCOL_MARKERS`` order (NaN
        when occluded; ``other_m`` None when the other leg is not tracked), ``plates`` (P, 9)
        each plate's force (N), COP (m), free moment (N·m), lab frame, NaN when unknown.
        Returns the estimate of the frame ``lag_frames`` back (``LegFrame.frame``), or None while
        the pipeline fills. ``solve=False``: every stateful rule advances (filters, derivative
        window, plate owners, floors, settling, the restart rule) but the inverse dynamics of the
        frame that comes out is skipped (``result`` None, flagged ``QUALITY_NOT_REQUESTED``,
        counted in ``frames_skipped``): a consumer that is behind pushes the frames it will not
        publish cheaply and solves the newest; a solved frame equals the one of a stream solved
        throughout."""
        out = self._push(time_s, own_m, other_m, plates, False, solve)
        return out[-1] if out else None

    def push_all(self, time_s: float, own_m: Array, other_m: Array | None = None,
                 plates: Array | None = None, *, solve: bool = True) -> list[LegFrame]:
        """``push`` that also returns the stream's first frame: every input frame comes out of
        ``push_all`` + ``flush``, in order."""
        return self._push(time_s, own_m, other_m, plates, True, solve)

    def _push(self, time_s: float, own_m: Array, other_m: Array | None, plates: Array | None,
              first: bool, solve: bool = True) -> list[LegFrame]:
        own = np.asarray(own_m, dtype=float).reshape(-1)
        other = np.full(39, np.nan) if other_m is None else np.asarray(other_m, dtype=float).reshape(-1)
        if own.shape != (39,) or other.shape != (39,):
            raise LegConfigError(f"markers: expected (13, 3) per leg, got {np.shape(own_m)} and "
                                 f"{() if other_m is None else np.shape(other_m)}")
        step = self.filter_stage.push(time_s, np.concatenate([own, other]), plates)
        # after a step in the frame times (frames lost, or the clock stepped) the filter stage ended its stream
        # there, as the derivatives and rules do now, and started a new one with this frame
        out = self._end_stream(step.ended, solve) if step.restarted else []
        self._times.append(float(time_s))
        frame = self.frames_in - 1
        markers = step.markers_m  # as screened
        fault = self._rigid_args is not None and _rigid_fault(markers[:13], self._rigid_args, self._departures)
        self._faults[frame] = fault
        if fault:
            self._recent_faults.append(frame)
        if self._deriv_filter is not None:
            self._controller_derivatives(markers)
        for f in step.frames:
            self._add_filtered(f)
            out += self._due(first, solve)
        return out

    def _add_filtered(self, f: FilteredFrame) -> None:
        """A frame out of the filter stage into the derivative window."""
        frame = f.index + self._trial_frames
        self._add(frame, f.time_s, f.markers_m[:13], f.markers_m[13:], f.plates, self._faults.pop(frame, False),
                  f.screened)

    def _controller_derivatives(self, both: Array) -> None:
        """controller: this leg's markers (of both legs' (26, 3)) through the causal filter, their
        driver row kept for the velocities and accelerations (``_due``)."""
        assert self._deriv_filter is not None  # called for the controller stage only, which has one
        own = self._deriv_filter.step(both[:13].reshape(-1))
        self._deriv_rows.append(self._drivers_of(own.reshape(13, 3)))

    def _due(self, first: bool, solve: bool = True) -> list[LegFrame]:
        """The frames the window completes: its middle one (central differences) and, once per
        stream, with ``first``, the stream's first frame (one-sided); controller: its newest."""
        w = len(self._window)
        if self.stage == "controller":
            return [self._solve(w - 1, _NEWEST, solve)]
        if w < 3:
            return []
        out = []
        if not self._emitted_first:
            self._emitted_first = True
            if first:
                out.append(self._solve(w - 3, 4, solve))
        out.append(self._solve(w - 2, 0, solve))
        return out

    def _add(self, frame: int, time_s: float, own: Array, other: Array, plates: Array, raw_fault: bool,
             screened: bool = False) -> None:
        """Frame ``frame`` (filtered markers of this and the other leg (13, 3), plates (P, 9)) into the
        derivative window."""
        row = self._drivers_of(own)
        settling = False
        if row is None:  # a gap in the markers the drivers need: the estimates restart after it
            self._settle_left = self.settle_frames
        elif self._settle_left > 0:
            self._settle_left -= 1
            settling = True
        self._window.append(_Entry(frame, time_s, own, other, plates, row, raw_fault, screened, settling))

    def flush(self) -> list[LegFrame]:
        """End the stream: the estimates of every frame still held, oldest first (fixed_lag: the
        smoother takes the newest sample as the end of the signal, as ``zero_phase`` ends a
        trial; causal: the inputs are continued by their odd extension about the newest sample
        (as ``zero_phase`` pads a trial's end) through the filters for the frames its delay
        holds; every stage: the last frame with one-sided differences). Then a new stream starts
        at the next ``push`` (filters, windows, warm start, plate owners and floors reset; frame
        numbers go on)."""
        return self._end_stream(self.filter_stage.flush(), True)

    def _end_stream(self, held: list[FilteredFrame], solve: bool) -> list[LegFrame]:
        """The frames the filter stage still held (its ``flush``, or a restart), then the last with
        one-sided differences; the stream's state reset (the filter stage has reset itself)."""
        out: list[LegFrame] = []
        for f in held:
            self._add_filtered(f)
            out += self._due(True, solve)
        w = len(self._window)
        if w >= 3 and self.stage != "controller":
            out.append(self._solve(w - 1, 1 if w == 4 else 3, solve))
        elif self.stage != "controller":  # a stream of 1 or 2 frames (between two restarts): too short to estimate
            out += [self._unestimated(e) for e in self._window]
        self._reset_stream()
        return out

    def _unestimated(self, e: _Entry) -> LegFrame:
        """A frame of a stream too short for its derivatives (1 or 2 frames, as between a marker jump
        and the jump back): it comes out, without drivers or kinetics, flagged settling."""
        self.frames_out += 1
        self.frames_without_kinetics += 1
        self.counts[QUALITY_SETTLING] += 1
        quality = QUALITY_SETTLING | (QUALITY_IMPLAUSIBLE_INPUT if e.screened else 0)
        if e.screened:
            self.counts[QUALITY_IMPLAUSIBLE_INPUT] += 1
        foot = np.full(9, np.nan)  # not estimated: unknown
        return LegFrame(e.time_s, e.frame, e.own, None, None, None, None, foot, False, -1, 0, "", False, quality)

    def reset(self) -> None:
        """Forget the stream (filters, windows, warm start, plate owners, floors); counters stay."""
        self.filter_stage.reset()
        self._reset_stream()

    def _reset_stream(self) -> None:
        """``reset`` but for the filter stage."""
        if self._deriv_filter is not None:
            self._deriv_filter.reset()
        self._times.clear()
        self._faults.clear()
        self._recent_faults.clear()
        self._deriv_rows.clear()
        self._settle_left = self.settle_frames  # a stream's start is a restart of the estimates
        self._window.clear()
        self.solver.reset()
        self._states[...] = -1
        self._floor[...] = np.where(np.isfinite(self._floor_seed), self._floor_seed, np.inf)
        self._floor_outline[0] = np.where(np.isfinite(self._floor_seed_outline), self._floor_seed_outline, np.inf)
        self._floor_outline[1] = np.inf  # the other leg's reference heights are not known here
        self._emitted_first = False

    def warnings(self, source: str = "") -> list[InputWarning]:
        """What the frames so far flag (``WARNING_OF``), as ``guards.InputWarning``: a count of
        frames per cause that a user should know about."""
        where = f"{source}: " if source else ""
        out = []
        for bit, (code, text) in WARNING_OF.items():
            k = self.counts[bit]
            if k:
                out.append(InputWarning(code, f"{where}{k} of {self.frames_out} frames {text} ({self.side} leg)"))
        jumps = self.filter_stage.jumps
        if jumps:
            out.append(InputWarning("marker_jump", f"{where}{jumps} marker jump{'s' if jumps > 1 else ''} of more than "
                                                   f"{self.filter_stage.jump_bound_m:g} m between two frames (a seam: "
                                                   f"a recording looped or joined to another): the estimates "
                                                   f"restart there ({self.side} leg)"))
        return out

    # ------------------------------------------------------------------ whole trial
    def run_trial(self, time_s: Array, own_m: Array, other_m: Array | None = None,
                  plates: Array | None = None) -> list[LegFrame]:
        """A whole trial at once: ``own_m``/``other_m`` (n, 13, 3), ``plates`` (n, P, 9). With the
        ``zero_phase`` stage the markers and plates are filtered forward-backward over the whole
        trial (``zero_phase``, gap-aware) and every frame then goes through the per-frame steps;
        other stages stream the trial. Returns every frame, in order (:meth:`iter_trial` as a list)."""
        return list(self.iter_trial(time_s, own_m, other_m, plates))

    def iter_trial(self, time_s: Array, own_m: Array, other_m: Array | None = None,
                   plates: Array | None = None) -> Iterator[LegFrame]:
        """:meth:`run_trial`'s frames one by one as they are solved, so that a caller keeping only
        columns of them (``pipeline.process_trial``) never holds every frame's objects at once
        (about 4 kB a frame more at the peak: 0.7 GB for a 10-minute 300 Hz trial)."""
        t = np.asarray(time_s, dtype=float)
        n = t.size
        own = np.asarray(own_m, dtype=float)
        other = np.full((n, 13, 3), np.nan) if other_m is None else np.asarray(other_m, dtype=float)
        if own.shape != (n, 13, 3) or other.shape != (n, 13, 3):
            raise LegConfigError(f"markers: expected ({n}, 13, 3) per leg, got {own.shape} and {other.shape}")
        pl = np.full((n, self.n_plates, 9), np.nan) if plates is None else np.asarray(plates, dtype=float)
        if pl.shape != (n, self.n_plates, 9):
            raise LegConfigError(f"plates: expected ({n}, {self.n_plates}, 9), got {pl.shape}")
        if self.stage == "zero_phase":
            both = np.concatenate([own.reshape(n, -1), other.reshape(n, -1)], axis=1).reshape(n, 26, 3)
            screened = np.fromiter((self.screen.markers(both[k]) for k in range(n)), dtype=bool, count=n)
            if self.n_plates:
                # filled in place: a list of every frame's (input, screened) was ~0.3 kB a frame more
                pin = np.empty((n, 9 * self.n_plates))
                for k in range(n):
                    pin[k], plate_screened = self.filter_stage.plate_input(pl[k])
                    screened[k] |= plate_screened
            else:
                pin = np.zeros((n, 1))
            # a seam (core.jumps) ends one part of the trial and starts the next, each filtered on its own, as
            # a stream restarts there
            seams = jump_frames(both, self.filter_stage.jump_bound_m)
            self.filter_stage.jumps += len(seams)
            self.filter_stage.restarts += len(seams)
            self._trial_frames += n
            bounds = [0, *seams, n]
            for i, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])):
                if i:
                    yield from self._end_stream([], True)
                yield from self._zero_phase_part(a, t[a:b], both[a:b], pin[a:b], screened[a:b])
        else:
            for k in range(n):
                yield from self._push(float(t[k]), own[k], other[k], pl[k], True)
        yield from self.flush()

    def _zero_phase_part(self, start: int, t: Array, both: Array, pin: Array, screened: NDArray[np.bool_]
                         ) -> Iterator[LegFrame]:
        """``run_trial``'s zero_phase stage over one part of a trial without a seam: its frames
        ``start`` .. ``start + len(t) - 1``, both legs' screened markers ``both`` (k, 26, 3), the
        plates' filter input ``pin`` (k, P * 9), which frames were screened; filtered forward-
        backward over the part and pushed through the per-frame steps; yields the frames as they are due."""
        o = self.options
        n = t.size
        mk, _ = zero_phase(both.reshape(n, -1), self.rate_hz, o.marker_cutoff_hz)
        mk = mk.reshape(n, 2, 13, 3)
        pf, _ = zero_phase(pin, self.rate_hz, o.force_cutoff_hz)
        own = both[:, :13]
        raw = np.array([self._rigid_args is not None and _rigid_fault(own[k], self._rigid_args, self._departures)
                        for k in range(n)], dtype=bool)
        ahead = iter(np.flatnonzero(raw).tolist() + [n + self._fault_support + 1])
        nxt = next(ahead)
        for k in range(n):
            while nxt <= k + self._fault_support:  # faults become known ahead of the frames they smear into
                self._recent_faults.append(start + nxt)
                nxt = next(ahead)
            self._add(start + k, float(t[k]), mk[k, 0], mk[k, 1], pf[k, :9 * self.n_plates].reshape(self.n_plates, 9),
                      bool(raw[k]), bool(screened[k]))
            yield from self._due(True)

    # ------------------------------------------------------------------ per frame
    def _drivers_of(self, markers: Array) -> Array | None:
        """Driver row of one frame of filtered markers (13, 3): angles (7, rad), knee point
        (3, m), leg frame (9, row-major); None where a needed marker frame is missing."""
        row = np.empty(19)
        leg = np.empty((3, 3))
        if not stream_kernels.stream_drivers(markers, self._driver_tables, row[:7], row[7:10], leg):
            return None
        row[10:] = leg.reshape(9)
        return row

    def _solve(self, i: int, kind: int, solve: bool = True) -> LegFrame:
        """Kinetics of window entry ``i`` (kind: the derivative stencil of
        ``kernels.streaming.window_derivatives``; 0 = central around entry i; ``_NEWEST``: the
        controller's newest entry, its velocities and accelerations from the causal rows)."""
        win = list(self._window)
        cur = win[i]
        if kind == _NEWEST:
            rows = [cur]
            before, after = (win[i - 1], cur) if i > 0 else (cur, cur)
        elif kind == 0:
            rows = win[i - 1:i + 2]
        else:
            rows = {1: win[i - 3:i + 1], 2: win[i:i + 4], 3: win[i - 2:i + 1], 4: win[i:i + 3]}[kind]
        if kind == _NEWEST:
            pass
        elif kind == 0:
            before, after = rows[0], rows[2]
        else:
            k = (1, 3, 0, 2, 0)[kind]
            before, after = (rows[k], rows[k + 1]) if k == 0 else (rows[k - 1], rows[k])
        span = after.time_s - before.time_s
        if span <= 0.0:  # a stream's first frame: no speed known, taken as at rest
            span = 1.0 / self.rate_hz
        self.frames_out += 1
        quality = 0
        drivers = None
        if any(e.row is None for e in rows):
            quality |= QUALITY_MISSING_MARKERS
        elif kind == _NEWEST:
            assert cur.row is not None  # no row is missing here
            drivers, known = self._newest_drivers(cur.row)
            if not known:  # right after a (re)start: the causal rows' window is not full yet
                quality |= QUALITY_SETTLING
        else:
            h = (rows[2].time_s - rows[0].time_s) if kind == 0 else (rows[-1].time_s - rows[0].time_s) / (len(rows) - 1)
            r = self._rows3 if len(rows) == 3 else self._rows4
            for j, e in enumerate(rows):
                r[j] = e.row
            vel, acc, omega, alpha = np.empty(19), np.empty(19), np.empty(3), np.empty(3)
            stream_kernels.window_derivatives(r, kind, h, vel, acc, omega, alpha)
            row = cur.row
            assert row is not None  # no row is missing here
            drivers = DriverSample(row[:7].copy(), vel[:7], acc[:7], row[7:10].copy(), vel[7:10], acc[7:10],
                                   row[10:19:3].copy(), row[11:19:3].copy(), omega, alpha)
        # a marker fault as the frame came in, or left in the filtered frame: the filter spreads a swap over
        # its neighbours (their kinematics are off too), so near a raw fault the filtered frame is checked too
        if cur.screened:
            quality |= QUALITY_IMPLAUSIBLE_INPUT
        if cur.settling:
            quality |= QUALITY_SETTLING
        if cur.raw_fault:
            quality |= QUALITY_RIGID_FAULT
        elif (self._rigid_args is not None and self.stage not in ("none", "controller")
              and any(abs(f - cur.frame) <= self._fault_support for f in self._recent_faults)
              and _rigid_fault(cur.own, self._rigid_args, self._departures)):
            quality |= QUALITY_RIGID_FAULT
        # planted: this foot at rest on the ground; both feet on a plate (a faster limit)
        foot = np.empty(9)
        codes = self._contact_codes
        _contact_frame(cur.own, cur.other, before.own, after.own, before.other, after.other, span, self._floor,
                       cur.plates, self.n_plates > 0, self._outline_xy, self._outline_n, self._states, self._rank,
                       self._floor_outline, self.threshold_n, self._owned, foot, codes)
        on_ground, shared, unknown = bool(codes[0]), bool(codes[1] & 1), bool(codes[1] & 2)
        summed, plate_index = int(codes[2]), int(codes[3])
        if summed > 1:  # several plates under this foot: their wrenches combined, then the contact rule
            sel = cur.plates[self._owned]
            f, c, m = combine_wrenches(sel[:, None, 0:3], sel[:, None, 3:6], np.nan_to_num(sel[:, None, 6:9]))
            foot[0:3], foot[3:6], foot[6:9] = f[0], c[0], m[0]
            _foot_contact(foot, cur.own, self.threshold_n, codes)
        if shared:
            quality |= QUALITY_SHARED_PLATE
        if unknown:
            quality |= QUALITY_LOAD_UNKNOWN
        contact = bool(codes[4])
        body = ""
        load = None
        if contact:
            if codes[5]:
                quality |= QUALITY_COP_OUTSIDE_FOOT
            body = _BODIES[codes[6]]
            if not body:
                quality |= QUALITY_MISSING_MARKERS
            load = ExternalLoad(body, foot[0:3].copy(), foot[3:6].copy(), foot[6:9].copy()) if body else None
        elif on_ground and not (shared or unknown):
            quality |= QUALITY_UNMEASURED_CONTACT
        if not contact:
            foot[3:6] = np.nan
        result = None
        if quality & NO_KINETICS or drivers is None:
            self.frames_without_kinetics += 1
            for bit in REASONS:
                if quality & bit:
                    self.counts[bit] += 1
            self.solver.reset()  # the next solved frame is not the successor of the last one
            load = None
        elif not solve:
            quality |= QUALITY_NOT_REQUESTED
            self.frames_skipped += 1
            self.counts[QUALITY_NOT_REQUESTED] += 1
            self.solver.reset()
        else:
            try:
                result = self.solver.solve(drivers, load, time_s=cur.time_s, frame=cur.frame)
                result.joint_angles = result.joint_angles + self.angle_offset
            except (ConvergenceError, SingularConfigurationError, InvalidDriverError, InvalidForceError):
                # drivers inside the screen's bounds that no pose of the model meets: the frame has no kinetics
                quality |= QUALITY_NOT_SOLVED
                self.frames_without_kinetics += 1
                self.counts[QUALITY_NOT_SOLVED] += 1
                self.solver.reset()
                load = None
        angles = None if drivers is None else drivers.angles + self.angle_offset
        return LegFrame(cur.time_s, cur.frame, cur.own, drivers, angles, result, load, foot, contact,
                        plate_index if contact else -1, summed, body, on_ground, quality)

    def _newest_drivers(self, row: Array) -> tuple[DriverSample, bool]:
        """controller: the drivers of the newest frame, its pose from ``row`` (the frame's own
        markers), its velocities and accelerations the central differences of the causally
        filtered markers' driver rows of the last three frames (``derivative_delay_frames``
        older: measured, their age costs far less than their noise would); NaN, and False, until
        those rows are known."""
        rows = self._deriv_rows
        vel, acc, omega, alpha = np.empty(19), np.empty(19), np.empty(3), np.empty(3)
        known = len(rows) == 3 and all(r is not None for r in rows)
        if known:
            r = self._rows3
            for j in range(3):
                r[j] = rows[j]
            stream_kernels.window_derivatives(r, 0, self._times[-1] - self._times[-3], vel, acc, omega, alpha)
        else:
            for a in (vel, acc, omega, alpha):
                a[:] = np.nan
        drivers = DriverSample(row[:7].copy(), vel[:7], acc[:7], row[7:10].copy(), vel[7:10], acc[7:10],
                               row[10:19:3].copy(), row[11:19:3].copy(), omega, alpha)
        return drivers, known


@kernel
def _contact_frame(own, other, own_b, own_a, oth_b, oth_a, span, floor, plates, with_plates, outline_xy, outline_n,
                   states, rank, floor_outline, thr, owned, foot, codes):
    """One frame's ground contact of this foot in one call: on the ground (``_on_ground``, its
    floors updated), its load from the plates it owns (``_plates_frame``, ``_one_owned``; with
    ``with_plates`` False none) into ``foot`` (9,: force N, COP m, free moment N·m; the COP NaN,
    the rest 0 without a load; all NaN when a plate is shared or a held plate's force is
    unknown), and the contact rule (``_foot_contact``). ``codes`` (7,) int64: on the ground,
    the plate flags (1 shared, 2 unknown force), plates owned, the plate carrying most (-1
    none), then ``_foot_contact``'s; with several plates owned the caller combines their
    wrenches and applies ``_foot_contact`` itself."""
    codes[0] = 1 if _on_ground(own, own_b, own_a, span, floor) else 0
    for c in range(9):
        foot[c] = np.nan if 3 <= c < 6 else 0.0
    codes[1] = 0
    codes[2] = 0
    codes[3] = -1
    if with_plates:
        flags = _plates_frame(own, other, own_b, own_a, oth_b, oth_a, span, plates, outline_xy, outline_n, states,
                              rank, floor_outline, thr, owned)
        codes[1] = flags
        if flags & 1 or flags & 2:
            for c in range(9):
                foot[c] = np.nan
        else:
            count, best = _one_owned(plates, owned, foot)
            codes[2] = count
            codes[3] = best
    _foot_contact(foot, own, thr, codes)


@kernel
def _foot_contact(foot, own, thr, codes):
    """The contact rule of a foot's load ``foot`` (9,): in contact where the vertical force is at
    ``thr`` (N) or more and the COP known; then whether the COP lies outside the foot
    (``cop_outside_frame``) and the body under it (``loaded_region``). Sets ``codes[4:7]``:
    contact, COP outside, region (0 where not in contact)."""
    contact = foot[2] >= thr and np.isfinite(foot[3]) and np.isfinite(foot[4]) and np.isfinite(foot[5])
    codes[4] = 1 if contact else 0
    codes[5] = 0
    codes[6] = 0
    if contact:
        cop = foot[3:6]
        codes[5] = 1 if cop_outside_frame(cop, own) else 0
        codes[6] = loaded_region(cop, own)


@kernel
def _one_owned(plates, owned, foot):
    """How many plates this foot owns and the one with the largest vertical force (-1: none);
    with exactly one, its wrench into ``foot`` (9,) (an unknown free moment as 0). Several are
    summed by the caller (``combine_wrenches``)."""
    count = 0
    best = -1
    for i in range(plates.shape[0]):
        if owned[i]:
            count += 1
            if best < 0 or plates[i, 2] > plates[best, 2]:
                best = i
    if count == 1:
        for c in range(9):
            v = plates[best, c]
            foot[c] = 0.0 if c >= 6 and not np.isfinite(v) else v
    return count, best


@kernel
def _on_ground(now, before, after, span, floor):
    """This foot at rest on the ground (``contact.planted_frame`` over ``SOLE_CONTACT_MARKERS``
    with the ground speed limit; horizontal speeds between ``before`` and ``after``, ``span`` s
    apart); the floor heights (running minima) updated."""
    k = _SOLE_CONTACT.shape[0]
    z = np.empty(k)
    sp = np.empty(k)
    for j in range(k):
        i = _SOLE_CONTACT[j]
        z[j] = now[i, 2]
        if z[j] < floor[j]:
            floor[j] = z[j]
        sp[j] = math.hypot((after[i, 0] - before[i, 0]) / span, (after[i, 1] - before[i, 1]) / span)
    return planted_frame(z, sp, floor, GROUND_SPEED_M_S, PLANTED_HEIGHT_M)


@kernel
def _feet_frame(own, other, own_b, own_a, oth_b, oth_a, span, floor_outline, hull, count, on):
    """Sole outlines (hull (2, 7, 2), count (2,)) of this and the other foot and whether each is
    planted on a plate (``contact.planted_frame``, on-plate speed, floors as running minima,
    updated)."""
    pts = np.empty((1, _SOLE_OUTLINE.shape[0], 2))
    z = np.empty(_SOLE_OUTLINE.shape[0])
    sp = np.empty(_SOLE_OUTLINE.shape[0])
    for f in range(2):
        now = own if f == 0 else other
        b = own_b if f == 0 else oth_b
        a = own_a if f == 0 else oth_a
        for j in range(_SOLE_OUTLINE.shape[0]):
            i = _SOLE_OUTLINE[j]
            pts[0, j, 0] = now[i, 0]
            pts[0, j, 1] = now[i, 1]
            z[j] = now[i, 2]
            if z[j] < floor_outline[f, j]:
                floor_outline[f, j] = z[j]
            sp[j] = math.hypot((a[i, 0] - b[i, 0]) / span, (a[i, 1] - b[i, 1]) / span)
        h, c = _hulls(pts)
        hull[f] = h[0]
        count[f] = c[0]
        on[f] = planted_frame(z, sp, floor_outline[f], ON_PLATE_SPEED_M_S, PLANTED_HEIGHT_M)


@kernel
def _plates_frame(own, other, own_b, own_a, oth_b, oth_a, span, plates, outline_xy, outline_n, states, rank,
                  floor_outline, thr, owned):
    """The plate-to-foot rule of one frame over every plate (P, 9): per loaded plate in contact,
    ``ownership_step`` on the COP's distances to both sole outlines and on which feet are on it
    (planted, and over the plate by ``PLATE_MIN_OVERLAP`` of the outline or holding the COP within
    ``PLATE_ACQUIRE_M``); an unloaded plate resets its owner; a light load (below ``thr``) stays
    with the foot that holds the plate. Marks this foot's plates in ``owned`` (P,); returns flags:
    1 this foot shares a plate, 2 a plate of unknown force is this foot's."""
    n = plates.shape[0]
    flags = 0
    hull = np.full((2, _SOLE_OUTLINE.shape[0], 2), np.nan)
    count = np.zeros(2, dtype=np.int64)
    on_plate = np.zeros(2, dtype=np.bool_)
    _feet_frame(own, other, own_b, own_a, oth_b, oth_a, span, floor_outline, hull, count, on_plate)
    dist = np.empty(2)
    on = np.zeros(2, dtype=np.bool_)
    who = np.zeros(2, dtype=np.bool_)
    point = np.empty((1, 3))
    zero = np.zeros(1, dtype=np.int64)
    for ip in range(n):
        owned[ip] = False
        fz = plates[ip, 2]
        if not np.isfinite(fz):
            if states[ip] == 0:
                flags |= 2
            continue
        if fz <= 0.0:
            states[ip] = -1
            continue
        if fz < thr or not (np.isfinite(plates[ip, 3]) and np.isfinite(plates[ip, 4])):
            if states[ip] == 0:
                owned[ip] = True
            continue
        point[0, 0], point[0, 1], point[0, 2] = plates[ip, 3], plates[ip, 4], plates[ip, 5]
        for f in range(2):
            d = _distances(hull[f:f + 1], count[f:f + 1], point, zero)[0]
            dist[f] = d if np.isfinite(d) else np.inf
            on[f] = False
            if on_plate[f]:
                ov = 0.0
                if outline_n[ip] >= 3:
                    ov = _overlaps(hull[f:f + 1], count[f:f + 1], outline_xy[ip, :outline_n[ip]], zero)[0]
                on[f] = ov >= PLATE_MIN_OVERLAP or dist[f] <= PLATE_ACQUIRE_M
        code, states[ip] = ownership_step(states[ip], dist, on, rank, PLATE_ACQUIRE_M, PLATE_RELEASE_M, who)
        if code == 0:
            owned[ip] = True
        elif code == 2 and who[0]:
            flags |= 1
    return flags


def plate_filter_input(plates: Array, threshold_n: float) -> Array:
    """What the filter stage takes of one frame's plates (P, 9): (P * 9,) with each plate's force
    and free moment as measured (NaN unknown) and its COP only in contact (NaN where the vertical
    force is below ``threshold_n``, N: a COP is undefined there). The filter node publishes the
    same filtered signals."""
    p = np.ascontiguousarray(plates, dtype=float)
    out = np.empty(p.size)
    _plate_input(p, float(threshold_n), out)
    return out


@kernel
def _plate_input(plates, threshold_n, out):
    """``plate_filter_input`` into ``out`` (P * 9,)."""
    for i in range(plates.shape[0]):
        contact = plates[i, 2] >= threshold_n  # a NaN force compares False: its COP is unknown too
        for c in range(9):
            out[9 * i + c] = plates[i, c] if (contact or c < 3 or c > 5) else np.nan


def _outline(corners: Array | None) -> Array | None:
    """A plate's outline as a CCW polygon (k, 2) for ``_overlaps``, or None."""
    if corners is None:
        return None
    c = np.asarray(corners, dtype=float)
    if c.shape != (4, 3) or not np.all(np.isfinite(c)):
        return None
    hull, count = _hulls(np.ascontiguousarray(c[None, :, :2]))
    return np.ascontiguousarray(hull[0, :count[0]]) if count[0] >= 3 else None


def _rigid_fault(p: Array, ref: RigidReference | tuple[Any, ...], out: Array) -> bool:
    """``guards.rigid_frame_departures`` of one frame's markers (13, 3): a marker off its rigid
    segment's reference shape, or a medial/lateral pair reversed."""
    return rigid_frame_departures(p, ref, out) != 0


__all__ = ["plate_filter_input", "FilterStage", "FilteredFrame", "StagePush", "FILTER_STAGES", "LegProcessor",
           "LegFrame", "LegOptions", "LegConfigError", "STAGES", "QUALITY_MISSING_MARKERS",
           "QUALITY_FILLED", "QUALITY_SHARED_PLATE", "QUALITY_UNMEASURED_CONTACT", "QUALITY_COP_OUTSIDE_FOOT",
           "QUALITY_RIGID_FAULT", "QUALITY_LOAD_UNKNOWN", "QUALITY_NOT_REQUESTED", "NO_KINETICS", "REASONS",
           "DEFAULT_LAG_MS", "causal_delays", "settle_frames"]
