"""Plausibility of gait events (``core.event_checks``): the foot's state at a kinematic event,
the sequence and spacing of each foot's events, the strides excluded from the means; on a
synthetic walk whose true events are known by construction, on a shared trial cut so that its
last swing ends in a false trough, and on the shared trials as they are (nothing real excluded)."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from legfoot_ros.core.event_checks import (
    MIN_SAME_KIND_FRACTION,
    STANCE_BOUNDS,
    STATE_WINDOW_S,
    STRIDE_BOUNDS,
    SWING_BOUNDS,
    check_events,
    trial_stride_time,
)
from legfoot_ros.core.events import IC, TO, GaitEvent, strides
from test_core_forceplates import RATE, walk

FRAME = 1.0 / RATE
STRIDE, STANCE = 1.10, 0.66
ICS = [0.20 + i * STRIDE for i in range(5)]  # the right foot's true ICs; TO = IC + STANCE
HEEL_X = [-1.0 + 1.2 * i for i in range(5)]
SWING_HEIGHT_M = 0.05
"""The synthetic foot rises this far in swing (``walk``): its sole markers are 5 cm above their
floor in mid-swing (the planted rule asks for 3 cm)."""


@pytest.fixture(scope="module")
def right_walk():
    t = np.arange(0.0, 4.8, FRAME)
    return t, walk(t, [(ic, ic + STANCE, x) for ic, x in zip(ICS, HEEL_X)], -0.08, "right",
                   height=SWING_HEIGHT_M)


def ev(kind: str, t: float, source: str = "kinematic", side: str = "right", label: str = "") -> GaitEvent:
    return GaitEvent(side, kind, t, source, label=label)


def true_events(source: str = "kinematic") -> list[GaitEvent]:
    """Every true event of the right foot inside the data, by construction."""
    return sorted([ev(IC, ic, source) for ic in ICS] + [ev(TO, ic + STANCE, source) for ic in ICS[:-1]],
                  key=lambda e: e.time_s)


def codes(check) -> list[str]:
    return [w.code for w in check.warnings]


def test_true_events_pass_and_make_every_stride(right_walk):
    """The true events of a regular walk: nothing dropped or doubtful, every stride included,
    the trial's stride time the constructed one."""
    t, foot = right_walk
    for source in ("kinematic", "plate", "file"):
        c = check_events(true_events(source), time_s=t, feet={"right": foot})
        assert c.findings == [] and c.warnings == []
        assert [(s.start_s, s.end_s) for s in c.included("right")] == list(zip(ICS[:-1], ICS[1:]))
        assert c.stride_time_s == pytest.approx(STRIDE)


def test_a_kinematic_ic_in_mid_swing_is_dropped_by_the_foots_state(right_walk):
    """A kinematic IC half-way through a swing (the foot 5 cm up and moving at its peak speed,
    2 x 1.2 m / 0.44 s = 5.5 m/s by construction) is dropped, ``event_off_ground``, with the
    heel's height above its floor and its speed; the stride ending there (the old false stride)
    does not exist and the real one from that IC's neighbours is kept."""
    t, foot = right_walk
    swing = ICS[2] - (ICS[1] + STANCE)
    mid = ICS[1] + STANCE + swing / 2
    events = [e for e in true_events() if not (e.kind == IC and e.time_s == ICS[2])] + [ev(IC, mid)]
    assert [s.end_s for s in strides(events, "right")][1] == mid  # what the events alone would make
    c = check_events(events, time_s=t, feet={"right": foot}, source="cut.c3d")
    (f,) = c.dropped
    assert f.event.time_s == mid and f.code == "event_off_ground"
    m = re.search(r"heel \(M9\) is ([\d.]+) m above its floor, moving ([\d.]+) m/s", f.reason)
    assert float(m[1]) == pytest.approx(SWING_HEIGHT_M, abs=0.005)
    assert float(m[2]) == pytest.approx(2 * (HEEL_X[2] - HEEL_X[1]) / swing, rel=0.03)
    (w,) = [w for w in c.warnings if w.code == "event_off_ground"]
    assert w.message.startswith("cut.c3d: 1 gait event dropped: right IC (kinematic) at")
    # the IC dropped, the stride from ICS[1] would run to ICS[3] holding two TOs: excluded
    spans = {(s.start_s, s.end_s): s.excluded for s in c.strides["right"]}
    assert spans[(ICS[1], ICS[3])] == "stride_spans_gap"
    assert all(s.excluded == "" for s in c.strides["right"] if s.start_s != ICS[1])


