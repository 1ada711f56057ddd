"""The trial file's own gait events: labels to IC/TO, the choice file / detect / auto, the
comparison with the detected events, and the detector at the end of a slow walk."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from legfoot_ros.files.marker_maps import load_marker_map
from legfoot_ros.files.trials import read_trial
from legfoot_ros.core.events import IC, TO, GaitEvent, kinematic_events, plate_events, strides
from legfoot_ros.core.file_events import (
    DEFAULT_EVENT_LABELS,
    EVENT_AGREEMENT_TOLERANCE_S,
    EVENT_MATCH_WINDOW_S,
    EventLabelError,
    FileEventError,
    compare_events,
    disagreement_warning,
    event_labels,
    file_events,
    normalise_label,
    parse_event_labels,
    select_events,
)
from legfoot_ros.core.forceplates import FootLoad
from legfoot_ros.core.guards import WARNING_CODES
from legfoot_ros.core.protocol import MarkerMapError
from legfoot_ros.core.trial import TrialEvent
from legfoot_ros.core.pipeline import ProcessOptions, ProcessResult, process_trial
from test_core_forceplates import walk
from support import DATA

CHIBA = DATA / "chiba_msfoot"
REHA = DATA / "rehazenter_2014001"
REHA_TRIAL, REHA_STATIC = REHA / "2014001_C1_01.c3d", REHA / "2014001_ST.c3d"
CHIBA_NAMES = ["walkNorm_NP1023a03", "walkNorm_NP1023a04", "walkNorm_NP1001a16"]
MAP_ROOT = Path(__file__).resolve().parents[1] / "config" / "markers"

needs_data = pytest.mark.skipif(not DATA.is_dir(), reason=f"shared data not found at {DATA}")


def codes(warnings) -> list[str]:
    return [w.code for w in warnings]


# --------------------------------------------------------------------------- labels


@pytest.mark.parametrize("label, kind", [
    ("Foot Strike", IC), ("Foot Strike1", IC), ("foot strike 2", IC), ("FOOT_STRIKE", IC), ("Heel Strike", IC),
    ("FS", IC), ("IC", IC), ("Foot Off", TO), ("Foot Off3", TO), ("toe-off", TO), ("FO", TO), ("TO", TO),
    ("mFS", None), ("Event", None), ("Foot", None),
])
def test_default_labels_map_case_and_trailing_numbers(label, kind):
    """The default labels (Foot Strike, Heel Strike, FS, IC -> IC; Foot Off, Toe Off, FO, TO ->
    TO) match case-insensitively, with a trailing number ('Foot Strike1') and '_'/'-' for spaces;
    other labels map to nothing."""
    assert event_labels().kind_of(label) == kind


def test_a_map_or_option_replaces_a_kind_and_later_layers_win():
    """A kind the marker map names takes only its labels (the default 'Foot Strike' no longer
    maps when the map says IC: [mFS]); the command line over the map the same way; a label the
    option names leaves the map's ignore list; one layer giving a label two kinds is refused."""
    chiba = {"IC": ("mFS",), "TO": ("mFO",), "ignore": ("eFS", "eFO")}
    lab = event_labels(chiba, map_name="chiba_msfoot")
    assert (lab.kind_of("mFS"), lab.kind_of("mFO"), lab.kind_of("eFS"), lab.kind_of("Foot Strike")) == \
        (IC, TO, "ignore", None)
    assert lab.origin[IC] == "marker map chiba_msfoot"
    opt = event_labels(chiba, parse_event_labels("IC=eFS,TO=eFO"), map_name="chiba_msfoot")
    assert (opt.kind_of("eFS"), opt.kind_of("eFO"), opt.kind_of("mFS")) == (IC, TO, None)
    assert opt.origin[IC] == "--event-labels"
    only_to = event_labels(None, {"TO": ["Toe Lift"]})
    assert only_to.kind_of("Foot Strike") == IC and only_to.kind_of("Foot Off") is None
    assert only_to.kind_of("toe lift 2") == TO
    with pytest.raises(EventLabelError, match="'mFS' is given as IC and as TO"):
        event_labels({"IC": ["mFS"], "TO": ["mFS"]}, map_name="x")


