"""Frame-by-frame joint kinetics of one leg (the dynamics node's core; issue #4).

Per camera frame: the 13 protocol markers (NaN where occluded) and the ground load of the plates
under this foot come in; the markers and the load are low-pass filtered either causally (3rd
order Butterworth with carried state) or zero-phase over a sliding window with a fixed lag; the
joint angles and knee pose are computed from the filtered markers exactly as offline
(``drivers.raw_driver_angles`` on the body rotations), their derivatives by central differences
(one more frame of lag); the inverse dynamics solver warm-starts from the previous frame.

Lag of the output behind the newest input: ``lag_frames + 1`` frames for ``fixed_lag``, 1 frame
plus the filter's group delay for ``causal``. Memory is fixed: ring buffers only. ``flush()``
ends a stream: it gives the frames still held (the smoother's lag, the derivative's frame) with
the whole-trial end treatment (odd padding at the newest sample, one-sided differences at the
last frame), as ``pipeline.process_trial`` ends a trial; ``push_all`` also gives the stream's
first frame (one-sided differences), so every input frame comes out.

Per frame the marker geometry, driver angles, derivatives, loaded body and planted test run
in compiled kernels (``kernels.streaming``); the tests compare them with the offline functions
(``segment_frames`` + ``raw_driver_angles``, ``loaded_body``) and a numpy planted rule.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .calibration import Calibration
from .conventions import side_sign
from .drivers import raw_driver_angles
from .dynamics import ExternalLoad, FrameResult, InverseDynamicsSolver
from .errors import LegfootError
from .filters import CausalButterworth, FixedLagSmoother
from .kernels import packed, streaming as stream_kernels
from .kernels.streaming import StreamDriverTables
from .kinematics import DriverSample
from .model import LegFootModel
from .protocol import PROTOCOL_MARKERS, SEGMENT_FRAMES

Array = NDArray[np.float64]

MODES = ("causal", "fixed_lag", "prefiltered")
"""``prefiltered``: the inputs were filtered upstream (the filter node); only the derivative
frame of lag remains."""


class _Identity:
    """A pass-through 'filter' for inputs filtered upstream."""

    def step(self, sample: Array) -> Array:
        return np.array(sample, dtype=float)

    def reset(self) -> None:
        """Nothing to forget."""


class StreamingConfigError(LegfootError, ValueError):
    """A streaming setting is not acceptable."""


@dataclass
class StreamFrame:
    """The estimate for one (delayed) frame."""

    time_s: float
    frame: int
    markers_m: Array
    """(13, 3) filtered protocol markers, NaN where unknown."""
    drivers: DriverSample | None
    result: FrameResult | None
    """None when the frame has no kinetics (markers missing, load unknown)."""
    load: ExternalLoad | None
    loaded_body: str
    reason: str
    """'' or why there is no result."""


_BODIES = ("", "rearfoot", "midfoot", "toes")
# the model vectors raw_driver_angles measures: (body, slot or (slot a, slot b) for a - b)
_VECTORS = (("midfoot_a", "v2"), ("midfoot_a", "v10"), ("toes", "v9"), ("rearfoot", "v4"), ("midfoot_b", "v3"),
            ("rearfoot", ("P5", "P6")), ("midfoot_b", ("P3", "P4")), ("leg_b", "v6"), ("rearfoot", "v5"),
            ("leg_b", "v12"), ("leg_a", "v7"), ("leg_a", ("P8", "P9")))
_NAN_LOAD = np.array([0.0] * 3 + [np.nan] * 3 + [0.0] * 3)


@dataclass(eq=False)
class _Entry:
    """One filtered frame in the derivative window."""

    frame: int
    time_s: float
    markers: Array
    row: Array | None
    """angles (7), knee point (3), knee frame (9, row-major); None without drivers."""
    load: Array
    """(9,) filtered load, NaN without contact."""


class StreamingLegProcessor:
    """Streaming counterpart of ``pipeline.process_trial`` for one leg (see the module doc)."""

    def __init__(self, calibration: Calibration, *, rate_hz: float, mode: str = "fixed_lag", lag_frames: int = 10,
                 marker_cutoff_hz: float = 6.0, force_cutoff_hz: float = 16.0, threshold_n: float = 20.0) -> None:
        if mode not in MODES:
            raise StreamingConfigError(f"mode: expected one of {MODES}, got {mode!r}")
        if not rate_hz > 0:
            raise StreamingConfigError(f"rate_hz: expected a positive frame rate, got {rate_hz!r}")
        self.calibration = calibration
        self.side = calibration.anthropometry.subject.side
        self.model = LegFootModel(calibration.anthropometry)
        self.solver = InverseDynamicsSolver(self.model)
        self.rate_hz = float(rate_hz)
        self.mode = mode
        self.threshold_n = float(threshold_n)
        n_m = 3 * len(PROTOCOL_MARKERS)
        if mode == "fixed_lag":
            self._mf = FixedLagSmoother(n_m, rate_hz, marker_cutoff_hz, lag_frames)
            self._ff = FixedLagSmoother(9, rate_hz, force_cutoff_hz, lag_frames)
            self.lag_frames = int(lag_frames) + 1
        elif mode == "causal":
            self._mf = CausalButterworth(n_m, rate_hz, marker_cutoff_hz)
            self._ff = CausalButterworth(9, rate_hz, force_cutoff_hz)
            self.lag_frames = 1
        else:
            self._mf = self._ff = _Identity()
            self.lag_frames = 1
        self._times: deque[float] = deque(maxlen=self.lag_frames + 3)
        self._contacts: deque[bool] = deque(maxlen=self.lag_frames + 3)
        self._window: deque[_Entry] = deque(maxlen=4)
        self._ref_phi = raw_driver_angles(self.model, {b: np.eye(3)[None] for b in calibration.body_frame})[0]
        self._side_sign = float(side_sign(self.side))
        # kernel inputs: each model vector as (marker frame, its coordinates in that frame's reference pose)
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
        self._sole = np.array(self._SOLE, dtype=np.int64)
        self.frames_in = 0
        self.frames_out = 0
        self.frames_without_kinetics = 0
        self.frames_unmeasured_contact = 0
        self._lowest = np.full(3, np.inf)  # running minimum height of M9, M3, M4 (m): the floor under them
        self._emitted_first = False

    @property
    def lag_s(self) -> float:
        """Delay of the outputs behind the inputs, s (causal: plus the filter's group delay)."""
        return self.lag_frames / self.rate_hz

    # -- per-frame kinematics
    def _drivers_of(self, markers: Array) -> Array | None:
        """Driver row of one frame of filtered markers (13, 3): angles (7, rad), knee point
        (3, m), leg frame (9, row-major); None where a needed marker frame is missing."""
        row = np.empty(19)
        knee = row[7:10]
        leg = np.empty((3, 3))
        if not stream_kernels.stream_drivers(markers, self._driver_tables, row[:7], knee, leg):
            return None
        row[10:] = leg.reshape(9)
        return row

    # -- streaming API
    def _load_in(self, plate: Array | None) -> tuple[Array, bool]:
        """Filter input (9,) and contact of one frame's plate sample. As offline, the force and
        free moment are filtered over the whole stream (0 without a plate; a sub-threshold load is
        kept), the COP only within contact (NaN outside)."""
        if plate is None:
            return _NAN_LOAD.copy(), False
        p = np.array(plate, dtype=float)
        if p.shape != (9,):
            raise StreamingConfigError(f"plate: expected shape (9,) (force, COP, free moment), got {p.shape}")
        if not (np.isfinite(p[0:3]).all() and np.isfinite(p[6:9]).all()):
            return _NAN_LOAD.copy(), False
        contact = bool(p[2] >= self.threshold_n) and bool(np.isfinite(p[3:6]).all())
        if not contact:
            p[3:6] = np.nan
        return p, contact

    def push(self, time_s: float, markers_m: Array, plate: Array | None) -> StreamFrame | None:
        """Take one frame: ``markers_m`` (13, 3) in ``PROTOCOL_MARKERS`` order (NaN when
        occluded), ``plate`` (9,) = force (N), COP (m), free moment (N·m) of this foot's plates
        (lab frame) or None without a plate (a load under the contact threshold is no contact,
        but its force is filtered as offline). Returns the estimate of the frame ``lag_frames``
        back, or None while the pipeline fills."""
        out = self._push(time_s, markers_m, plate, False)
        return out[-1] if out else None

    def push_all(self, time_s: float, markers_m: Array, plate: Array | None) -> list[StreamFrame]:
        """``push`` that also returns the stream's first frame (before the first ``push``
        result, with one-sided differences): every input frame comes out of ``push_all`` +
        ``flush``, in order."""
        return self._push(time_s, markers_m, plate, True)

    def _push(self, time_s: float, markers_m: Array, plate: Array | None, first: bool) -> list[StreamFrame]:
        self.frames_in += 1
        x = np.asarray(markers_m, dtype=float).reshape(-1)
        load_in, contact = self._load_in(plate)
        mk = self._mf.step(x).reshape(-1, 3)
        ld = self._ff.step(load_in)
        self._times.append(float(time_s))
        self._contacts.append(contact)
        delay = self.lag_frames - 1  # filter delay in frames (fixed_lag: its lag; causal: 0)
        if len(self._times) <= delay:
            return []
        self._add(self.frames_in - 1 - delay, self._times[-1 - delay], mk, ld, self._contacts[-1 - delay])
        return self._due(first)

    def _due(self, first: bool) -> list[StreamFrame]:
        """The frames the window completes: its middle one (central differences) and, once per
        stream, with ``first``, the stream's first frame (one-sided)."""
        w = len(self._window)
        if w < 3:
            return []
        out = []
        if not self._emitted_first:
            self._emitted_first = True
            if first:
                out.append(self._solve(w - 3, 4))
        out.append(self._solve(w - 2, 0))
        return out

    def _add(self, frame: int, time_s: float, mk: Array, ld: Array, contact: bool) -> None:
        if not contact:
            ld = np.full(9, np.nan)
        self._window.append(_Entry(frame, time_s, mk, self._drivers_of(mk), ld))

    def flush(self) -> list[StreamFrame]:
        """End the stream: the estimates of every frame still held, oldest first (fixed_lag:
        the last ``lag_frames`` frames, the smoother taking the newest sample as the end of the
        signal, as ``zero_phase`` ends a trial; every mode: the last frame, with one-sided
        differences as ``drivers.with_derivatives`` at a trial's end). Then the processor starts
        a new stream at the next ``push`` (filters, windows, warm start and floor height reset;
        frame numbers go on)."""
        out: list[StreamFrame] = []
        if isinstance(self._mf, FixedLagSmoother) and self._mf.frames_seen:
            lag = self._mf.lag_frames
            mks = self._mf.tail().reshape(lag, -1, 3)
            lds = self._ff.tail()
            times, contacts = list(self._times), list(self._contacts)
            for j in range(max(0, lag - self._mf.frames_seen), lag):
                self._add(self.frames_in - lag + j, times[j - lag], mks[j], lds[j], contacts[j - lag])
                out += self._due(True)
        w = len(self._window)
        if w >= 3:
            out.append(self._solve(w - 1, 1 if w == 4 else 3))
        self.reset()
        return out

    def reset(self) -> None:
        """Forget the stream (filters, windows, warm start, floor heights); counters stay."""
        for f in (self._mf, self._ff):
            f.reset()
        self._times.clear()
        self._contacts.clear()
        self._window.clear()
        self.solver.reset()
        self._lowest[...] = np.inf
        self._emitted_first = False

    # -- one output frame
    def _solve(self, i: int, kind: int) -> StreamFrame:
        """Kinetics of window entry ``i`` (kind: the derivative stencil of
        ``kernels.streaming.window_derivatives``; 0 = central around entry i)."""
        win = list(self._window)
        cur = win[i]
        rows = {0: win[i - 1:i + 2], 1: win[i - 3:i + 1], 2: win[i:i + 4], 3: win[i - 2:i + 1], 4: win[i:i + 3]}[kind]
        self.frames_out += 1
        if any(e.row is None for e in rows):
            self.frames_without_kinetics += 1
            self.solver.reset()
            return StreamFrame(cur.time_s, cur.frame, cur.markers, None, None, None, "", "markers missing")
        if kind == 0:
            h = rows[2].time_s - rows[0].time_s
            before, after, span = rows[0], rows[2], h
        else:
            h = (rows[-1].time_s - rows[0].time_s) / (len(rows) - 1)
            k = (1, 3, 0, 2, 0)[kind]
            before, after = (rows[k], rows[k + 1]) if k == 0 else (rows[k - 1], rows[k])
            span = after.time_s - before.time_s
        r = np.stack([e.row for e in rows])
        vel, acc, omega, alpha = np.empty(19), np.empty(19), np.empty(3), np.empty(3)
        stream_kernels.window_derivatives(r, kind, h, vel, acc, omega, alpha)
        row = cur.row
        drivers = DriverSample(row[:7].copy(), vel[:7], acc[:7], row[7:10].copy(), vel[7:10], acc[7:10],
                               row[10:19:3].copy(), row[11:19:3].copy(), omega, alpha)
        load = None
        body = ""
        planted = stream_kernels.planted_step(before.markers, cur.markers, after.markers, span, self._sole, self._lowest)
        ld1 = cur.load
        if ld1[2] >= self.threshold_n and np.isfinite(ld1).all():
            body = _BODIES[stream_kernels.loaded_region(ld1[3:6], cur.markers)]
            if body:
                load = ExternalLoad(body, ld1[0:3].copy(), ld1[3:6].copy(), ld1[6:9].copy())
        if load is None and planted:
            # as offline: a foot on the ground off the plates has an unmeasured load, no kinetics
            self.frames_without_kinetics += 1
            self.frames_unmeasured_contact += 1
            self.solver.reset()  # the next solved frame is not the successor of the last one
            return StreamFrame(cur.time_s, cur.frame, cur.markers, drivers, None, None, "", "unmeasured contact")
        result = self.solver.solve(drivers, load, time_s=cur.time_s, frame=cur.frame)
        return StreamFrame(cur.time_s, cur.frame, cur.markers, drivers, result, load, body, "")

    _SOLE = (PROTOCOL_MARKERS.index("M9"), PROTOCOL_MARKERS.index("M3"), PROTOCOL_MARKERS.index("M4"))
