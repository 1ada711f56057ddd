"""Force plates to foot loads: contact threshold, resampling to the frames, combining wrenches,
which foot stands on which plate, and which foot body carries the load (MODEL-NOTES item 8)."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from legfoot_ros.core.forceplates import (
    SHARED,
    InvalidFootMarkersError,
    InvalidPlateError,
    apply_contact_threshold,
    assign_plates,
    box_average,
    box_average_window,
    combine_wrenches,
    loaded_body,
    plate_records_to_lab,
    resample_plate,
)
from legfoot_ros.core.trial import ForcePlateData

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
CHIBA = DATA / "chiba_msfoot"

# --------------------------------------------------------------------------- synthetic feet and plates

# Right foot, foot frame (x forward, y left, z up), heel M9 at the origin; a left foot mirrors y.
# Midtarsal point (M5+M6)/2 at x = 0.095 m, MTP point (M3+M4)/2 at x = 0.17 m, M2 on the axis.
FOOT = {
    "M1": (0.24, 0.030, 0.025), "M2": (0.20, 0.000, 0.030), "M3": (0.18, 0.035, 0.025),
    "M4": (0.16, -0.040, 0.020), "M5": (0.10, 0.030, 0.050), "M6": (0.09, -0.035, 0.030),
    "M7": (0.03, 0.030, 0.090), "M8": (0.02, -0.030, 0.080), "M9": (0.00, 0.000, 0.030),
}
MIDTARSAL_X, MTP_X = 0.095, 0.17
RATE, PLATE_RATE = 150.0, 1500.0


def foot_markers(heel_xyz: np.ndarray, side: str) -> dict[str, np.ndarray]:
    """Protocol markers of a foot whose heel point (sole level) follows ``heel_xyz`` (frames, 3)."""
    mirror = np.array([1.0, -1.0 if side == "left" else 1.0, 1.0])
    return {m: heel_xyz + np.asarray(p) * mirror for m, p in FOOT.items()}


def plate(name: str, x0: float, x1: float, y0: float, y1: float, t: np.ndarray, force: np.ndarray,
          cop: np.ndarray, free: np.ndarray | None = None) -> ForcePlateData:
    corners = np.array([[x1, y0, 0.0], [x0, y0, 0.0], [x0, y1, 0.0], [x1, y1, 0.0]])  # clockwise, as in C3D files
    return ForcePlateData(name, 1.0 / (t[1] - t[0]), t, force, cop,
                          np.zeros_like(force) if free is None else free, corners)


def stance_plate(name, x0, x1, y0, y1, t, ic, to, heel_x, heel_y, weight=700.0) -> ForcePlateData:
    """A plate loaded by one flat-foot stance from ``ic`` to ``to`` (s): fast 15 ms edges, a
    COP walking from 2 cm ahead of the heel to 24 cm (heel -> toes)."""
    tau = np.clip((t - ic) / (to - ic), 0.0, 1.0)
    ramp = np.clip((t - ic) / 0.015, 0, 1) * np.clip((to - t) / 0.015, 0, 1)
    fz = weight * ramp * (1.0 - 0.25 * np.sin(np.pi * tau) ** 2)
    force = np.stack([-0.15 * fz * np.cos(np.pi * tau), 0.02 * fz, fz], axis=1)
    cop = np.stack([heel_x + 0.02 + 0.22 * tau, np.full_like(t, heel_y), np.zeros_like(t)], axis=1)
    cop[fz <= 0] = np.nan
    free = np.zeros_like(force)
    free[:, 2] = 2.0 * np.sin(np.pi * tau) * (fz > 0)
    return plate(name, x0, x1, y0, y1, t, force, cop, free)


def walk(t: np.ndarray, steps: list[tuple[float, float, float]], y: float, side: str,
         height: float = 0.05, width_s: float = 0.02) -> dict[str, np.ndarray]:
    """Markers of a foot walking through flat stances ``steps`` = [(ic, to, heel x)] (s, s, m).
    The foot rises by ``height`` in a smooth step (normal CDF, ``width_s``) centred on each TO and
    comes down by the same step centred on the next IC, so that its vertical velocity has a
    Gaussian peak exactly at TO and a trough exactly at IC (the features of the foot-velocity
    algorithm); forward it moves between stances with a speed peaking at mid-swing."""
    from scipy.special import ndtr

    heel = np.zeros((t.size, 3))
    heel[:, 1] = y
    heel[:, 0] = steps[0][2]
    for (ic, to, x), nxt in zip(steps, steps[1:] + [None]):
        if nxt is None:
            heel[t >= ic, 0] = x
            continue
        heel[:, 2] += height * (ndtr((t - to) / width_s) - ndtr((t - nxt[0]) / width_s))
        st = (t >= ic) & (t <= to)
        heel[st, 0] = x
        sw = (t > to) & (t < nxt[0])
        s = (t[sw] - to) / (nxt[0] - to)
        heel[sw, 0] = x + (nxt[2] - x) * (s - np.sin(2 * np.pi * s) / (2 * np.pi))
    return foot_markers(heel, side)


@pytest.fixture(scope="module")
def two_plate_walk():
    """Right foot on plate A (x 0..0.5 m) from 0.20 to 0.86 s, left foot on plate B
    (x 0.6..1.1 m) from 0.75 to 1.41 s; the right foot swings over B while the left stands on it."""
    t = np.arange(0.0, 1.6, 1 / RATE)
    tp = np.arange(0.0, 1.6, 1 / PLATE_RATE)
    right = walk(t, [(-0.90, -0.24, -1.15), (0.20, 0.86, 0.05), (1.30, 1.96, 1.25)], -0.08, "right")
    left = walk(t, [(-0.35, 0.31, -0.55), (0.75, 1.41, 0.65), (1.85, 2.51, 1.85)], 0.08, "left")
    plates = [stance_plate("A", 0.0, 0.5, -0.25, 0.25, tp, 0.20, 0.86, 0.05, -0.08),
              stance_plate("B", 0.6, 1.1, -0.25, 0.25, tp, 0.75, 1.41, 0.65, 0.08)]
    return t, {"right": right, "left": left}, plates


# --------------------------------------------------------------------------- threshold, resampling, combining


def test_contact_threshold_zeroes_subthreshold_force_and_nans_their_cop():
    """Samples below 20 N get zero force and free moment and a NaN COP; loaded samples keep
    their values; a NaN force sample stays NaN and is not contact; the input is not modified."""
    t = np.arange(6) / PLATE_RATE
    fz = np.array([0.0, 5.0, 19.9, 20.0, 400.0, np.nan])
    force = np.stack([np.full(6, 3.0), np.full(6, -2.0), fz], axis=1)
    cop = np.tile([0.3, 0.1, 0.0], (6, 1))
    free = np.tile([0.0, 0.0, 1.5], (6, 1))
    p = plate("P", 0, 0.4, 0, 0.6, t, force, cop, free)
    out, contact = apply_contact_threshold(p, 20.0)
    assert contact.tolist() == [False, False, False, True, True, False]
    assert np.all(out.force_n[:3] == 0) and np.all(out.free_moment_nm[:3] == 0)
    assert np.all(np.isnan(out.cop_m[[0, 1, 2, 5]])) and np.allclose(out.cop_m[3:5], [0.3, 0.1, 0.0])
    assert np.allclose(out.force_n[3:5], force[3:5]) and np.isnan(out.force_n[5, 2])
    assert p.force_n[1, 2] == 5.0 and np.all(np.isfinite(p.cop_m))
    with pytest.raises(InvalidPlateError, match="threshold_n"):
        apply_contact_threshold(p, -1.0)


def test_resample_averages_within_frames_and_weights_the_cop_by_vertical_force():
    """Box-car average over each frame interval, centred on the frame (10 plate samples per
    150 Hz frame; the two samples on the edges count half): a ramp averages to its value at the
    frame; the COP is the Fz-weighted mean over loaded samples only; the averaged wrench keeps
    the mean moment about the origin (free moment plus transfer); frames past the plate's
    recording are NaN."""
    tp = np.arange(300) / PLATE_RATE
    t = np.arange(45) / RATE
    fz = 100.0 + 1000.0 * tp
    force = np.stack([0.1 * fz, -0.05 * fz, fz], axis=1)
    cop = np.stack([0.2 + tp, 0.3 - 0.5 * tp, np.zeros_like(tp)], axis=1)
    free = np.zeros_like(force)
    free[:, 2] = 1.0
    unl = np.arange(95, 100)  # frame 10 (samples 95..105 around sample 100): first half unloaded
    force[unl] = 0.0
    cop[unl] = np.nan
    free[unl] = 0.0
    r = resample_plate(plate("P", 0, 1, 0, 1, tp, force, cop, free), t)
    assert r.rate_hz == pytest.approx(RATE) and r.force_n.shape == (t.size, 3)
    assert r.force_n[5, 2] == pytest.approx(100.0 + 1000.0 * t[5], rel=1e-12)
    j = np.arange(95, 106)
    w = np.ones(j.size)
    w[[0, -1]] = 0.5
    assert np.allclose(r.force_n[10], (w[:, None] * force[j]).sum(0) / w.sum())
    ok = j >= 100
    wf = w[ok] * force[j[ok], 2]
    assert np.allclose(r.cop_m[10], (wf[:, None] * cop[j[ok]]).sum(0) / wf.sum())
    moment = lambda f, p, m: np.cross(p, f) + m  # noqa: E731 - moment about the lab origin
    expected = (w[ok, None] * moment(force[j[ok]], cop[j[ok]], free[j[ok]])).sum(0) / w.sum()
    assert np.allclose(moment(r.force_n[10], r.cop_m[10], r.free_moment_nm[10]), expected)
    assert np.allclose(r.free_moment_nm[10, :2], 0.0, atol=1e-12)  # coplanar COPs: vertical
    assert np.all(np.isnan(r.force_n[31:])) and np.all(np.isnan(r.cop_m[31:]))


@pytest.mark.parametrize("seed", range(6))
def test_one_window_of_a_stream_averages_as_box_average(seed):
    """The live source's compiled one-frame average (direct weighted sums over the window)
    equals ``box_average`` (running sums and searchsorted over frame edges) for the frame
    between two others: two batches of 1000 Hz samples around a 100 Hz frame, with samples on
    both window edges (half weight), unknown forces, unloaded and COP-less samples, unknown
    free moments; no sample in the window gives NaN."""
    rng = np.random.default_rng(seed)
    t_prev, t_now, period = 0.49, 0.50, 0.01
    n = int(rng.integers(12, 22))
    ts = t_prev - 0.004 + 0.001 * np.arange(n)  # hits the edges 0.495 and 0.505 (to rounding)
    ts[np.argmin(np.abs(ts - 0.495))] = 0.5 * (t_prev + t_now)  # exactly on the edges
    ts[np.argmin(np.abs(ts - 0.505))] = 0.5 * (t_now + (t_now + period))
    force = np.column_stack([rng.normal(0, 50, n), rng.normal(0, 50, n), rng.uniform(-20, 800, n)])
    cop = np.column_stack([rng.uniform(0, 0.5, n), rng.uniform(0, 0.6, n), np.zeros(n)])
    free = np.column_stack([np.zeros(n), np.zeros(n), rng.normal(0, 3, n)])
    force[rng.integers(0, n)] = np.nan
    cop[rng.integers(0, n)] = np.nan
    free[rng.integers(0, n), 2] = np.nan
    f, c, m = box_average(ts, force, cop, free, np.array([t_prev, t_now, t_now + period]))
    out = np.empty(9)
    box_average_window(ts, force, cop, free, 0.5 * (t_prev + t_now), 0.5 * (t_now + (t_now + period)), out)
    np.testing.assert_allclose(out[0:3], f[1], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(out[3:6], c[1], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(out[6:9], m[1], rtol=1e-12, atol=1e-9)
    box_average_window(ts, force, cop, free, 1.0, 1.01, out)
    assert np.all(np.isnan(out))


def _records_to_lab_reference(rec, unit, rot, centre, in_plate, sign, lab, thr):
    """The force conversion of ``qtm_tsv`` (module docstring) and ``readers.plate_in_lab``,
    written out with numpy."""
    f, m, p = rec[:, 0:3].astype(float), rec[:, 3:6].astype(float), rec[:, 6:9].astype(float) * unit
    if in_plate:
        f, m, p = f @ rot.T, m @ rot.T, p @ rot.T + centre
    normal = rot[:, 2]
    with np.errstate(invalid="ignore"):
        free = m - np.cross(p - centre, f)
    free = (free @ normal)[:, None] * normal
    free[~np.isfinite(free)] = 0.0
    force, cop, freel = (sign * f) @ lab, p @ lab, (sign * free) @ lab
    off = ~(force[:, 2] >= thr)
    cop[off] = np.nan
    freel[off] = 0.0
    freel[~np.isfinite(freel)] = 0.0
    return force, (sign * m) @ lab, cop, freel


@pytest.mark.parametrize("in_plate", [True, False])
def test_compiled_plate_records_to_lab_follow_the_file_readers_formulas(in_plate):
    """QTM force records (float32, plate or capture axes, mm) of a plate turned 90° in its plane,
    with a lab frame rotated from the capture frame, to lab ground-on-foot force, moment, COP
    (NaN below the threshold) and free moment: the compiled conversion equals the numpy
    formulas of the file readers, unknown samples included."""
    rng = np.random.default_rng(3)
    n = 40
    rec = np.column_stack([rng.normal(0, 80, (n, 2)), rng.uniform(-900, 30, n), rng.normal(0, 40, (n, 3)),
                           rng.uniform(-250, 250, (n, 2)), np.zeros(n)]).astype(np.float32)
    rec[5] = np.nan
    rec[7, 6:9] = np.nan
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # plate x along capture y
    centre = np.array([0.3, 0.2, 0.0])
    lab = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # v_lab = v_file @ lab (Y up -> Z up)
    want = _records_to_lab_reference(rec, 1e-3, rot, centre, in_plate, -1.0, lab, 20.0)
    records = np.frombuffer(rec.tobytes(), dtype=np.float32).reshape(n, 9)  # as a packet's: read-only float32
    outs = [np.empty((n, 3)) for _ in range(4)]
    plate_records_to_lab(records, 1e-3, rot, centre, in_plate, -1.0, lab, 20.0, *outs)
    for got, w in zip(outs, want):
        np.testing.assert_allclose(got, w, rtol=1e-12, atol=1e-9)
    force, _, cop, free = outs
    assert np.isnan(force[5]).all() and np.isnan(cop[5]).all() and (free[5] == 0).all()
    loaded = force[:, 2] >= 20.0
    assert loaded.sum() > 10 and np.isnan(cop[~loaded]).all() and (free[~loaded] == 0).all()


def test_combine_wrenches_sums_forces_weights_cop_and_transfers_moments():
    """Two coplanar wrenches: F = F1 + F2, p = (Fz1 p1 + Fz2 p2)/(Fz1 + Fz2), T = T1 + T2 +
    sum (p_i - p) x F_i; the combination has the same moment about any point and a vertical T."""
    f = np.array([[[10.0, -20.0, 300.0]], [[-5.0, 30.0, 100.0]]])
    p = np.array([[[0.1, 0.2, 0.0]], [[0.4, 0.25, 0.0]]])
    m = np.array([[[0.0, 0.0, 1.0]], [[0.0, 0.0, -0.5]]])
    F, P, T = combine_wrenches(f, p, m)
    assert np.allclose(F[0], [5.0, 10.0, 400.0])
    assert np.allclose(P[0], (300 * p[0, 0] + 100 * p[1, 0]) / 400)
    q = np.array([1.3, -0.7, 0.4])
    assert np.allclose(np.cross(P[0] - q, F[0]) + T[0], sum(np.cross(p[i, 0] - q, f[i, 0]) + m[i, 0] for i in range(2)))
    assert np.allclose(T[0, :2], 0.0)


# --------------------------------------------------------------------------- foot on plate


def test_each_foot_steps_on_its_own_plate(two_plate_walk):
    """Right foot on A, left on B: each plate is owned by its foot for the whole contact
    (hysteresis through the light-load edges), each FootLoad carries its plate's force and
    plate index, nothing is flagged although the right foot swings over B while B is loaded."""
    t, feet, plates = two_plate_walk
    a = assign_plates(plates, feet, t)
    loaded = [np.flatnonzero(a.plates[i].force_n[:, 2] > 0) for i in range(2)]
    assert set(a.owner[0, loaded[0]]) == {"right"} and set(a.owner[1, loaded[1]]) == {"left"}
    r, lf = a["right"], a["left"]
    for load, i in ((r, 0), (lf, 1)):  # its own plate only, also in double support
        own = a.plates[i].force_n[:, 2] > 0
        assert np.allclose(load.force_n[own], a.plates[i].force_n[own]) and np.all(load.force_n[~own] == 0)
    assert (a.plates[0].force_n[:, 2] > 20)[a.plates[1].force_n[:, 2] > 20].any()  # double support happens
    assert set(r.plate_index[r.contact]) == {0} and set(lf.plate_index[lf.contact]) == {1}
    assert np.all(r.plate_index[~(a.plates[0].force_n[:, 2] > 0)] == -1)
    for load in (r, lf):
        assert not any(flag.any() for flag in load.flags.values())
        assert np.all(np.isnan(load.cop_m[~load.contact]))
    k = int(np.flatnonzero(r.contact)[10])
    ext = r.external_load(k)
    assert ext is not None and ext.body == r.body[k] and np.allclose(ext.force, r.force_n[k])
    assert r.external_load(0) is None


def test_crossover_step_follows_the_foot_not_the_plate_side():
    """Cross-over: the right foot lands on the plate lying on the left (y > 0) while the left
    foot stands on the plate on the right; owners follow the COP under each foot."""
    t = np.arange(0.0, 1.0, 1 / RATE)
    tp = np.arange(0.0, 1.0, 1 / PLATE_RATE)
    right = foot_markers(np.tile([0.05, 0.10, 0.0], (t.size, 1)), "right")
    left = foot_markers(np.tile([0.06, -0.12, 0.0], (t.size, 1)), "left")
    plates = [stance_plate("L-side", 0.0, 0.5, 0.0, 0.4, tp, 0.2, 0.8, 0.05, 0.10),
              stance_plate("R-side", 0.0, 0.5, -0.4, -0.002, tp, 0.1, 0.7, 0.06, -0.12)]
    a = assign_plates(plates, {"right": right, "left": left}, t)
    assert set(a.owner[0][a.plates[0].force_n[:, 2] > 0]) == {"right"}
    assert set(a.owner[1][a.plates[1].force_n[:, 2] > 0]) == {"left"}


def test_both_feet_on_one_plate_are_flagged_shared_and_assigned_to_neither():
    """Both feet standing on one plate: every loaded frame is 'shared', neither foot gets the
    force (NaN, flagged 'shared'), nothing is split between them."""
    t = np.arange(0.0, 0.6, 1 / RATE)
    tp = np.arange(0.0, 0.6, 1 / PLATE_RATE)
    right = foot_markers(np.tile([0.10, -0.10, 0.0], (t.size, 1)), "right")
    left = foot_markers(np.tile([0.10, 0.10, 0.0], (t.size, 1)), "left")
    fz = np.full(tp.size, 700.0)
    cop = np.tile([0.22, 0.0, 0.0], (tp.size, 1))  # between the feet
    p = plate("big", 0.0, 0.6, -0.3, 0.3, tp, np.stack([0 * fz, 0 * fz, fz], 1), cop)
    a = assign_plates([p], {"right": right, "left": left}, t)
    inside = (t > 0.01) & (t < 0.59)
    assert set(a.owner[0][inside]) == {SHARED}
    for side in ("right", "left"):
        assert a[side].flags["shared"][inside].all()
        assert np.all(np.isnan(a[side].force_n[inside])) and not a[side].contact[inside].any()


def test_second_foot_joining_a_plate_turns_it_shared_then_back():
    """A foot stands alone on a long plate, the other foot lands on it, then the first lifts
    off: owner first foot -> 'shared' while both are planted on it -> second foot."""
    t = np.arange(0.0, 1.2, 1 / RATE)
    tp = np.arange(0.0, 1.2, 1 / PLATE_RATE)
    right = walk(t, [(-1.0, 0.7, 0.05), (1.5, 2.0, 1.2)], -0.08, "right")
    left = walk(t, [(-1.0, -0.6, -0.6), (0.4, 2.0, 0.65)], 0.08, "left")
    wr = np.clip((0.7 - tp) / 0.3, 0, 1) * (tp < 0.7)
    wl = np.clip((tp - 0.4) / 0.3, 0, 1) * (tp >= 0.4)
    f = np.zeros((tp.size, 3))
    f[:, 2] = 700.0 * (wr + wl)
    xr, xl = 0.05 + 0.10, 0.65 + 0.10
    cop = np.zeros((tp.size, 3))
    cop[:, 0] = (wr * xr + wl * xl) / np.maximum(wr + wl, 1e-9)
    cop[:, 1] = (wr * -0.08 + wl * 0.08) / np.maximum(wr + wl, 1e-9)
    p = plate("long", 0.0, 1.0, -0.25, 0.25, tp, f, cop)
    a = assign_plates([p], {"right": right, "left": left}, t)
    o = a.owner[0]
    assert o[int(0.2 * RATE)] == "right" and o[int(0.55 * RATE)] == SHARED and o[int(0.9 * RATE)] == "left"
    seq = [x for i, x in enumerate(o) if x and (i == 0 or x != o[i - 1])]
    assert seq == ["right", SHARED, "left"]


def test_a_foot_on_two_plates_gets_their_sum():
    """Heel on plate A, forefoot on plate B: both plates go to that foot; force summed, COP
    Fz-weighted, moments transferred (same moment about the origin), flagged 'multi_plate',
    plate index = the plate with more vertical force."""
    t = np.arange(0.0, 0.5, 1 / RATE)
    tp = np.arange(0.0, 0.5, 1 / PLATE_RATE)
    right = foot_markers(np.tile([0.40, 0.0, 0.0], (t.size, 1)), "right")
    left = foot_markers(np.tile([-0.8, 0.2, 0.0], (t.size, 1)), "left")
    left["M9"][:, 2] += 0.2  # left foot elsewhere, in the air
    one = np.ones(tp.size)
    fa = np.stack([10 * one, 0 * one, 400 * one], 1)
    fb = np.stack([-4 * one, 3 * one, 250 * one], 1)
    ca = np.tile([0.45, 0.0, 0.0], (tp.size, 1))
    cb = np.tile([0.58, 0.01, 0.0], (tp.size, 1))
    ta = np.tile([0.0, 0.0, 0.5], (tp.size, 1))
    pa = plate("A", 0.0, 0.5, -0.25, 0.25, tp, fa, ca, ta)
    pb = plate("B", 0.504, 1.0, -0.25, 0.25, tp, fb, cb)
    a = assign_plates([pa, pb], {"right": right, "left": left}, t)
    r = a["right"]
    k = 30
    assert a.owner[0, k] == "right" and a.owner[1, k] == "right" and r.flags["multi_plate"][k]
    assert np.allclose(r.force_n[k], fa[0] + fb[0])
    assert np.allclose(r.cop_m[k], (400 * ca[0] + 250 * cb[0]) / 650)
    about_origin = np.cross(ca[0], fa[0]) + ta[0] + np.cross(cb[0], fb[0])
    assert np.allclose(np.cross(r.cop_m[k], r.force_n[k]) + r.free_moment_nm[k], about_origin)
    assert r.plate_index[k] == 0 and not a["left"].contact.any()


def test_assignment_errors_name_what_was_expected():
    """Marker arrays of the wrong length, unknown sides and plates with mismatched shapes are
    refused with named errors."""
    t = np.arange(10) / RATE
    p = plate("P", 0, 1, 0, 1, t, np.zeros((10, 3)), np.full((10, 3), np.nan))
    with pytest.raises(InvalidFootMarkersError, match=r"expected shape \(10, 3\)"):
        assign_plates([p], {"right": {"M9": np.zeros((9, 3))}}, t)
    with pytest.raises(InvalidFootMarkersError, match="'right'"):
        assign_plates([p], {"middle": {"M9": np.zeros((10, 3))}}, t)
    bad = plate("Q", 0, 1, 0, 1, t, np.zeros((10, 3)), np.zeros((9, 3)))
    with pytest.raises(InvalidPlateError, match="cop_m"):
        assign_plates([bad], {"right": {"M9": np.zeros((10, 3))}}, t)


# --------------------------------------------------------------------------- body under the COP


def test_cop_walking_heel_to_toe_loads_rearfoot_then_midfoot_then_toes():
    """A COP moving from behind the heel to beyond the hallux along a yawed, raised foot gives
    'rearfoot' up to the midtarsal point (M5+M6)/2, 'midfoot' up to the MTP point (M3+M4)/2,
    then 'toes', in that order; a NaN COP or a missing marker gives ''."""
    yaw = np.deg2rad(30.0)
    rot = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    s = np.linspace(-0.0195, 0.2605, 141)  # no sample exactly on a boundary
    n = s.size
    origin = np.array([0.3, -0.2, 0.0])
    markers = {m: np.tile(origin + rot @ np.asarray(p), (n, 1)) for m, p in FOOT.items()}
    cop = origin + (rot @ np.stack([s, np.full(n, 0.01), np.zeros(n)])).T
    body = loaded_body(cop, markers)
    expected = ["rearfoot" if x < MIDTARSAL_X else "midfoot" if x < MTP_X else "toes" for x in s]
    assert body == expected
    runs = [b for i, b in enumerate(body) if i == 0 or b != body[i - 1]]
    assert runs == ["rearfoot", "midfoot", "toes"]
    cop[5] = np.nan
    markers["M5"][7] = np.nan
    body = loaded_body(cop, markers)
    assert body[5] == "" and body[7] == "" and body[6] == expected[6]
    with pytest.raises(InvalidFootMarkersError, match="M6"):
        loaded_body(cop, {k: v for k, v in markers.items() if k != "M6"})


def test_synthetic_stance_body_sequence(two_plate_walk):
    """In the synthetic walk each stance's COP runs heel -> toes, so each foot's body sequence
    over its contact is rearfoot -> midfoot -> toes."""
    t, feet, plates = two_plate_walk
    a = assign_plates(plates, feet, t)
    for side in ("right", "left"):
        b = [x for x, c in zip(a[side].body, a[side].contact) if c]
        assert [x for i, x in enumerate(b) if i == 0 or x != b[i - 1]] == ["rearfoot", "midfoot", "toes"]


# --------------------------------------------------------------------------- real trials

MAP = {"M1": "HLX", "M2": "TOE", "M3": "DMT1", "M4": "DMT5", "M5": "NAV", "M6": "PMT5",
       "M7": "ANKM", "M8": "ANK", "M9": "HEE"}  # chiba_msfoot/SOURCE.txt landmark mapping


@lru_cache(maxsize=None)
def chiba_trial(name: str):
    """(time_s, feet, plates, events) of a chiba trial: through ``files.read_trial`` when the
    adapters are importable, else a minimal ezc3d reader (plates as ezc3d computes them)."""
    path = CHIBA / f"{name}.c3d"
    if not path.exists():
        pytest.skip(f"shared data not found: {path}")
    try:
        from legfoot_ros.files.trials import read_trial
    except ImportError:
        read_trial = None
    if read_trial is not None:
        tr = read_trial(path)
        t = tr.markers.time_s
        feet = {s: {m: tr.markers.trajectory(pre + lab) for m, lab in MAP.items()} for s, pre in (("right", "R"), ("left", "L"))}
        return t, feet, tr.plates, [(e.label, e.context, e.time_s) for e in tr.events]
    ezc3d = pytest.importorskip("ezc3d")
    c = ezc3d.c3d(str(path), extract_forceplat_data=True)
    h, prm = c["header"], c["parameters"]
    rate, arate = float(h["points"]["frame_rate"]), float(h["analogs"]["frame_rate"])
    labels = list(prm["POINT"]["LABELS"]["value"])
    pts = c["data"]["points"][:3] / 1000.0
    t = np.arange(pts.shape[2]) / rate
    feet = {s: {m: pts[:, labels.index(pre + lab), :].T.copy() for m, lab in MAP.items()}
            for s, pre in (("right", "R"), ("left", "L"))}
    plates = []
    for i, pl in enumerate(c["data"]["platform"]):
        f = pl["force"].T.astype(float)  # ezc3d: force of the plate on the foot, lab frame, N
        plates.append(ForcePlateData(f"FP{i + 1}", arate, np.arange(f.shape[0]) / arate, f,
                                     pl["center_of_pressure"].T / 1000.0, pl["Tz"].T / 1000.0, pl["corners"].T / 1000.0))
    ev, first = prm["EVENT"], h["points"]["first_frame"]
    events = [(lab, ctx, float(tt) - first / rate)
              for lab, ctx, tt in zip(ev["LABELS"]["value"], ev["CONTEXTS"]["value"], np.array(ev["TIMES"]["value"])[1])]
    return t, feet, plates, events


@pytest.mark.parametrize("name, expected", [
    ("walkNorm_NP1023a03", {"FP1": {"right"}, "FP2": set(), "FP3": {"left"}, "FP4": {"left"}}),
    ("walkNorm_NP1023a04", {"FP1": {"left"}, "FP2": set(), "FP3": {"right"}, "FP4": {"right"}}),
    ("walkNorm_NP1001a16", {"FP1": {"right"}, "FP2": set(), "FP3": {"left"}, "FP4": {"left"}}),
])
def test_real_trials_assign_plates_as_the_source_describes(name, expected):
    """On the chiba C3D trials every loaded plate goes wholly to the foot that SOURCE.txt names
    (right on FP1 in a03/a16, right on FP3 and FP4 in a04, FP2 never loaded), with no shared,
    unmatched or multi-plate frames, and each stance's COP runs rearfoot -> midfoot -> toes."""
    t, feet, plates, _ = chiba_trial(name)
    a = assign_plates(plates, feet, t)
    for i, p in enumerate(plates):
        owners = set(a.owner[i]) - {""}
        assert owners == expected[p.name], (p.name, owners)
    for side in ("right", "left"):
        load = a[side]
        assert not load.flags["shared"].any() and not load.flags["multi_plate"].any()
        c = load.contact
        d = np.diff(np.concatenate(([0], c.astype(int), [0])))
        for start, stop in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
            b = [x for x in load.body[start:stop]]
            rank = [{"rearfoot": 0, "midfoot": 1, "toes": 2}[x] for x in b]
            assert rank[0] == 0 and rank[-1] == 2
            # mostly monotonic: a few frames of COP jitter at a boundary are tolerated
            assert np.sum(np.diff(rank) < 0) <= 2


