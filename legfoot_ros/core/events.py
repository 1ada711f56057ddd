"""Gait events (initial contact IC, toe-off TO), strides and time normalisation.

Two sources, both giving sub-frame times in s (the time base of the inputs):

* plates: IC/TO are the up/down crossings of a foot's vertical ground reaction force through
  a threshold (``legfoot process``: :data:`PLATE_EVENT_THRESHOLD_N`), linearly interpolated
  between samples of the *unfiltered* force at the plates' own (analog) rate where the
  FootLoad carries its plate samples (``forceplates.assign_plates`` keeps them: the 16 Hz
  filter of the kinetics never touches the events); contacts shorter than
  ``min_contact_s`` are noise and dropped; an end that touches the trial's edge or unknown
  (NaN) force has no event (a contact interrupted by unknown force, e.g. the other foot
  over the plate, keeps the events of its observed ends);
* kinematics, the foot-velocity algorithm (FVA) of O'Connor et al. (2007), foot markers only:
  the foot centre is the midpoint of the heel (M9) and toe (M2) markers, low-pass filtered
  (2nd-order zero-phase Butterworth, 7 Hz by default); velocities are first differences at
  the mid-times between frames; each peak of the horizontal speed marks a mid-swing; IC is the
  first trough of the vertical velocity after a mid-swing, TO the last peak of the vertical
  velocity before it (both refined to sub-frame time by a parabola through the extreme sample
  and its neighbours). It is direction-free (horizontal speed, not one lab axis) and needs a
  mid-swing inside the data: the first IC / last TO of a trial may be missed. O'Connor et al.
  report errors of 16 +- 15 ms (IC) and 9 +- 15 ms (TO) against force plates. An extreme
  must stand out from its neighbourhood by a tenth of the vertical-velocity range on both
  sides, except next to the end of the data, where the side the trial did not record is not
  asked for (``_extremes``) provided the foot is out of swing there (horizontal speed below
  the mid-swing threshold): a slow walker's last foot strike a few frames before the end of
  the trial has a vertical-velocity trough whose recovery (the fore-foot lowering for
  0.1-0.3 s after the heel lands) the trial cuts off.

``detect_events`` prefers the plate event where both exist and stores the kinematic
estimate's error (kinematic - plate) on it. The trial file's own events (source 'file'), the
choice between them and the detected ones and the comparison of the two: ``file_events``. The
plausibility of the events before they make strides (sequence, spacing, the foot's state at a
kinematic event) and the strides excluded from the means: ``event_checks``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Final, Mapping

import numpy as np
from numpy.typing import NDArray
from .dsp import butter_lowpass_sos, find_peaks, sosfiltfilt

from .errors import LegfootError
from .forceplates import FootLoad, SIDES

Array = NDArray[np.float64]

IC = "IC"
TO = "TO"

PLATE_EVENT_THRESHOLD_N: Final[float] = 10.0
"""Vertical force whose crossing is a plate IC/TO in ``legfoot process`` (``--event-threshold``),
N: the lowest threshold common in gait labs (the chiba files' own plate events use 10 N; 20 N
is also common). On the unfiltered force at the plate's rate the crossing is timed to a
fraction of a plate sample; the force's tail at toe-off is slow (about 1.5 N/ms on the chiba
trials), so 20 N instead puts TO about 7 ms (one frame at 150 Hz) earlier (docs/events.md)."""


class InvalidEventInputError(LegfootError, ValueError):
    """Inputs of an event or stride computation are malformed."""


class StrideOutOfRangeError(LegfootError, ValueError):
    """A stride does not lie inside the time range of the data to normalise."""


@dataclass(frozen=True)
class GaitEvent:
    """One gait event: ``side`` 'right'|'left', ``kind`` 'IC'|'TO', ``time_s`` (s),
    ``source`` 'file' (the trial file's own event, ``file_events``), 'plate' or 'kinematic'
    (detected); ``kinematic_error_s`` = kinematic estimate - plate time (s) for a plate event
    with a kinematic counterpart, NaN otherwise; ``label``: the file's label of a file event
    ('' for detected ones)."""

    side: str
    kind: str
    time_s: float
    source: str
    kinematic_error_s: float = math.nan
    label: str = ""


@dataclass(frozen=True)
class Stride:
    """A gait cycle of one foot: IC at ``start_s``, TO at ``toe_off_s``, next IC at ``end_s`` (s)."""

    side: str
    start_s: float
    toe_off_s: float
    end_s: float
    excluded: str = ""
    """Why the stride is left out of the means and curves ('' when it is included): a warning code."""

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s

    @property
    def stance_fraction(self) -> float:
        """Stance time over stride time (about 0.6 in level walking)."""
        return (self.toe_off_s - self.start_s) / self.duration_s


def _check_series(time_s: Array, values: Array, name: str) -> tuple[Array, Array]:
    t = np.asarray(time_s, dtype=float)
    v = np.asarray(values, dtype=float)
    if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)) or not np.all(np.diff(t) > 0):
        raise InvalidEventInputError(f"time_s: expected >= 2 finite, strictly increasing times (s), got shape {t.shape}")
    if v.shape[:1] != t.shape:
        raise InvalidEventInputError(f"{name}: expected {t.size} samples along axis 0 to match time_s, got shape {v.shape}")
    return t, v


def _check_side(side: str) -> None:
    if side not in SIDES:
        raise InvalidEventInputError(f"side: expected one of {SIDES}, got {side!r}")


# --------------------------------------------------------------------------- plates


def contact_intervals(
    time_s: Array, vertical_force_n: Array, threshold_n: float = 20.0, min_contact_s: float = 0.1,
    merge_gap_s: float = 0.0,
) -> list[tuple[float, float]]:
    """(IC, TO) times (s) of the contacts in a vertical force (N): runs with Fz >= threshold,
    ends linearly interpolated at the threshold crossing; runs separated by a gap of at most
    ``merge_gap_s`` are merged; runs lasting less than ``min_contact_s`` are dropped. An end
    at the first/last sample or next to a NaN sample is NaN (not observed)."""
    return [(ic, to) for _, ic, _, to in _contact_spans(time_s, vertical_force_n, threshold_n, min_contact_s,
                                                       merge_gap_s)]


def _contact_spans(
    time_s: Array, vertical_force_n: Array, threshold_n: float, min_contact_s: float, merge_gap_s: float,
) -> list[tuple[float, float, float, float]]:
    """``contact_intervals`` with the observed extent of each contact: (start, IC, stop, TO) in s,
    start/stop = IC/TO where observed, else the first/last sample of the run above the
    threshold (the run's own ends, not the data's: a run cut by unknown force ends where the
    force was last known)."""
    t, fz = _check_series(time_s, vertical_force_n, "vertical_force_n")
    if fz.ndim != 1:
        raise InvalidEventInputError(f"vertical_force_n: expected shape ({t.size},), got {fz.shape}")
    if not np.isfinite(threshold_n) or threshold_n <= 0:
        raise InvalidEventInputError(f"threshold_n: expected a force > 0 N, got {threshold_n!r}")
    finite = np.isfinite(fz)
    above = finite & (np.nan_to_num(fz) >= threshold_n)
    d = np.diff(np.concatenate(([0], above.astype(np.int8), [0])))
    runs = [[int(a), int(b)] for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1))]
    merged: list[list[int]] = []
    for r in runs:
        if merged and t[r[0]] - t[merged[-1][1] - 1] <= merge_gap_s and np.all(finite[merged[-1][1]:r[0]]):
            merged[-1][1] = r[1]
        else:
            merged.append(r)
    out: list[tuple[float, float, float, float]] = []
    n = t.size
    for a, b in merged:
        def crossing(i: int, j: int) -> float:  # between sample i (one side) and j (other side)
            return float(t[i] + (threshold_n - fz[i]) / (fz[j] - fz[i]) * (t[j] - t[i]))

        ic = crossing(a - 1, a) if a > 0 and finite[a - 1] else math.nan
        to = crossing(b - 1, b) if b < n and finite[b] else math.nan
        start = float(t[a]) if math.isnan(ic) else ic
        stop = float(t[b - 1]) if math.isnan(to) else to
        if stop - start >= min_contact_s:
            out.append((start, ic, stop, to))
    return out


def plate_events(load: FootLoad, threshold_n: float = 20.0, min_contact_s: float = 0.1,
                 merge_gap_s: float = 0.0) -> list[GaitEvent]:
    """IC/TO of one foot from its plate load, see ``contact_intervals``; events in time order.

    Timed on the plate samples at the plates' own rate (``FootLoad.plate_samples``) when the
    load has them — the contacts found on each plate are merged where they overlap (a foot
    moving from one plate onto the next) before the minimum duration applies — else on the
    frame-rate ``force_n`` Z."""
    _check_side(load.side)
    if load.plate_samples:
        spans: list[list[float]] = []  # [start, ic, stop, to]
        for pt, fz in load.plate_samples.values():
            # a contact cut by unknown force (the other foot on the plate: NaN) spans only its
            # known samples, so the observed end of each part still gives its event
            spans.extend(list(sp) for sp in _contact_spans(pt, fz, threshold_n, 0.0, merge_gap_s))
        spans.sort(key=lambda s: s[0])
        merged: list[list[float]] = []
        for sp in spans:
            if merged and sp[0] <= merged[-1][2] + merge_gap_s:
                if sp[2] > merged[-1][2]:
                    merged[-1][2:] = sp[2:]
            else:
                merged.append(sp)
        intervals = [(ic, to) for start, ic, stop, to in merged if stop - start >= min_contact_s]
    else:
        intervals = contact_intervals(load.time_s, load.force_n[:, 2], threshold_n, min_contact_s, merge_gap_s)
    out: list[GaitEvent] = []
    for ic, to in intervals:
        if not math.isnan(ic):
            out.append(GaitEvent(load.side, IC, ic, "plate"))
        if not math.isnan(to):
            out.append(GaitEvent(load.side, TO, to, "plate"))
    return out


# --------------------------------------------------------------------------- kinematics (FVA)


_PADLEN_2ND_ORDER = 9
"""Frames of odd extension for the 2nd-order filter: ``scipy.signal.filtfilt``'s default for
(b, a) of 3 coefficients, 3 · 3."""


@lru_cache(maxsize=32)
def _butter2(cutoff_hz: float, rate_hz: float) -> Array:
    """2nd-order Butterworth low-pass (one section) at ``cutoff_hz`` for ``rate_hz`` (designed
    once per cutoff: the design costs more than filtering a trial; not to be modified)."""
    return butter_lowpass_sos(2, cutoff_hz, rate_hz)


def _parabolic(t: Array, y: Array, k: int) -> float:
    """Sub-sample time of the extremum of y at sample k (parabola through k-1, k, k+1)."""
    if k <= 0 or k >= len(y) - 1:
        return float(t[k])
    y0, y1, y2 = y[k - 1], y[k], y[k + 1]
    den = y0 - 2 * y1 + y2
    if den == 0 or not np.isfinite(den):
        return float(t[k])
    off = float(np.clip(0.5 * (y0 - y2) / den, -0.5, 0.5))
    dt = t[k + 1] - t[k] if off > 0 else t[k] - t[k - 1]
    return float(t[k] + off * dt)


def _extremes(x: Array, min_drop: float) -> tuple[NDArray[np.intp], NDArray[np.bool_]]:
    """Indices of the local maxima of ``x`` that stand out by at least ``min_drop``, and which
    of them stand out only on one side because the data end on the other.

    A maximum's drop on each side is down to the lowest sample before the signal rises above
    the maximum again (scipy's bases). Normally both drops must reach ``min_drop`` (the
    prominence). A side on which the signal never rises above the maximum again before the
    data end is *cut off*: its drop is only as deep as the data went, so the maximum is judged
    by its other side alone (by the deeper drop when both sides are cut: the highest sample
    of the data); those are flagged in the second array. This keeps an extreme close to the
    end of the data whose recovery the trial did not record, e.g. the last foot strike of a
    slow walk, where the foot keeps lowering onto its fore-foot for 0.1-0.3 s after the heel
    lands and the vertical velocity recovers slowly from its trough."""
    k, props = find_peaks(x, prominence=True)
    if not k.size:
        return k, np.zeros(0, dtype=bool)
    lb, rb = props["left_bases"], props["right_bases"]
    drop_left, drop_right = x[k] - x[lb], x[k] - x[rb]
    # running maxima from each end: is any sample before / after the peak higher than it?
    before = np.concatenate(([-np.inf], np.maximum.accumulate(x)[:-1]))[k]
    after = np.concatenate((np.maximum.accumulate(x[::-1])[::-1][1:], [-np.inf]))[k]
    left_cut, right_cut = ~(before > x[k]), ~(after > x[k])
    both = np.minimum(drop_left, drop_right)
    drop = np.where(right_cut & ~left_cut, drop_left, both)
    drop = np.where(left_cut & ~right_cut, drop_right, drop)
    drop = np.where(left_cut & right_cut, np.maximum(drop_left, drop_right), drop)
    keep = drop >= min_drop
    return k[keep], (both < min_drop)[keep]


def kinematic_events(
    time_s: Array, foot_markers: Mapping[str, Array], side: str, cutoff_hz: float | None = 7.0,
    heel: str = "M9", toe: str = "M2", min_swing_speed_fraction: float = 0.5,
    min_vertical_fraction: float = 0.1,
) -> list[GaitEvent]:
    """IC/TO of one foot from its markers by the foot-velocity algorithm (module docstring).

    ``foot_markers``: {'M9', 'M2', ...: (frames, 3) m, lab, Z up, NaN allowed} at ``time_s``
    (s, uniform rate). ``cutoff_hz``: 2nd-order zero-phase Butterworth low-pass on the foot
    centre (None: no filter). A mid-swing is a horizontal-speed peak of at least
    ``min_swing_speed_fraction`` of the trial's maximum; vertical-velocity extremes count if
    their size is at least ``min_vertical_fraction`` of the vertical-velocity range. Each
    NaN-free stretch of the foot centre is processed on its own."""
    _check_side(side)
    for label in (heel, toe):
        if label not in foot_markers:
            raise InvalidEventInputError(f"foot_markers: expected {heel!r} and {toe!r} (heel, toe), missing {label!r}")
    t, h = _check_series(time_s, foot_markers[heel], f"foot_markers[{heel!r}]")
    _, q = _check_series(t, foot_markers[toe], f"foot_markers[{toe!r}]")
    if h.shape != (t.size, 3) or q.shape != (t.size, 3):
        raise InvalidEventInputError(f"foot_markers: expected ({t.size}, 3) trajectories, got {h.shape}, {q.shape}")
    dt = np.diff(t)
    if np.max(dt) - np.min(dt) > 1e-6 * np.median(dt) + 1e-12:
        raise InvalidEventInputError("time_s: expected a uniform frame rate for the kinematic events")
    fs = 1.0 / float(np.median(dt))
    centre = 0.5 * (h + q)
    ok = np.all(np.isfinite(centre), axis=1)
    d = np.diff(np.concatenate(([0], ok.astype(np.int8), [0])))
    out: list[GaitEvent] = []
    for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
        if b - a < max(5, int(0.2 * fs)):
            continue
        c = centre[a:b]
        ts = t[a:b]
        if cutoff_hz is not None:
            if not 0 < cutoff_hz < fs / 2:
                raise InvalidEventInputError(f"cutoff_hz: expected 0 < cutoff < {fs / 2:g} Hz (Nyquist), got {cutoff_hz!r}")
            if b - a > _PADLEN_2ND_ORDER:
                c = sosfiltfilt(_butter2(cutoff_hz, fs), c, _PADLEN_2ND_ORDER)
        # velocities between frames (first differences at the mid-times): no central-difference
        # smearing of the sharp vertical-speed extremes at lift-off and touch-down
        v = np.diff(c, axis=0) / np.diff(ts)[:, None]
        ts = 0.5 * (ts[1:] + ts[:-1])
        vh = np.hypot(v[:, 0], v[:, 1])
        vz = v[:, 2]
        vmax = float(np.max(vh))
        if vmax <= 0:
            continue
        swing, _ = find_peaks(vh, height=min_swing_speed_fraction * vmax, distance=max(1, int(0.3 * fs)))
        zr = float(np.ptp(vz))
        troughs, t_cut = _extremes(-vz, min_vertical_fraction * zr)
        peaks, p_cut = _extremes(vz, min_vertical_fraction * zr)
        # an extreme cut off by the end of the data counts only where the foot is out of swing
        # (horizontal speed below the mid-swing threshold): at the real ICs and TOs of the
        # shared trials it is 0.05-0.21 and 0.26-0.46 of the maximum, while filter edge effects
        # in mid-swing make a spurious peak and trough where it is above 0.8
        out_of_swing = vh < min_swing_speed_fraction * vmax
        troughs = troughs[~t_cut | out_of_swing[troughs]]
        peaks = peaks[~p_cut | out_of_swing[peaks]]
        bounds = np.concatenate(([-1], swing, [len(vz)]))
        for i, m in enumerate(swing):
            nxt, prv = bounds[i + 2], bounds[i]
            after = troughs[(troughs > m) & (troughs < nxt)]
            if after.size:
                out.append(GaitEvent(side, IC, _parabolic(ts, vz, int(after[0])), "kinematic"))
            before = peaks[(peaks < m) & (peaks > prv)]
            if before.size:
                out.append(GaitEvent(side, TO, _parabolic(ts, vz, int(before[-1])), "kinematic"))
    return sorted(out, key=lambda e: e.time_s)


# --------------------------------------------------------------------------- both


def detect_events(
    time_s: Array,
    feet: Mapping[str, Mapping[str, Array]],
    loads: Mapping[str, FootLoad] | None = None,
    match_window_s: float = 0.1,
    threshold_n: float = 20.0,
    min_contact_s: float = 0.1,
    cutoff_hz: float | None = 7.0,
) -> list[GaitEvent]:
    """All IC/TO events of the feet in ``feet`` (side -> markers), time-ordered.

    Plate events (from ``loads``, side -> FootLoad, e.g. ``assign_plates(...).feet``) win; a
    kinematic event of the same side and kind within ``match_window_s`` (s) of a plate event
    is folded into it as ``kinematic_error_s``; the other kinematic events (steps off the
    plates) are kept with source 'kinematic'."""
    out: list[GaitEvent] = []
    for side, markers in feet.items():
        _check_side(side)
        kin = kinematic_events(time_s, markers, side, cutoff_hz=cutoff_hz)
        plate = plate_events(loads[side], threshold_n, min_contact_s) if loads and side in loads else []
        used: set[int] = set()
        for ev in plate:
            best, err = -1, math.inf
            for i, k in enumerate(kin):
                if k.kind == ev.kind and i not in used and abs(k.time_s - ev.time_s) < abs(err):
                    best, err = i, k.time_s - ev.time_s
            if best >= 0 and abs(err) <= match_window_s:
                used.add(best)
                out.append(GaitEvent(side, ev.kind, ev.time_s, "plate", err))
            else:
                out.append(ev)
        for i, k in enumerate(kin):
            if i in used:
                continue
            if any(p.kind == k.kind and abs(p.time_s - k.time_s) <= match_window_s for p in plate):
                continue
            out.append(k)
    return sorted(out, key=lambda e: (e.time_s, e.side))


# --------------------------------------------------------------------------- strides


def strides(events: list[GaitEvent], side: str) -> list[Stride]:
    """Strides of one foot: each IC to the next IC of the same foot that has a TO of that
    foot between them (the first such TO); pairs without a TO inside are skipped."""
    _check_side(side)
    ics = sorted(e.time_s for e in events if e.side == side and e.kind == IC)
    tos = sorted(e.time_s for e in events if e.side == side and e.kind == TO)
    out: list[Stride] = []
    for a, b in zip(ics[:-1], ics[1:]):
        inside = [x for x in tos if a < x < b]
        if inside:
            out.append(Stride(side, a, inside[0], b))
    return out


def normalize_to_cycle(time_s: Array, values: Array, stride: Stride, points: int = 101) -> Array:
    """``values`` (frames, ...) at ``time_s`` (s) resampled at ``points`` instants evenly
    spread over the stride, 0..100 % (linear interpolation). An output point takes NaN if a
    sample it interpolates from (with non-zero weight) is NaN. Raises
    StrideOutOfRangeError if the stride is not inside ``time_s``."""
    t, v = _check_series(time_s, values, "values")
    if points < 2:
        raise InvalidEventInputError(f"points: expected >= 2, got {points!r}")
    if not (t[0] - 1e-9 <= stride.start_s < stride.end_s <= t[-1] + 1e-9):
        raise StrideOutOfRangeError(
            f"stride: expected {stride.start_s:.4f}..{stride.end_s:.4f} s inside the data "
            f"{t[0]:.4f}..{t[-1]:.4f} s")
    x = np.clip(np.linspace(stride.start_s, stride.end_s, points), t[0], t[-1])
    j = np.clip(np.searchsorted(t, x, side="right") - 1, 0, t.size - 2)
    w = (x - t[j]) / (t[j + 1] - t[j])
    shape = (points,) + (1,) * (v.ndim - 1)
    w = w.reshape(shape)
    y0, y1 = v[j], v[j + 1]
    with np.errstate(invalid="ignore"):
        out = np.where(w == 0, y0, np.where(w == 1, y1, (1 - w) * y0 + w * y1))
    return out