def test_event_label_option_parsing():
    """KIND=LABEL pairs separated by commas, a kind may repeat; a pair without '=' or with an
    unknown kind is refused naming it."""
    assert parse_event_labels("IC=mFS,IC=Heel Strike, TO=mFO,ignore=eFS") == \
        {"IC": ["mFS", "Heel Strike"], "TO": ["mFO"], "ignore": ["eFS"]}
    with pytest.raises(EventLabelError, match="'mFS'"):
        parse_event_labels("mFS")
    with pytest.raises(EventLabelError, match="'HS'.*expected IC, TO or ignore"):
        parse_event_labels("HS=Heel Strike")
    assert normalise_label("  Foot_Strike 12 ") == "foot strike"
    assert set(DEFAULT_EVENT_LABELS) == {IC, TO}


def test_marker_map_events_section(tmp_path):
    """The shipped chiba map names mFS/mFO as the events and ignores the eFS/eFO estimates; a
    map without the section has none; a malformed section is refused naming the file."""
    assert load_marker_map("chiba_msfoot").events == {"IC": ("mFS",), "TO": ("mFO",), "ignore": ("eFS", "eFO")}
    assert load_marker_map("rehazenter_2014001").events == {}
    doc = yaml.safe_load((MAP_ROOT / "chiba_msfoot.yaml").read_text())
    doc["events"] = {"Strike": ["mFS"]}
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(doc))
    with pytest.raises(MarkerMapError, match=r"bad\.yaml: events.*'Strike'"):
        load_marker_map(bad)
    doc["events"] = {"IC": [3]}
    bad.write_text(yaml.safe_dump(doc))
    with pytest.raises(MarkerMapError, match=r"bad\.yaml: events: IC"):
        load_marker_map(bad)


# --------------------------------------------------------------------------- the file's events


def test_file_events_context_range_unmapped_and_ignored():
    """Mapped events become IC/TO of the foot their context names (source 'file', the label
    kept); an unmapped label is flagged with its name and count; an ignored one is a note; an
    event outside the frames is flagged by name and left out; a mapped event whose context
    names no foot is an error naming the file and the event (a flag when not strict)."""
    lab = event_labels({"ignore": ["eFS"]})
    evs = [TrialEvent("Foot Strike1", "Right", 0.5), TrialEvent("Foot Off", "left", 0.9),
           TrialEvent("mFS", "Right", 0.52), TrialEvent("mFS", "Right", 1.52), TrialEvent("eFS", "Right", 0.48),
           TrialEvent("Foot Strike2", "Right", 7.0)]
    fe = file_events(evs, lab, time_range_s=(0.0, 2.0), source="x.c3d", frame_s=0.01)
    assert [(e.side, e.kind, e.time_s, e.source, e.label) for e in fe.events] == \
        [("right", IC, 0.5, "file", "Foot Strike1"), ("left", TO, 0.9, "file", "Foot Off")]
    assert fe.unmapped == {"mFS": 2} and fe.ignored == {"eFS": 1}
    assert codes(fe.warnings) == ["event_unusable", "event_label_unmapped"]
    assert "'Foot Strike2'" in fe.warnings[0].message and "outside" in fe.warnings[0].message
    assert "'mFS' (2)" in fe.warnings[1].message and "x.c3d" in fe.warnings[1].message
    assert any("'eFS' (1)" in n for n in fe.notes)
    # half a frame past the last frame still counts (times rounded to the frame)
    assert file_events([TrialEvent("FS", "Right", 2.004)], lab, time_range_s=(0.0, 2.0), frame_s=0.01).events
    bad = evs[:1] + [TrialEvent("Foot Strike", "General", 1.2)]
    with pytest.raises(FileEventError, match=r"x\.c3d: event 'Foot Strike' \(context 'General'\) at 1\.200 s.*"
                                             r"expected 'Left' or 'Right'"):
        file_events(bad, lab, time_range_s=(0.0, 2.0), source="x.c3d")
    lax = file_events(bad, lab, time_range_s=(0.0, 2.0), source="x.c3d", strict=False)
    assert len(lax.events) == 1 and codes(lax.warnings) == ["event_unusable"] and "'General'" in lax.warnings[0].message