# --------------------------------------------------------------------------- slow reference of assign_plates
#
# A direct, per-frame implementation of the rules documented in ``assign_plates`` /
# ``resample_plate`` / ``apply_contact_threshold`` / ``loaded_body`` (plain Python loops, no
# shared code with the module), against which the optimized implementation is checked on the
# real trials: identical owners, contacts, bodies, plate indices and flags, forces equal to
# rounding.

def _ref_threshold(p: ForcePlateData, thr: float) -> ForcePlateData:
    force = np.array(p.force_n, dtype=float)
    cop = np.array(p.cop_m, dtype=float)
    free = np.array(p.free_moment_nm, dtype=float)
    for i in range(force.shape[0]):
        fz = force[i, 2]
        if np.isnan(fz):
            cop[i] = np.nan
        elif fz < thr:
            force[i] = 0.0
            free[i] = 0.0
            cop[i] = np.nan
    return ForcePlateData(p.name, p.rate_hz, np.array(p.time_s, dtype=float), force, cop, free,
                          np.array(p.corners_m, dtype=float))


def _ref_resample(p: ForcePlateData, t: np.ndarray) -> ForcePlateData:
    """Per frame: weight 1 for samples strictly inside the frame interval, 1/2 on an edge."""
    pt = p.time_s
    edges = np.concatenate(([t[0] - (t[1] - t[0]) / 2], 0.5 * (t[1:] + t[:-1]), [t[-1] + (t[-1] - t[-2]) / 2]))
    eps = 1e-6 * float(np.median(np.diff(pt)))
    force, cop, free = np.full((t.size, 3), np.nan), np.full((t.size, 3), np.nan), np.full((t.size, 3), np.nan)
    for k in range(t.size):
        a, b = edges[k], edges[k + 1]
        w = ((pt > a + eps) & (pt < b - eps)) + 0.5 * ((np.abs(pt - a) <= eps) | (np.abs(pt - b) <= eps))
        sel = np.flatnonzero(w)
        n = 0.0
        sf, st, sfz, sfzp, spxf, sfl = np.zeros(3), np.zeros(3), 0.0, np.zeros(3), np.zeros(3), np.zeros(3)
        for i in sel:
            f = p.force_n[i]
            if not np.all(np.isfinite(f)):
                continue
            n += w[i]
            sf += w[i] * f
            st += w[i] * np.where(np.isfinite(p.free_moment_nm[i]), p.free_moment_nm[i], 0.0)
            c = p.cop_m[i]
            if np.all(np.isfinite(c)) and f[2] > 0:
                sfz += w[i] * f[2]
                sfzp += w[i] * f[2] * c
                spxf += w[i] * np.cross(c, f)
                sfl += w[i] * f
        if n <= 0:
            continue
        force[k] = sf / n
        if sfz > 0:
            cop[k] = sfzp / sfz
            free[k] = (st + spxf - np.cross(cop[k], sfl)) / n
        else:
            free[k] = st / n
    return ForcePlateData(p.name, 1.0 / float(np.median(np.diff(t))), t.copy(), force, cop, free,
                          np.array(p.corners_m, dtype=float))