def test_a_kinematic_event_within_the_window_of_a_planted_foot_is_kept(right_walk):
    """The foot-velocity algorithm's error (up to tens of ms): an IC 40 ms before the true one,
    while the foot is still 4-5 cm up, passes (the foot is planted within the window after it);
    the same IC 120 ms early (no frame of the window planted) is dropped."""
    t, foot = right_walk
    assert STATE_WINDOW_S == 0.05
    for early, dropped in ((0.04, False), (0.12, True)):
        events = [e if not (e.kind == IC and e.time_s == ICS[2]) else ev(IC, ICS[2] - early) for e in true_events()]
        c = check_events(events, time_s=t, feet={"right": foot})
        assert bool(c.dropped) is dropped, early


def test_a_second_ic_of_a_foot_keeps_the_more_reliable_one(right_walk):
    """A kinematic IC 60 ms after a plate IC (half a stride is the least spacing of two ICs) is
    dropped, ``event_out_of_sequence``, naming the plate IC kept; two file ICs 0.1 s apart are
    equally reliable: both kept as doubtful and every stride they make excluded."""
    t, foot = right_walk
    events = true_events("plate") + [ev(IC, ICS[2] + 0.06)]
    c = check_events(events, time_s=t, feet={"right": foot})
    (f,) = c.dropped
    assert f.code == "event_out_of_sequence" and f.event.source == "kinematic" and f"{ICS[2]:.3f} s is kept" in f.reason
    assert len(c.included("right")) == 4
    assert 0.06 < MIN_SAME_KIND_FRACTION * STRIDE
    files = true_events("file") + [ev(IC, ICS[2] + 0.1, "file", label="Foot Strike")]
    c = check_events(files, time_s=t, feet={"right": foot})
    assert c.dropped == [] and {f.event.time_s for f in c.doubtful} == {ICS[2], ICS[2] + 0.1}
    assert "event_out_of_sequence" in codes(c) and "stride_event_doubtful" in codes(c)
    touching = [s for s in c.strides["right"] if {s.start_s, s.end_s} & {ICS[2], ICS[2] + 0.1}]
    assert touching and all(s.excluded == "stride_event_doubtful" for s in touching)
    assert [(s.start_s, s.end_s) for s in c.included("right")] == [(ICS[0], ICS[1]), (ICS[3], ICS[4])]


def test_a_stance_too_short_for_the_cadence_drops_the_less_reliable_event(right_walk):
    """A stance whose plate TO is missing and whose kinematic TO comes 0.2 s after the plate IC
    (0.18 of the 1.1 s stride, below the 0.40 bound): the TO is dropped, ``event_too_close``, and
    no stride is made of that stance (no TO left in it); the others count."""
    t, foot = right_walk
    events = [e for e in true_events("plate") if e.time_s != ICS[1] + STANCE] + [ev(TO, ICS[1] + 0.2)]
    c = check_events(events, time_s=t, feet={"right": foot})
    assert 0.2 / STRIDE < STANCE_BOUNDS[0]
    (f,) = c.dropped
    assert f.code == "event_too_close" and f.event.time_s == ICS[1] + 0.2 and "stance of 0.200 s" in f.reason
    assert [s.start_s for s in c.strides["right"]] == [ICS[0], ICS[2], ICS[3]]
    assert all(s.excluded == "" for s in c.strides["right"])


def test_stride_time_and_stance_bounds():
    """Against the trial's stride time T (median of the IC-IC and TO-TO intervals with one
    opposite event between): a stride 1.5 T long is excluded ``stride_time_implausible``; one
    1.3 T long whose stance is 0.915 of it is excluded ``stance_implausible``; the others count.
    No markers: the events are plate events (no foot-state check)."""
    period = 1.0
    ics = [0.0, 1.0, 2.0, 3.0, 4.5, 5.8]
    tos = [0.6, 1.6, 2.6, 3.6 + 0.3, 4.5 + 1.19]
    events = [ev(IC, x, "plate") for x in ics] + [ev(TO, x, "plate") for x in tos]
    assert trial_stride_time(events) == pytest.approx(period)
    c = check_events(events)
    got = {(s.start_s, s.end_s): s.excluded for s in c.strides["right"]}
    assert 1.5 > STRIDE_BOUNDS[1] and 0.11 >= SWING_BOUNDS[0] * period
    assert got == {(0.0, 1.0): "", (1.0, 2.0): "", (2.0, 3.0): "", (3.0, 4.5): "stride_time_implausible",
                   (4.5, 5.8): "stance_implausible"}
    assert "1.50 x the trial's 1.000 s" in c.reason(c.strides["right"][3])
    assert c.findings == [] and set(codes(c)) == {"stride_time_implausible", "stance_implausible"}
    assert c.to_dict()["excluded_strides"][0]["excluded"] == "stride_time_implausible"


