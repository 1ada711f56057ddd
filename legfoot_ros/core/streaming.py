"""Frame-by-frame joint kinetics of one leg (the dynamics node's core; issue #4).

Per camera frame: the 13 protocol markers (NaN where occluded) and the ground load of the plates
under this foot come in; the markers and the load are low-pass filtered either causally (3rd
order Butterworth with carried state) or zero-phase over a sliding window with a fixed lag; the
joint angles and knee pose are computed from the filtered markers exactly as offline
(``drivers.raw_driver_angles`` on the body rotations), their derivatives by central differences
(one more frame of lag); the inverse dynamics solver warm-starts from the previous frame.

Lag of the output behind the newest input: ``lag_frames + 1`` frames for ``fixed_lag``, 1 frame
plus the filter's group delay for ``causal``. Memory is fixed: ring buffers only.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .calibration import Calibration
from .conventions import DOF_NAMES
from .drivers import raw_driver_angles
from .dynamics import ExternalLoad, FrameResult, InverseDynamicsSolver
from .errors import LegfootError
from .filters import CausalButterworth, FixedLagSmoother
from .forceplates import loaded_body
from .kinematics import DriverSample
from .model import LegFootModel
from .protocol import PROTOCOL_MARKERS, ProtocolMarkers, segment_frames

Array = NDArray[np.float64]

MODES = ("causal", "fixed_lag", "prefiltered")
"""``prefiltered``: the inputs were filtered upstream (the filter node); only the derivative
frame of lag remains."""


class _Identity:
    """A pass-through 'filter' for inputs filtered upstream."""

    def step(self, sample: Array) -> Array:
        return np.asarray(sample, dtype=float)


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


def _vee(m: Array) -> Array:
    return 0.5 * np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])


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
        self._window: deque[tuple] = deque(maxlen=3)  # (frame, time, markers, angles, knee point, knee R)
        self._frame = 0
        self._ref_phi = raw_driver_angles(self.model, {b: np.eye(3)[None] for b in calibration.body_frame})[0]
        self.frames_in = 0
        self.frames_out = 0
        self.frames_without_kinetics = 0
        self.frames_unmeasured_contact = 0
        self._lowest = np.full(3, np.inf)  # running minimum height of M9, M3, M4 (m): the floor under them

    @property
    def lag_s(self) -> float:
        """Delay of the outputs behind the inputs, s (causal: plus the filter's group delay)."""
        return self.lag_frames / self.rate_hz

    def _drivers_of(self, markers: Array) -> tuple[Array, Array, Array] | None:
        """Joint angles (7), knee point (3) and leg frame (3, 3) of one frame of filtered markers."""
        pos = {m: markers[i][None, :] for i, m in enumerate(PROTOCOL_MARKERS) if np.all(np.isfinite(markers[i]))}
        pm = ProtocolMarkers(self.side, np.zeros(1), self.rate_hz, pos)
        frames = segment_frames(pm)
        cal = self.calibration
        rot = {}
        for body, fname in cal.body_frame.items():
            f = frames.get(fname)
            if f is None or not np.all(np.isfinite(f)):
                return None
            rot[body] = f @ cal.reference_frames[fname].T
        d = raw_driver_angles(self.model, rot)[0] - self._ref_phi
        angles = self.model.anatomical_sign * np.arctan2(np.sin(d), np.cos(d))
        if cal.body_frame["toes"] != "toes":
            angles[DOF_NAMES.index("mtp_flexion")] = 0.0
        return angles, frames["leg_origin"][0], frames["leg"][0]

    def push(self, time_s: float, markers_m: Array, plate: Array | None) -> StreamFrame | None:
        """Take one frame: ``markers_m`` (13, 3) in ``PROTOCOL_MARKERS`` order (NaN when
        occluded), ``plate`` (9,) = force (N), COP (m), free moment (N·m) of this foot's plates
        (lab frame) or None without contact. Returns the estimate of the frame ``lag_frames``
        back, or None while the pipeline fills."""
        self.frames_in += 1
        x = np.asarray(markers_m, dtype=float).reshape(-1)
        p = None if plate is None else np.asarray(plate, dtype=float)
        contact = p is not None and bool(p[2] >= self.threshold_n) and bool(np.all(np.isfinite(p)))
        # as offline: force and free moment are zero off contact, the COP undefined (NaN)
        load_in = p.copy() if contact else np.array([0.0] * 3 + [np.nan] * 3 + [0.0] * 3)
        mk = self._mf.step(x).reshape(-1, 3)
        ld = self._ff.step(load_in)
        self._times.append(float(time_s))
        self._contacts.append(contact)
        delay = self.lag_frames - 1  # filter delay in frames (fixed_lag: its lag; causal: 0)
        if len(self._times) <= delay:
            return None
        t_f = self._times[-1 - delay]
        frame_f = self.frames_in - 1 - delay
        drv = self._drivers_of(mk)
        if not self._contacts[-1 - delay]:
            ld = np.full(9, np.nan)
        self._window.append((frame_f, t_f, mk, drv, ld))
        if len(self._window) < 3:
            return None
        return self._solve_middle()

    def _solve_middle(self) -> StreamFrame:
        (f0, t0, _, d0, _), (f1, t1, mk1, d1, ld1), (f2, t2, _, d2, _) = self._window
        self.frames_out += 1
        if d0 is None or d1 is None or d2 is None:
            self.frames_without_kinetics += 1
            self.solver.reset()
            return StreamFrame(t1, f1, mk1, None, None, None, "", "markers missing")
        h0, h1 = t1 - t0, t2 - t1
        dt = 0.5 * (h0 + h1)
        a0, a1, a2 = d0[0], d1[0], d2[0]
        va = (a2 - a0) / (h0 + h1)
        aa = (a2 - 2 * a1 + a0) / (dt * dt)
        p0, p1, p2 = d0[1], d1[1], d2[1]
        vp = (p2 - p0) / (h0 + h1)
        ap = (p2 - 2 * p1 + p0) / (dt * dt)
        r0, r1, r2 = d0[2], d1[2], d2[2]
        rd = (r2 - r0) / (h0 + h1)
        rdd = (r2 - 2 * r1 + r0) / (dt * dt)
        omega = _vee(rd @ r1.T)
        w = np.array([[0.0, -omega[2], omega[1]], [omega[2], 0.0, -omega[0]], [-omega[1], omega[0], 0.0]])
        alpha = _vee((rdd - w @ w @ r1) @ r1.T)
        drivers = DriverSample(a1, va, aa, p1, vp, ap, r1[:, 0].copy(), r1[:, 1].copy(), omega, alpha)
        load = None
        body = ""
        planted = self._planted(self._window[0][2], mk1, self._window[2][2], h0 + h1)
        if np.all(np.isfinite(ld1)) and ld1[2] >= self.threshold_n:
            pos = {m: mk1[i][None, :] for i, m in enumerate(PROTOCOL_MARKERS)}
            body = loaded_body(ld1[3:6][None, :], pos)[0]
            if body:
                load = ExternalLoad(body, ld1[0:3].copy(), ld1[3:6].copy(), ld1[6:9].copy())
        if load is None and planted:
            # as offline: a foot on the ground off the plates has an unmeasured load, no kinetics
            self.frames_without_kinetics += 1
            self.frames_unmeasured_contact += 1
            self.solver.reset()  # the next solved frame is not the successor of the last one
            return StreamFrame(t1, f1, mk1, drivers, None, None, "", "unmeasured contact")
        result = self.solver.solve(drivers, load, time_s=t1, frame=f1)
        return StreamFrame(t1, f1, mk1, drivers, result, load, body, "")

    _SOLE = (PROTOCOL_MARKERS.index("M9"), PROTOCOL_MARKERS.index("M3"), PROTOCOL_MARKERS.index("M4"))

    def _planted(self, before: Array, now: Array, after: Array, span_s: float) -> bool:
        """The foot rests on the ground by its markers (the offline rule, streaming): a sole marker
        (heel, metatarsal heads) within 3 cm of its lowest height so far and moving slower than
        0.5 m/s horizontally."""
        idx = list(self._SOLE)
        z = now[idx, 2]
        ok = np.isfinite(z)
        self._lowest[ok] = np.minimum(self._lowest[ok], z[ok])
        speed = np.linalg.norm((after[idx, :2] - before[idx, :2]) / span_s, axis=1)
        with np.errstate(invalid="ignore"):
            return bool(np.any(ok & (z < self._lowest + 0.03) & (speed < 0.5)))