def _ref_cross(o, a, b) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _ref_hull(points: np.ndarray):
    """CCW convex hull (monotone chain) of the finite distinct points, None if not an area."""
    pts = sorted({(float(x), float(y)) for x, y in points if np.isfinite(x) and np.isfinite(y)})
    if len(pts) < 3:
        return None
    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and _ref_cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and _ref_cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    hull = lower[:-1] + upper[:-1]
    return hull if len(hull) >= 3 else None


def _ref_area(poly) -> float:
    return 0.5 * sum(poly[i][0] * poly[(i + 1) % len(poly)][1] - poly[(i + 1) % len(poly)][0] * poly[i][1]
                     for i in range(len(poly)))


def _ref_distance(point, poly) -> float:
    if poly is None or not np.all(np.isfinite(point)):
        return np.nan
    px, py = point
    if all(_ref_cross(poly[i], poly[(i + 1) % len(poly)], (px, py)) >= 0 for i in range(len(poly))):
        return 0.0
    best = np.inf
    for i in range(len(poly)):
        (ax, ay), (bx, by) = poly[i], poly[(i + 1) % len(poly)]
        ex, ey = bx - ax, by - ay
        s = min(max(((px - ax) * ex + (py - ay) * ey) / (ex * ex + ey * ey), 0.0), 1.0)
        best = min(best, float(np.hypot(px - ax - s * ex, py - ay - s * ey)))
    return best