def test_a_kinematic_event_without_sole_markers_is_doubtful(right_walk):
    """A foot whose sole markers are not tracked around a kinematic event: kept as doubtful
    (``event_unchecked``), its strides excluded; a foot with no markers given at all likewise."""
    t, foot = right_walk
    gap = (t > ICS[2] - 0.1) & (t < ICS[2] + 0.1)
    holed = {m: np.where(gap[:, None], np.nan, p) for m, p in foot.items()}
    c = check_events(true_events(), time_s=t, feet={"right": holed})
    assert [f.event.time_s for f in c.doubtful] == [ICS[2]] and c.doubtful[0].code == "event_unchecked"
    assert {(s.start_s, s.excluded) for s in c.strides["right"]} == {
        (ICS[0], ""), (ICS[1], "stride_event_doubtful"), (ICS[2], "stride_event_doubtful"), (ICS[3], "")}
    c = check_events(true_events(), time_s=t, feet={})
    assert len(c.doubtful) == 9 and c.included("right") == []


def test_the_left_foots_events_are_checked_on_its_own_markers(right_walk):
    """The check is per foot: a left kinematic IC is judged on the left foot's markers (here the
    right foot's walk shifted half a stride), and the right foot's events are unaffected."""
    t, foot = right_walk
    shift = int(round(0.5 * STRIDE / FRAME))
    left = {m: np.vstack([np.repeat(p[:1], shift, axis=0), p[:-shift]]) for m, p in foot.items()}
    lt = [dataclasses.replace(e, side="left", time_s=e.time_s + shift * FRAME) for e in true_events()
          if e.time_s + shift * FRAME < t[-1] - STATE_WINDOW_S]
    c = check_events(true_events() + lt, time_s=t, feet={"right": foot, "left": left})
    assert c.findings == [] and len(c.included("left")) == 3 and len(c.included("right")) == 4


# --------------------------------------------------------------------------- shared trials

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason=f"shared data not found at {DATA}")
CHIBA = DATA / "chiba_msfoot"
REHA = DATA / "rehazenter_2014001"
OSIM = DATA / "opensim_gait2354"
SHARED = {  # case: (trial, marker map, static trial, --events)
    "chiba a03": (CHIBA / "walkNorm_NP1023a03.c3d", "chiba_msfoot", None, "auto"),
    "chiba a04": (CHIBA / "walkNorm_NP1023a04.c3d", "chiba_msfoot", None, "auto"),
    "chiba a16": (CHIBA / "walkNorm_NP1001a16.c3d", "chiba_msfoot", None, "auto"),
    "rehazenter, file events": (REHA / "2014001_C1_01.c3d", "rehazenter_2014001", REHA / "2014001_ST.c3d", "auto"),
    "rehazenter, detected": (REHA / "2014001_C1_01.c3d", "rehazenter_2014001", REHA / "2014001_ST.c3d", "detect"),
    "opensim": (OSIM / "subject01_walk1.trc", "opensim_gait2354", OSIM / "subject01_static.trc", "auto"),
}


@needs_data
@pytest.mark.parametrize("case", list(SHARED))
def test_nothing_real_is_excluded_on_the_shared_trials(case):
    """On every shared trial as recorded, whatever the events' source (plates, kinematics, the
    file's own), no event is dropped or doubtful and no stride excluded: the checked strides are
    exactly those the chosen events make."""
    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.files.trials import read_trial
    from legfoot_ros.core.pipeline import ProcessOptions, trial_events

    path, mmap, static, mode = SHARED[case]
    te = trial_events(read_trial(path), load_marker_map(mmap), static=read_trial(static) if static else None,
                      options=ProcessOptions(events=mode))
    assert [f.describe() for f in te.check.findings] == []
    assert te.check.events == te.selection.events
    for side in ("right", "left"):
        assert te.strides(side) == strides(te.selection.events, side)
        assert all(not s.excluded for s in te.strides(side))
    assert any(te.strides(side) for side in ("right", "left"))