def test_compare_events_pairs_nearest_same_foot_and_kind():
    """Each file event against the nearest detected event of its foot and kind within the
    window: the difference detected - file; other feet and kinds are never paired; none in the
    window is null and not a disagreement; beyond the tolerance is flagged."""
    file = [GaitEvent("right", IC, 1.00, "file", label="FS"), GaitEvent("right", TO, 1.60, "file", label="FO"),
            GaitEvent("left", IC, 1.50, "file", label="FS")]
    det = [GaitEvent("right", IC, 1.03, "plate"), GaitEvent("right", IC, 2.1, "kinematic"),
           GaitEvent("left", IC, 1.01, "kinematic"), GaitEvent("right", TO, 1.68, "kinematic"),
           GaitEvent("left", TO, 1.50, "plate")]
    m = compare_events(file, det)
    assert m[0].detected_time_s == 1.03 and m[0].detected_source == "plate"
    assert m[0].difference_s == pytest.approx(0.03) and m[0].agrees is True
    assert m[1].difference_s == pytest.approx(0.08) and m[1].agrees is False
    assert m[2].difference_s is None and m[2].detected_time_s is None and m[2].agrees is None
    w = disagreement_warning(m, source="x.c3d")
    assert w.code == "events_disagree" and "right TO 'FO' at 1.600 s" in w.message and "+80 ms" in w.message
    assert "1 of 2" in w.message
    assert disagreement_warning(m[:1]) is None
    assert EVENT_AGREEMENT_TOLERANCE_S == 0.05 and EVENT_MATCH_WINDOW_S == 0.25
    for code in ("event_label_unmapped", "event_unusable", "events_disagree"):
        assert code in WARNING_CODES


def _stride_events(side: str, t0: float, source: str, label: str = "") -> list[GaitEvent]:
    return [GaitEvent(side, IC, t0, source, label=label), GaitEvent(side, TO, t0 + 0.6, source, label=label),
            GaitEvent(side, IC, t0 + 1.0, source, label=label)]


def test_select_events_modes():
    """'file' uses only the file's events; 'detect' only the detected ones; 'auto' per foot the
    file's when they make a stride, else the detected ones with a note; 'file' without an event
    of the processed foot is an error naming the file and the foot."""
    det = _stride_events("right", 0.52, "plate") + _stride_events("left", 1.02, "kinematic")
    tev = [TrialEvent("Foot Strike", "Right", 0.5), TrialEvent("Foot Off", "Right", 1.1),
           TrialEvent("Foot Strike", "Right", 1.5), TrialEvent("Foot Strike", "Left", 1.0)]
    kw = dict(time_range_s=(0.0, 3.0), frame_s=0.01, source="x.c3d")
    auto = select_events(tev, det, "right", mode="auto", **kw)
    assert auto.sides == {"left": "detected", "right": "file"}
    assert {e.source for e in auto.events if e.side == "right"} == {"file"}
    assert {e.source for e in auto.events if e.side == "left"} == {"kinematic"}
    assert any("left" in n and "make no stride" in n for n in auto.notes)
    assert [(s.start_s, s.end_s) for s in strides(auto.events, "right")] == [(0.5, 1.5)]
    file = select_events(tev, det, "right", mode="file", **kw)
    assert {e.source for e in file.events} == {"file"} and file.sides == {"left": "file", "right": "file"}
    detect = select_events(tev, det, "right", mode="detect", **kw)
    assert {e.source for e in detect.events} == {"plate", "kinematic"} and len(detect.comparison) == 4
    assert [m.difference_s for m in detect.comparison[:1]] == [pytest.approx(0.02)]
    with pytest.raises(FileEventError, match=r"x\.c3d: --events file: the file has no IC/TO event of the left foot"):
        select_events(tev[:3], det, "left", mode="file", **kw)
    with pytest.raises(EventLabelError, match="mode"):
        select_events(tev, det, "right", mode="both", **kw)


# --------------------------------------------------------------------------- detector fixes