def _ref_overlap(poly, plate_poly) -> float:
    """Fraction of the foot polygon over the plate (Sutherland-Hodgman), 0 without polygon."""
    if poly is None or _ref_area(poly) <= 0:
        return 0.0
    out = list(poly)
    for i in range(len(plate_poly)):
        a, b = plate_poly[i], plate_poly[(i + 1) % len(plate_poly)]
        inp, out = out, []
        for j in range(len(inp)):
            cur, prev = inp[j], inp[j - 1]
            sc, sp = _ref_cross(a, b, cur), _ref_cross(a, b, prev)
            cut = (prev[0] + (cur[0] - prev[0]) * (sp / (sp - sc)), prev[1] + (cur[1] - prev[1]) * (sp / (sp - sc))) \
                if (sc >= 0) != (sp >= 0) else None
            if sc >= 0:
                if sp < 0:
                    out.append(cut)
                out.append(cur)
            elif sp >= 0:
                out.append(cut)
    return _ref_area(out) / _ref_area(poly) if len(out) >= 3 else 0.0


def _ref_planted(markers, t, height, speed) -> np.ndarray:
    out = np.zeros(t.size, dtype=bool)
    for label in ("M1", "M2", "M3", "M4", "M5", "M6", "M9"):
        if label not in markers or not np.any(np.isfinite(markers[label][:, 2])):
            continue
        x = np.asarray(markers[label], dtype=float)
        zmin = np.nanmin(x[:, 2])
        v = np.gradient(x[:, :2], t, axis=0)
        for k in range(t.size):
            if x[k, 2] <= zmin + height and np.hypot(v[k, 0], v[k, 1]) <= speed:
                out[k] = True
    return out