# --------------------------------------------------------------------------- a false trough

CUT_S = 3.25
"""chiba a03 cut here, in the left foot's last swing: its last toe-off is the plate TO at
2.968 s (FP3), its next initial contact (3.384 s in the full trial) is after the cut."""
LAST_TO_S = 2.968
FALSE_IC_S = LAST_TO_S + 0.145
"""The issue's case: a kinematic IC 0.145 s after the foot's own toe-off, in mid-swing."""


def _cut(trial, t_end: float):
    """The trial up to ``t_end`` (s): markers, plates (to the last frame's half-frame edge) and
    the file's events."""
    from legfoot_ros.core.trial import MarkerData

    m = trial.markers
    k = m.time_s <= t_end
    plates = []
    for p in trial.plates:
        j = p.time_s < m.time_s[k][-1] + 0.49 / m.rate_hz
        plates.append(dataclasses.replace(p, time_s=p.time_s[j], force_n=p.force_n[j], cop_m=p.cop_m[j],
                                          free_moment_nm=p.free_moment_nm[j]))
    return dataclasses.replace(trial, markers=MarkerData(m.labels, m.positions_m[k], m.rate_hz, m.time_s[k]),
                               plates=plates, events=[e for e in trial.events if e.time_s <= t_end])


@needs_data
def test_a_trial_cut_so_its_last_swing_ends_in_a_false_trough(monkeypatch):
    """chiba a03 cut at 3.25 s, in the left foot's last swing, and the foot-velocity algorithm
    given a trough of the foot's vertical velocity 0.145 s after its last toe-off (the issue's
    300 Hz trial: a kinematic IC mid-swing near the end of the trial). There the heel (LHEE) is
    19 cm above its lowest point and moving at about 2.9 m/s (computed here from the C3D's
    marker, by central differences). The stride it closes (2.311-3.113 s: 0.80 s, 0.75 of the
    trial's stride time, stance 82 %) passes every spacing bound, so only the foot's state can
    tell it is false. Before: it went into the left strides and means. Now the IC is dropped,
    ``event_off_ground``, its warning naming the heel's height and speed; no included left
    stride ends after the left foot's last toe-off (a stride cannot end while the foot is in
    the air), and the left stride-time mean is that of the real strides only."""
    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.outputs.process_spatiotemporal import spatiotemporal_of
    from legfoot_ros.files.trials import read_trial
    from legfoot_ros.core import events as events_mod
    from legfoot_ros.core.pipeline import process_trial

    trial = _cut(read_trial(CHIBA / "walkNorm_NP1023a03.c3d"), CUT_S)
    heel = trial.markers.trajectory("LHEE")
    t = trial.markers.time_s
    k = int(np.argmin(np.abs(t - FALSE_IC_S)))
    height = heel[k, 2] - np.nanmin(heel[:, 2])
    speed = float(np.hypot(*np.gradient(heel[:, :2], t, axis=0)[k]))
    assert height > 0.15 and speed > 2.0  # mid-swing: the heel far up and fast

    original = events_mod.kinematic_events

    def with_false_trough(time_s, foot_markers, side, **kw):
        out = original(time_s, foot_markers, side, **kw)
        if side == "left":
            out = sorted(out + [GaitEvent("left", IC, FALSE_IC_S, "kinematic")], key=lambda e: e.time_s)
        return out

    monkeypatch.setattr(events_mod, "kinematic_events", with_false_trough)
    result = process_trial(trial, load_marker_map("chiba_msfoot"), "left", mass_kg=trial.subject["mass_kg"],
                           height_m=trial.subject["height_m"])
    included = [s for s in result.strides if not getattr(s, "excluded", "")]
    assert included and all(s.end_s <= LAST_TO_S for s in included), [(s.start_s, s.end_s) for s in included]
    assert all(abs(e.time_s - FALSE_IC_S) > 1e-6 for e in result.events)
    (w,) = [w for w in result.warnings if w.code == "event_off_ground"]
    m = re.search(r"left IC \(kinematic\) at ([\d.]+) s: .*heel \(M9\) is ([\d.]+) m above its floor, moving "
                  r"([\d.]+) m/s", w.message)
    assert m, w.message
    assert float(m[1]) == pytest.approx(FALSE_IC_S, abs=1e-3)
    assert float(m[2]) == pytest.approx(height, abs=0.01) and float(m[3]) == pytest.approx(speed, abs=0.15)
    st = spatiotemporal_of(result).to_dict()["left"]
    assert st["stride_time_s"]["n"] == len(included)
    assert st["stride_time_s"]["mean"] == pytest.approx(np.mean([s.end_s - s.start_s for s in included]))