def test_plate_contact_interrupted_by_unknown_force_keeps_both_events():
    """A stance whose plate force is unknown (NaN: the other foot over the plate) for 0.1 s in
    the middle keeps its observed IC and TO (20 N crossings of the ramps, exact on linear ramps).
    Before the fix the NaN part joined the contact to the ends of the data and both were lost."""
    rate = 1500.0
    pt = np.arange(0.0, 4.0, 1 / rate)
    fz = np.clip(np.minimum((pt - 1.30) * 2000.0, (2.90 - pt) * 2000.0), 0.0, 600.0)
    fz[(pt > 2.2) & (pt < 2.3)] = np.nan
    t = np.arange(0.0, 4.0, 0.01)
    n = t.size
    load = FootLoad("right", t, np.zeros((n, 3)), np.full((n, 3), np.nan), np.zeros((n, 3)), [""] * n,
                    np.zeros(n, dtype=bool), np.full(n, -1, dtype=np.intp), {}, {0: (pt, fz)})
    ev = plate_events(load)
    assert [e.kind for e in ev] == [IC, TO]
    assert ev[0].time_s == pytest.approx(1.31, abs=1e-6) and ev[1].time_s == pytest.approx(2.89, abs=1e-6)


SLOW_RATE = 100.0


def _slow_walk(t_end: float) -> tuple[np.ndarray, dict[str, np.ndarray], list[float]]:
    """A very slow walk at 100 Hz (stride 2.4 s, stance 1.55 s) whose foot lowers slowly onto
    the ground (the vertical step at IC spread over +-0.06 s): markers up to ``t_end``, and
    the true IC times (the vertical-velocity troughs by construction)."""
    t = np.arange(0.0, t_end, 1 / SLOW_RATE)
    ics = [-1.0 + 2.4 * i for i in range(4)]
    steps = [(ic, ic + 1.55, -1.0 + 0.9 * i) for i, ic in enumerate(ics)]
    return t, walk(t, steps, -0.08, "right", height=0.05, width_s=0.06), ics


@pytest.mark.parametrize("frames_after", [2, 3])
def test_the_last_foot_strike_of_a_slow_walk_is_found(frames_after):
    """A trial ending 2 or 3 frames after the final IC of a slow walk: the vertical velocity has
    recovered by only 3-8 % of its trough (a tenth of the range, 20 % of the trough, is what
    both sides of an extreme need), yet the IC is found within one frame of its true time, as
    is the earlier one. (Before the cut-off rule the final IC was missed.)"""
    t, foot, ics = _slow_walk(3.8 + frames_after / SLOW_RATE + 1e-9)
    ev = [e for e in kinematic_events(t, foot, "right", cutoff_hz=None) if e.kind == IC]
    assert len(ev) == 2
    for e, true in zip(ev, (ics[1], ics[2])):
        assert abs(e.time_s - true) <= 1 / SLOW_RATE


@needs_data
@pytest.mark.parametrize("name, side", [("walkNorm_NP1023a03", "right"), ("walkNorm_NP1023a04", "left")])
def test_a_trial_ending_in_mid_swing_gets_no_foot_strike_there(name, side):
    """Two chiba trials end with this foot in swing (its raw heel-toe midpoint moves faster than
    2 m/s over the last 50 ms): no IC is detected in the last 0.1 s. The filter's edge effect
    makes a horizontal-speed peak and a vertical-velocity trough there; a trough cut off by the
    end of the data counts only where the foot is out of swing, so it is not taken."""
    trial = read_trial(CHIBA / f"{name}.c3d")
    pre = side[0].upper()
    mid = 0.5 * (trial.markers.trajectory(pre + "HEE") + trial.markers.trajectory(pre + "TOE"))
    speed = np.hypot(*(np.diff(mid[:, :2], axis=0) * trial.markers.rate_hz).T)
    assert np.all(speed[-int(0.05 * trial.markers.rate_hz):] > 2.0)
    r = run(CHIBA / f"{name}.c3d", events="detect")
    end = r.time_s[-1]
    assert not [e for e in r.event_selection.detected if e.side == side and e.kind == IC and e.time_s > end - 0.1]
    assert [e for e in r.event_selection.detected if e.side == side and e.kind == IC and e.time_s > end - 1.2]