def _ref_body(cop, markers) -> list[str]:
    out = []
    for k in range(cop.shape[0]):
        heel = markers["M9"][k, :2]
        mtp = 0.5 * (markers["M3"][k, :2] + markers["M4"][k, :2])
        mid = 0.5 * (markers["M5"][k, :2] + markers["M6"][k, :2])
        toe = markers["M2"][k, :2] if "M2" in markers and np.all(np.isfinite(markers["M2"][k, :2])) else mtp
        with np.errstate(invalid="ignore", divide="ignore"):
            axis = (toe - heel) / np.linalg.norm(toe - heel)
        s, s_mt, s_mtp = (float(np.dot(x - heel, axis)) for x in (cop[k, :2], mid, mtp))
        if not (np.isfinite(s) and np.isfinite(s_mt) and np.isfinite(s_mtp)):
            out.append("")
        else:
            out.append("rearfoot" if s < s_mt else "midfoot" if s < s_mtp else "toes")
    return out


_REF_AT_FRAMES: dict[tuple[int, int, float], tuple[ForcePlateData, np.ndarray, ForcePlateData]] = {}


def _ref_at_frames(p: ForcePlateData, t: np.ndarray, thr: float) -> ForcePlateData:
    """The plate thresholded and resampled to the frames, by the reference; kept for the same
    plate and frame times (the real trials' several parameter variants share it)."""
    key = (id(p), id(t), thr)
    hit = _REF_AT_FRAMES.get(key)
    if hit is not None and hit[0] is p and hit[1] is t:
        return hit[2]
    q = _ref_threshold(p, thr)
    if not (q.time_s.shape == t.shape and np.allclose(q.time_s, t, rtol=0, atol=1e-9)):
        q = _ref_resample(q, t)
    _REF_AT_FRAMES[key] = (p, t, q)
    return q