# --------------------------------------------------------------------------- plate events against the lab's

WRITER_LAG_FRAMES = {IC: 2, TO: 3}
"""The chiba files' mFS/mFO are written 2 (FS) and 3 (FO) camera frames after the sample they
name (docs/events.md, 'The chiba events')."""
CHIBA_FILE_EVENTS = {IC: "mFS", TO: "mFO"}


def _crossing(t, fz, threshold, near, up):
    """The linearly interpolated time at which ``fz`` (N) crosses ``threshold`` upwards (``up``)
    or downwards, the crossing nearest ``near`` (s)."""
    above = fz >= threshold
    k = np.flatnonzero(above[1:] & ~above[:-1]) if up else np.flatnonzero(above[:-1] & ~above[1:])
    times = t[k] + (threshold - fz[k]) / (fz[k + 1] - fz[k]) * (t[k + 1] - t[k])
    return float(times[np.argmin(np.abs(times - near))])


@needs_data
@pytest.mark.parametrize("name", ["walkNorm_NP1023a03.c3d", "walkNorm_NP1023a04.c3d", "walkNorm_NP1001a16.c3d"])
def test_plate_events_are_the_unfiltered_crossings_within_a_camera_frame_of_the_labs(name):
    """The trial's plate events (``pipeline.trial_events``) are the crossings of the foot's
    *unfiltered* vertical force at the plate's 1500 Hz through the stated threshold (10 N,
    ``event_detection.plate_threshold_n``): within a tenth of a plate sample of the crossing
    interpolated here on the file's raw FP samples. Against the file's own force-plate events
    mFS/mFO (the lab's: first and last samples above 10 N, written 2 and 3 frames late), once
    that lag is removed, within one camera frame (150 Hz). Measured (ours - file, frames, lag
    removed; a03/a04/a16): IC -0.24/-0.81/-1.00, TO +0.39/+0.07/+0.30. The 20 N threshold of
    before put TO 1.2-1.3 frames early on a04 and a16 (raw -4.2/-4.3 frames, 28-29 ms)."""
    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.files.trials import read_trial
    from legfoot_ros.core.events import PLATE_EVENT_THRESHOLD_N
    from legfoot_ros.core.pipeline import ProcessOptions, trial_events

    trial = read_trial(CHIBA / name)
    frame = 1.0 / trial.markers.rate_hz
    te = trial_events(trial, load_marker_map("chiba_msfoot"), options=ProcessOptions(events="detect"))
    assert te.plate_threshold_n == PLATE_EVENT_THRESHOLD_N == 10.0
    assert te.detection_dict()["plate_threshold_n"] == 10.0 and te.detection_dict()["plate_rates_hz"] == [1500.0]
    file_time = {e.label: e.time_s for e in trial.events if e.context.lower() == "right"}
    for kind, label in CHIBA_FILE_EVENTS.items():
        ours = min((e for e in te.events if e.side == "right" and e.kind == kind),
                   key=lambda e: abs(e.time_s - file_time[label]))
        assert ours.source == "plate", (name, kind)
        # the plate under the right foot then: the one loaded above 200 N half-way through the stance
        mid = 0.5 * (file_time["mFS"] + file_time["mFO"])
        plate = next(p for p in trial.plates if p.force_n[np.argmin(np.abs(p.time_s - mid)), 2] > 200.0)
        raw = _crossing(plate.time_s, plate.force_n[:, 2], 10.0, ours.time_s, up=kind == IC)
        assert abs(ours.time_s - raw) <= 0.1 / plate.rate_hz, (name, kind, ours.time_s, raw)
        lagged = (ours.time_s - file_time[label]) / frame + WRITER_LAG_FRAMES[kind]
        assert abs(lagged) <= 1.0 + 1e-6, (name, kind, lagged)