# --------------------------------------------------------------------------- shared trials

_CACHE: dict[tuple, ProcessResult] = {}


def run(path: Path, mmap: str = "", static: Path | None = None, **options) -> ProcessResult:
    key = (str(path), mmap, str(static), tuple(sorted((k, str(v)) for k, v in options.items())))
    if key not in _CACHE:
        trial = read_trial(path)
        mm = load_marker_map(mmap or ("rehazenter_2014001" if path.parent == REHA else "chiba_msfoot"))
        _CACHE[key] = process_trial(trial, mm, "right", mass_kg=trial.subject["mass_kg"],
                                    height_m=trial.subject["height_m"],
                                    static=read_trial(static) if static else None, options=ProcessOptions(**options))
    return _CACHE[key]


def reha(**options) -> ProcessResult:
    return run(REHA_TRIAL, static=REHA_STATIC, **options)


def file_times(path: Path, side: str, kind: str) -> list[float]:
    """The file's own event times (the reader's EVENT group, labels by the C3D convention)."""
    words = {IC: "strike", TO: "off"}[kind]
    return sorted(e.time_s for e in read_trial(path).events
                  if e.context.lower() == side and words in e.label.lower())


@needs_data
def test_rehazenter_detect_gets_the_stride_ending_near_3_81_s():
    """With --events detect the rehazenter right foot has the stride from the file's 1.33 s foot
    strike to its 3.81 s one (each end within the tolerance of the file's), with a toe-off in
    between; before the fixes the final strike (5 frames before the end of the trial) was
    missed and the plate events of that stance were lost, so the right foot had no stride."""
    r = reha(events="detect")
    ics = file_times(REHA_TRIAL, "right", IC)
    assert [round(x, 2) for x in ics] == [1.33, 3.81]
    assert len(r.strides) == 1
    s = r.strides[0]
    assert abs(s.start_s - ics[0]) <= EVENT_AGREEMENT_TOLERANCE_S
    assert abs(s.end_s - ics[1]) <= EVENT_AGREEMENT_TOLERANCE_S
    assert s.start_s < s.toe_off_s < s.end_s
    assert {e.source for e in r.events} <= {"plate", "kinematic"}
    # the stance on FP1 (force from 1.343 to 2.889 s in the file's plate samples) gives plate events
    fp1 = next(p for p in read_trial(REHA_TRIAL).plates if p.name == "FP1")
    loaded = fp1.time_s[fp1.force_n[:, 2] > 0]
    plate = [e for e in r.events if e.side == "right" and e.source == "plate"]
    assert [e.kind for e in plate] == [IC, TO]
    assert abs(plate[0].time_s - loaded[0]) < 0.002 and abs(plate[1].time_s - loaded[-1]) < 0.002


@needs_data
def test_rehazenter_file_and_auto_use_the_file_events():
    """--events file and auto (the file's events make a stride of each foot) process the
    rehazenter trial with the file's own events (source 'file', its labels), the stride from the
    file's 1.33 to 3.81 s foot strikes with the file's 2.98 s foot off; the gait-phase axis of
    results.csv follows them (0 % at 1.33 s)."""
    from legfoot_ros.outputs.process_outputs import gait_phase_pct
    tev = read_trial(REHA_TRIAL).events
    for mode in ("file", "auto"):
        r = reha(events=mode)
        assert r.event_selection.sides == {"right": "file", "left": "file"}
        assert {e.source for e in r.events} == {"file"}
        assert sorted((e.time_s, e.label) for e in r.events) == sorted((e.time_s, e.label) for e in tev)
        ics, tos = file_times(REHA_TRIAL, "right", IC), file_times(REHA_TRIAL, "right", TO)
        assert [(s.start_s, s.toe_off_s, s.end_s) for s in r.strides] == [(ics[0], tos[1], ics[1])]
        pct = gait_phase_pct(r)
        k = int(np.searchsorted(r.time_s, ics[0]))
        assert math.isnan(pct[k - 1]) and pct[k] == pytest.approx(100 * (r.time_s[k] - ics[0]) / (ics[1] - ics[0]))