def reference_assign_plates(plates, feet, t, threshold_n=20.0, max_cop_distance_m=0.05, release_distance_m=0.10,
                            min_overlap=0.15, planted_height_m=0.03, planted_speed_m_s=1.0) -> dict:
    """The documented rule of ``assign_plates``, frame by frame; returns owner, frame plates and
    per side force/cop/free/body/contact/plate_index/flags/plate_samples."""
    n = t.size
    sides = [s for s in ("right", "left") if s in feet]
    at_frames = [_ref_at_frames(p, t, threshold_n) for p in plates]
    polys = {s: [_ref_hull(np.array([feet[s][m][k, :2] if m in feet[s] else (np.nan, np.nan)
                                     for m in ("M1", "M2", "M3", "M4", "M5", "M6", "M9")])) for k in range(n)]
             for s in sides}
    planted = {s: _ref_planted(feet[s], t, planted_height_m, planted_speed_m_s) for s in sides}
    owner = np.full((len(plates), n), "", dtype=object)
    sharing = [[set() for _ in range(n)] for _ in plates]
    for ip, p in enumerate(at_frames):
        plate_poly = _ref_hull(p.corners_m[:, :2])
        fz = p.force_n[:, 2]
        k = 0
        while k < n:
            if not (np.isfinite(fz[k]) and fz[k] > 0):
                k += 1
                continue
            start = k
            while k < n and np.isfinite(fz[k]) and fz[k] > 0:
                k += 1
            run = range(start, k)  # a loaded run
            frames = [j for j in run if fz[j] >= threshold_n]
            state = None
            for j in frames:
                d = {s: _ref_distance(p.cop_m[j, :2], polys[s][j]) for s in sides}
                on = [s for s in sides if planted[s][j] and (
                    _ref_overlap(polys[s][j], plate_poly) >= min_overlap or d[s] <= max_cop_distance_m)]
                if state is not None and state not in on and not d[state] > release_distance_m:
                    on.append(state)
                if len(on) >= 2:
                    owner[ip, j], sharing[ip][j], state = "shared", set(on), None
                elif state is not None and (not d[state] > release_distance_m or state in on):
                    owner[ip, j] = state
                else:
                    near = sorted((d[s], s) for s in sides if d[s] <= max_cop_distance_m)
                    state = near[0][1] if near else on[0] if len(on) == 1 else None
                    owner[ip, j] = state or "unmatched"
            for j in run:
                if frames and fz[j] < threshold_n:
                    nearest = min(frames, key=lambda x: (abs(x - j), x))
                    owner[ip, j], sharing[ip][j] = owner[ip, nearest], sharing[ip][nearest]
    out = {"owner": owner, "plates": at_frames}
    edges = np.concatenate(([t[0] - (t[1] - t[0]) / 2], 0.5 * (t[1:] + t[:-1]), [t[-1] + (t[-1] - t[-2]) / 2]))
    for s in sides:
        force, cop, free = np.zeros((n, 3)), np.full((n, 3), np.nan), np.zeros((n, 3))
        plate_index = np.full(n, -1)
        flags = {name: np.zeros(n, dtype=bool) for name in ("shared", "multi_plate", "cop_off_foot")}
        for k in range(n):
            mine = [ip for ip in range(len(plates)) if owner[ip, k] == s]
            if any(s in sharing[ip][k] for ip in range(len(plates))):
                flags["shared"][k] = True
                force[k] = cop[k] = free[k] = np.nan
                continue
            flags["multi_plate"][k] = len(mine) >= 2
            if mine:
                plate_index[k] = max(mine, key=lambda ip: (at_frames[ip].force_n[k, 2], -ip))
            fs = [np.nan_to_num(at_frames[ip].force_n[k]) for ip in mine]
            ps = [at_frames[ip].cop_m[k] for ip in mine]
            loaded = [i for i in range(len(mine)) if np.all(np.isfinite(ps[i])) and fs[i][2] > 0]
            force[k] = sum(fs, np.zeros(3))
            if any(not np.all(np.isfinite(at_frames[ip].force_n[k])) for ip in mine):
                force[k] = np.nan
            free[k] = sum((np.nan_to_num(at_frames[ip].free_moment_nm[k]) for ip in mine), np.zeros(3))
            sfz = sum(fs[i][2] for i in loaded)
            if sfz > 0:
                cop[k] = sum(fs[i][2] * ps[i] for i in loaded) / sfz
                free[k] += sum(np.cross(ps[i] - cop[k], fs[i]) for i in loaded)
        contact = np.isfinite(force[:, 2]) & (np.nan_to_num(force[:, 2]) >= threshold_n)
        cop[~contact] = np.nan
        for k in np.flatnonzero(contact):
            flags["cop_off_foot"][k] = _ref_distance(cop[k, :2], polys[s][k]) > release_distance_m
        body = _ref_body(cop, feet[s]) if all(m in feet[s] for m in ("M9", "M3", "M4", "M5", "M6")) else [""] * n
        samples = {}
        for ip, p in enumerate(plates):  # the samples as given: the events' crossings on the force itself
            involved = [owner[ip, k] == s or s in sharing[ip][k] for k in range(n)]
            if not any(involved):
                continue
            fz = np.zeros(p.time_s.size)
            for i, ti in enumerate(p.time_s):
                k = int(np.searchsorted(edges, ti, side="right")) - 1
                raw = p.force_n[i, 2]
                if 0 <= k < n and involved[k] and owner[ip, k] != s:
                    fz[i] = np.nan  # shared with the other foot: unknown
                elif 0 <= k < n and (owner[ip, k] == s or (np.isfinite(raw) and raw < threshold_n)):
                    fz[i] = raw  # this foot's frames, and every sample below the threshold (no contact)
            samples[ip] = (p.time_s, fz)
        out[s] = dict(force_n=force, cop_m=cop, free_moment_nm=free, body=body, contact=contact,
                      plate_index=plate_index, flags=flags, plate_samples=samples)
    return out