@needs_data
def test_rehazenter_detected_events_against_the_file():
    """Detected - file, per file event (the file's times, its plate samples): every foot strike
    agrees within 50 ms (measured +16, +14, +1, +12 ms), and so does the first right foot off
    (-19 ms, kinematic). The two foot-offs on the plates do not: the file's plate force is
    zeroed below 50 N (no |Fz| between 0 and 50 N in the file) and drops to 0 there 86-90 ms
    before the file's Foot Off (its toes still touch), so the detection, which sees the plate,
    cannot agree: both are flagged events_disagree, by name."""
    r = reha(events="detect")
    trial = read_trial(REHA_TRIAL)
    by_time = {round(m.time_s, 2): m for m in r.event_selection.comparison}
    assert sorted(by_time) == sorted(round(e.time_s, 2) for e in trial.events)
    for t in (0.05, 1.33, 2.60, 3.81, 0.39):
        m = by_time[t]
        assert m.agrees is True and abs(m.difference_s) <= EVENT_AGREEMENT_TOLERANCE_S, m
    for t, plate in ((1.70, "FP2"), (2.98, "FP1")):
        p = next(p for p in trial.plates if p.name == plate)
        fz = p.force_n[:, 2]
        assert np.min(np.abs(fz[fz != 0])) >= 50.0
        last = p.time_s[np.flatnonzero((fz > 0) & (p.time_s < t))[-1]]
        assert 0.07 < t - last < 0.1
        m = by_time[t]
        assert m.agrees is False and m.detected_source == "plate" and abs(m.difference_s - (last - t)) < 0.005
    (w,) = [w for w in r.warnings if w.code == "events_disagree"]
    assert "left TO 'Foot Off' at 1.700 s" in w.message and "right TO 'Foot Off' at 2.980 s" in w.message
    assert "2 of 7" in w.message


@needs_data
@pytest.mark.parametrize("name", CHIBA_NAMES)
def test_chiba_events_from_the_marker_map(name):
    """The chiba map's labels: --events file uses mFS/mFO (source 'file', one stance: no
    stride), eFS/eFO are ignored with a note; auto detects (the file's events make no stride)
    and says so; detect ignores the file; either way the detected plate events agree with mFS
    and mFO within 50 ms (measured -12..-18 ms IC, -25..-29 ms TO, 2 and 3 frames of which
    are the writer's lag, test_core_events)."""
    path = CHIBA / f"{name}.c3d"
    tev = {e.label: e.time_s for e in read_trial(path).events}
    f = run(path, events="file")
    assert [(e.kind, e.time_s, e.source, e.label) for e in f.events] == \
        [(IC, tev["mFS"], "file", "mFS"), (TO, tev["mFO"], "file", "mFO")]
    assert f.strides == [] and f.event_selection.file.ignored == {"eFS": 1, "eFO": 1}
    assert any("'eFS' (1), 'eFO' (1) ignored" in n for n in f.notes)
    assert "event_label_unmapped" not in codes(f.warnings)
    a = run(path, events="auto")
    assert a.event_selection.sides["right"] == "detected" and a.strides
    assert any("make no stride" in n for n in a.notes)
    d = run(path, events="detect")
    assert [(e.time_s, e.source) for e in d.events] == [(e.time_s, e.source) for e in a.events]
    for r in (f, a, d):
        m = {x.label: x for x in r.event_selection.comparison}
        assert set(m) == {"mFS", "mFO"}
        for label in ("mFS", "mFO"):
            assert m[label].detected_source == "plate" and m[label].agrees is True
            assert abs(m[label].detected_time_s - tev[label] - m[label].difference_s) < 1e-12
            assert -0.035 < m[label].difference_s < 0.0
        assert "events_disagree" not in codes(r.warnings)


@needs_data
def test_the_event_label_option_over_the_map_and_an_unmapped_label(tmp_path):
    """--event-labels IC=eFS,TO=eFO over the chiba map: the file events used are eFS/eFO and
    mFS/mFO now map to nothing: flagged event_label_unmapped by name. A chiba map without the
    events: section leaves all four labels unmapped (flagged) and auto detects."""
    path = CHIBA / "walkNorm_NP1023a03.c3d"
    tev = {e.label: e.time_s for e in read_trial(path).events}
    r = run(path, events="file", event_labels=parse_event_labels("IC=eFS,TO=eFO"))
    assert [(e.time_s, e.label) for e in r.events] == [(tev["eFS"], "eFS"), (tev["eFO"], "eFO")]
    (w,) = [w for w in r.warnings if w.code == "event_label_unmapped"]
    assert "'mFS' (1)" in w.message and "'mFO' (1)" in w.message
    doc = yaml.safe_load((MAP_ROOT / "chiba_msfoot.yaml").read_text())
    del doc["events"]
    plain = tmp_path / "chiba_plain.yaml"
    plain.write_text(yaml.safe_dump(doc))
    r = run(path, str(plain), events="auto")
    assert r.event_selection.file.unmapped == {"eFS": 1, "mFS": 1, "eFO": 1, "mFO": 1}
    assert "event_label_unmapped" in codes(r.warnings) and r.event_selection.sides["right"] == "detected"
    with pytest.raises(FileEventError, match="no IC/TO event of the right foot.*'mFS'/'Right'"):
        run(path, str(plain), events="file")


@needs_data
def test_a_bad_context_is_an_error_by_name_and_a_flag_with_detect():
    """A foot strike whose context is 'General' stops process_trial (auto, file) with an error
    naming the file, the label and the context, before the inverse dynamics; with detect it
    is flagged event_unusable and the rest goes on. An event after the last frame is flagged."""
    trial = read_trial(REHA_TRIAL)
    mm = load_marker_map("rehazenter_2014001")
    bad = dataclasses.replace(trial, events=trial.events + [TrialEvent("Foot Strike", "General", 2.0),
                                                            TrialEvent("Foot Off", "Right", 9.0)])
    for mode in ("auto", "file"):
        with pytest.raises(FileEventError, match=r"2014001_C1_01\.c3d: event 'Foot Strike' \(context 'General'\)"):
            process_trial(bad, mm, "right", mass_kg=67.0, height_m=1.655, options=ProcessOptions(events=mode))
    r = process_trial(bad, mm, "right", mass_kg=67.0, height_m=1.655, options=ProcessOptions(events="detect"))
    msgs = [w.message for w in r.warnings if w.code == "event_unusable"]
    assert len(msgs) == 2 and any("'General'" in m for m in msgs) and any("at 9.000 s" in m for m in msgs)
    assert r.strides


@needs_data
def test_cli_events_option_and_summary_keys(tmp_path, capsys):
    """legfoot process --events file|detect: summary.json events carry source and label, and
    event_selection / event_comparison say where they came from and how they compare; a bad
    --event-labels is a usage error naming the item."""
    from legfoot_ros.cli import main
    common = [str(REHA_TRIAL), "--markers", "rehazenter_2014001", "--side", "right", "--static", str(REHA_STATIC),
              "--no-recording", "--no-report"]
    for mode in ("file", "detect"):
        out = tmp_path / mode
        assert main(["process", "--no-rrd", *common, "--events", mode, "--out", str(out)]) == 0
        doc = json.loads((out / "summary.json").read_text())
        sources = {e["source"] for e in doc["events"]}
        assert sources == ({"file"} if mode == "file" else {"plate", "kinematic"})
        assert all((e["label"] is not None) == (e["source"] == "file") for e in doc["events"])
        assert doc["event_selection"]["mode"] == mode and doc["options"]["events"] == mode
        cmp = doc["event_comparison"]
        assert cmp["tolerance_s"] == EVENT_AGREEMENT_TOLERANCE_S and len(cmp["events"]) == 7
        assert set(cmp["events"][0]) == {"side", "kind", "label", "time_s", "detected_time_s", "detected_source",
                                         "difference_s", "agrees"}
        assert "events_disagree" in [w["code"] for w in doc["warnings"]]
    assert "warning [events_disagree]" in capsys.readouterr().err
    assert main(["process", "--no-rrd", *common, "--event-labels", "XX=a", "--out", str(tmp_path / "x")]) == 2
    assert "'XX'" in capsys.readouterr().err