def assert_matches_reference(plates, feet, t, **kw) -> None:
    a = assign_plates(plates, feet, t, **kw)
    ref = reference_assign_plates(plates, feet, t, **kw)
    assert a.owner.shape == ref["owner"].shape and a.owner.tolist() == ref["owner"].tolist()
    close = dict(rtol=1e-12, atol=1e-9, equal_nan=True)
    for p, q in zip(a.plates, ref["plates"]):
        for attr in ("force_n", "cop_m", "free_moment_nm"):
            np.testing.assert_allclose(getattr(p, attr), getattr(q, attr), **close, err_msg=f"{p.name} {attr}")
    for side in feet:
        load, r = a[side], ref[side]
        for attr in ("force_n", "cop_m", "free_moment_nm"):
            np.testing.assert_allclose(getattr(load, attr), r[attr], **close, err_msg=f"{side} {attr}")
        assert load.body == r["body"], side
        assert np.array_equal(load.contact, r["contact"]) and np.array_equal(load.plate_index, r["plate_index"])
        assert load.flags.keys() == r["flags"].keys()
        for name, flag in load.flags.items():
            assert np.array_equal(flag, r["flags"][name]), (side, name)
        assert load.plate_samples.keys() == r["plate_samples"].keys()
        for ip, (pt, fz) in load.plate_samples.items():
            assert np.array_equal(pt, r["plate_samples"][ip][0])
            np.testing.assert_array_equal(fz, r["plate_samples"][ip][1])


@lru_cache(maxsize=None)
def rehazenter_trial():
    """(time_s, feet, plates) of the rehazenter walking trial, protocol markers by its marker map."""
    path = DATA / "rehazenter_2014001" / "2014001_C1_01.c3d"
    if not path.exists():
        pytest.skip(f"shared data not found: {path}")
    try:
        from legfoot_ros.files.marker_maps import load_marker_map
        from legfoot_ros.files.trials import read_trial
    except ImportError:
        pytest.skip("adapters not importable")
    from legfoot_ros.core.protocol import apply_marker_map

    tr = read_trial(path)
    mm = load_marker_map("rehazenter_2014001")
    feet = {s: apply_marker_map(tr.markers, mm, s).positions for s in ("right", "left")}
    return tr.markers.time_s, feet, tr.plates


REFERENCE_VARIANTS = {
    "defaults": {},
    "10N-tight": {"threshold_n": 10.0, "max_cop_distance_m": 0.0, "release_distance_m": 0.02, "min_overlap": 0.6},
    "strict": {"max_cop_distance_m": 0.01, "release_distance_m": 0.01, "min_overlap": 1.0, "planted_speed_m_s": 0.3},
}


@pytest.mark.parametrize("name, variant", [
    *((name, "defaults") for name in ("walkNorm_NP1023a03", "walkNorm_NP1023a04", "walkNorm_NP1001a16",
                                      "2014001_C1_01")),
    *((name, variant) for name in ("walkNorm_NP1023a04", "2014001_C1_01") for variant in ("10N-tight", "strict"))])
def test_assign_plates_matches_the_per_frame_reference_on_real_trials(name, variant):
    """The vectorised/compiled assignment gives what the documented rule gives frame by frame
    (slow reference above) on the three chiba trials and the rehazenter trial (with 'shared'
    frames) at the defaults, and on chiba a04 and the rehazenter trial at parameters that
    exercise 'unmatched', hysteresis releases and 'cop_off_foot': owners, contacts, bodies,
    plate indices, flags and plate samples identical; forces, COPs and free moments equal to
    rounding."""
    if name.startswith("walkNorm"):
        t, feet, plates, _ = chiba_trial(name)
    else:
        t, feet, plates = rehazenter_trial()
    assert_matches_reference(plates, feet, t, **REFERENCE_VARIANTS[variant])


def test_assign_plates_matches_the_reference_on_synthetic_cases(two_plate_walk):
    """Also where the real trials have no example: a foot on two plates (sum, 'multi_plate'),
    a second foot joining a plate ('shared' then handed over), plates already at the frame
    times (no resampling), a foot without markers over the plate ('unmatched')."""
    t, feet, plates = two_plate_walk
    assert_matches_reference(plates, feet, t)
    tf = np.arange(0.0, 0.5, 1 / RATE)
    right = foot_markers(np.tile([0.40, 0.0, 0.0], (tf.size, 1)), "right")
    left = foot_markers(np.tile([-0.8, 0.2, 0.0], (tf.size, 1)), "left")
    one = np.ones(tf.size)
    pa = plate("A", 0.0, 0.5, -0.25, 0.25, tf, np.stack([10 * one, 0 * one, 400 * one], 1),
               np.tile([0.45, 0.0, 0.0], (tf.size, 1)), np.tile([0.0, 0.0, 0.5], (tf.size, 1)))
    pb = plate("B", 0.504, 1.0, -0.25, 0.25, tf, np.stack([-4 * one, 3 * one, 250 * one], 1),
               np.tile([0.58, 0.01, 0.0], (tf.size, 1)))
    far = plate("C", 2.0, 2.5, -0.25, 0.25, tf, np.stack([0 * one, 0 * one, 300 * one], 1),
                np.tile([2.2, 0.0, 0.0], (tf.size, 1)))
    assert_matches_reference([pa, pb, far], {"right": right, "left": left}, tf)
    t = np.arange(0.0, 1.2, 1 / RATE)
    tp = np.arange(0.0, 1.2, 1 / PLATE_RATE)
    right = walk(t, [(-1.0, 0.7, 0.05), (1.5, 2.0, 1.2)], -0.08, "right")
    left = walk(t, [(-1.0, -0.6, -0.6), (0.4, 2.0, 0.65)], 0.08, "left")
    wr = np.clip((0.7 - tp) / 0.3, 0, 1) * (tp < 0.7)
    wl = np.clip((tp - 0.4) / 0.3, 0, 1) * (tp >= 0.4)
    f = np.zeros((tp.size, 3))
    f[:, 2] = 700.0 * (wr + wl)
    cop = np.zeros((tp.size, 3))
    cop[:, 0] = (wr * 0.15 + wl * 0.75) / np.maximum(wr + wl, 1e-9)
    cop[:, 1] = (wr * -0.08 + wl * 0.08) / np.maximum(wr + wl, 1e-9)
    assert_matches_reference([plate("long", 0.0, 1.0, -0.25, 0.25, tp, f, cop)], {"right": right, "left": left}, t)
