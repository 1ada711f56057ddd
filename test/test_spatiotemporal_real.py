"""Spatiotemporal parameters of ``legfoot process`` on the shared real trials (../shared/data),
checked against values computed here, independently, from the heel marker trajectories as the
reader gives them and the event times of summary.json; and the walking speed against the
pelvis markers' progression over the same strides (another estimator of the same speed)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import svg_texts

from legfoot_ros.files.marker_maps import load_marker_map
from legfoot_ros.outputs.process_outputs import summary
from legfoot_ros.files.trials import read_trial
from legfoot_ros.core.pipeline import process_trial
from support import DATA

CHIBA = DATA / "chiba_msfoot"
REHA = DATA / "rehazenter_2014001"
OSIM = DATA / "opensim_gait2354"

pytestmark = pytest.mark.skipif(not DATA.is_dir(), reason=f"shared data not found at {DATA}")

# (trial, side, map, static, subject, heel labels {side: label}, pelvis labels)
CHIBA_HEELS = {"right": "RHEE", "left": "LHEE"}
CASES = {
    "chiba03": (CHIBA / "walkNorm_NP1023a03.c3d", "right", "chiba_msfoot", None, {}, CHIBA_HEELS, ("LPSI", "RPSI")),
    "chiba03-left": (CHIBA / "walkNorm_NP1023a03.c3d", "left", "chiba_msfoot", None, {}, CHIBA_HEELS, ("LPSI", "RPSI")),
    "chiba04": (CHIBA / "walkNorm_NP1023a04.c3d", "right", "chiba_msfoot", None, {}, CHIBA_HEELS, ("LPSI", "RPSI")),
    "chiba16-child": (CHIBA / "walkNorm_NP1001a16.c3d", "right", "chiba_msfoot", None, {}, CHIBA_HEELS,
                      ("LPSI", "RPSI")),
    "reha": (REHA / "2014001_C1_01.c3d", "right", "rehazenter_2014001", REHA / "2014001_ST.c3d", {},
             {"right": "R_FCC", "left": "L_FCC"}, ("L_IPS", "R_IPS")),
    "opensim": (OSIM / "subject01_walk1.trc", "right", "opensim_gait2354", OSIM / "subject01_static.trc",
                {"mass_kg": 72.6, "height_m": 1.80}, {"right": "R.Heel", "left": "L.Heel"}, ("V.Sacral",)),
}
WALKING = ["chiba03", "chiba03-left", "chiba04", "chiba16-child", "reha"]
_DOCS: dict[str, dict] = {}


def _doc(case: str) -> dict:
    """summary.json content of ``legfoot process`` on the case (cached)."""
    if case not in _DOCS:
        path, side, mmap, static, subject, _, _ = CASES[case]
        trial = read_trial(path)
        subj = {**trial.subject, **subject}
        r = process_trial(trial, load_marker_map(mmap), side, mass_kg=subj["mass_kg"], height_m=subj["height_m"],
                          static=read_trial(static) if static else None)
        _DOCS[case] = json.loads(json.dumps(summary(r), default=float))
    return _DOCS[case]


# ------------------------------------------------------------------ the independent computation


def _heel(t: np.ndarray, h: np.ndarray, at: float) -> np.ndarray:
    return np.array([np.interp(at, t, h[:, i]) for i in range(3)])


def independent(path: Path, heel_labels: dict[str, str], events: list[dict]) -> dict:
    """Per side, from the reader's heel trajectories and the event times: strides (IC, the first
    TO after it, next IC; only pairs with a TO between), stride time, stride length along the
    heels' overall horizontal displacement, speed, stance and double support %, and per step
    (each stride-bounding IC with the other foot's IC since this foot's previous IC) the step
    length along and the width across the progression, each heel at its own IC."""
    trial = read_trial(path)
    t = trial.markers.time_s
    heels = {s: trial.markers.trajectory(lab) for s, lab in heel_labels.items()}
    d = np.zeros(3)
    for h in heels.values():
        ok = np.flatnonzero(np.isfinite(h).all(axis=1))
        d += h[ok[-1]] - h[ok[0]]
    d[2] = 0.0
    travel = np.linalg.norm(d) / 2
    p = d / np.linalg.norm(d) if travel >= 0.5 else None
    ev = {(s, k): sorted(e["time_s"] for e in events if e["side"] == s and e["kind"] == k)
          for s in ("right", "left") for k in ("IC", "TO")}
    out = {"progression": p, "travel_m": travel}
    for s, o in (("right", "left"), ("left", "right")):
        ics, tos = ev[(s, "IC")], ev[(s, "TO")]
        strides = []
        for a, b in zip(ics[:-1], ics[1:]):
            inside = [x for x in tos if a < x < b]
            if not inside:
                continue
            to = inside[0]
            row = {"start_s": a, "end_s": b, "stride_time_s": b - a, "stance_pct": 100 * (to - a) / (b - a)}
            if p is not None:
                row["stride_length_m"] = float((_heel(t, heels[s], b) - _heel(t, heels[s], a)) @ p)
                row["walking_speed_m_s"] = row["stride_length_m"] / (b - a)
            o_to = [x for x in ev[(o, "TO")] if a < x < to]
            o_ic = [x for x in ev[(o, "IC")] if o_to and o_to[0] < x < to]
            if len(o_to) == 1 and len(o_ic) == 1:
                row["double_support_pct"] = 100 * ((o_to[0] - a) + (to - o_ic[0])) / (b - a)
            strides.append(row)
        steps = []
        for ic in sorted({x for r in strides for x in (r["start_s"], r["end_s"])}):
            before = [x for x in ics if x < ic]
            lo = before[-1] if before else ic - next(r["stride_time_s"] for r in strides if r["start_s"] == ic)
            c = [x for x in ev[(o, "IC")] if lo < x < ic]
            row = {"ic_s": ic}
            if len(c) == 1 and p is not None:
                v = _heel(t, heels[s], ic) - _heel(t, heels[o], c[0])
                left = np.array([-p[1], p[0], 0.0])
                row["step_length_m"] = float(v @ p)
                row["step_width_m"] = float(-(v @ left) if s == "right" else v @ left)
            steps.append(row)
        out[s] = {"strides": strides, "steps": steps}
    return out


def _check_against_independent(doc: dict, ind: dict) -> None:
    st = doc["spatiotemporal"]
    if ind["progression"] is None:
        assert st["progression"]["direction"] is None and st["progression"]["reason"]
    else:
        np.testing.assert_allclose(st["progression"]["direction"], ind["progression"], atol=1e-12)
    for side in ("right", "left"):
        mine, ref = st[side], ind[side]
        assert mine["n_strides"] == len(ref["strides"]), side
        assert mine["n_steps"] == len(ref["steps"]), side
        for a, b in zip(mine["per_stride"], ref["strides"]):
            for key, value in b.items():
                assert a[key] == pytest.approx(value, abs=1e-9), (side, key, b["start_s"])
        for a, b in zip(mine["per_step"], ref["steps"]):
            for key in ("step_length_m", "step_width_m"):
                if key in b:
                    assert a[key] == pytest.approx(b[key], abs=1e-9), (side, key, b["ic_s"])
                else:
                    assert a[key] is None
        for key in ("stride_time_s", "stride_length_m", "walking_speed_m_s", "stance_pct", "double_support_pct",
                    "step_length_m", "step_width_m"):
            rows = ref["steps"] if key.startswith("step_") else ref["strides"]
            values = [r[key] for r in rows if key in r]
            stat = mine[key]
            assert stat["n"] == len(values), (side, key)
            if values:
                assert stat["mean"] == pytest.approx(float(np.mean(values)), abs=1e-9), (side, key)
                if len(values) > 1:
                    assert stat["sd"] == pytest.approx(float(np.std(values, ddof=1)), abs=1e-9), (side, key)
            else:
                assert stat["mean"] is None and stat["reason"], (side, key)
        if ref["strides"]:
            assert mine["cadence_steps_per_min"]["mean"] == pytest.approx(
                float(np.mean([120 / r["stride_time_s"] for r in ref["strides"]])), abs=1e-9)
            assert mine["swing_pct"]["mean"] == pytest.approx(100 - mine["stance_pct"]["mean"], abs=1e-9)


@pytest.mark.parametrize("case", list(CASES))
def test_spatiotemporal_values_are_those_computed_from_the_heel_markers(case):
    """Every per-stride and per-step value in summary.json ``spatiotemporal`` (both feet) and its
    mean and SD equal the ones computed in this test from the reader's heel trajectories and the
    events of summary.json (to 1e-9); a foot without strides has None with a reason everywhere."""
    path, _, _, _, _, heels, _ = CASES[case]
    doc = _doc(case)
    ind = independent(path, heels, doc["events"])
    _check_against_independent(doc, ind)
    for side in ("right", "left"):
        if not ind[side]["strides"]:
            assert doc["spatiotemporal"][side]["reason"].startswith(f"no {side} strides")


@pytest.mark.parametrize("case", WALKING)
def test_walking_speed_agrees_with_the_pelvis_and_values_are_physiological(case):
    """Over each stride, the speed from the heel (stride length / stride time) and the speed of
    the pelvis (midpoint of the posterior iliac spine markers, its progression along the same
    direction over the stride) agree within 5 %. The chiba adults and child walk at 0.9-1.6 m/s,
    95-130 steps/min, stance 55-65 %, double support 12-30 %, step width 0.03-0.20 m, and a
    foot's two steps of a stride add up to its stride length within 3 cm."""
    path, side, _, _, _, heels, pelvis = CASES[case]
    doc = _doc(case)
    st = doc["spatiotemporal"]
    if all(st[s]["n_strides"] == 0 for s in ("right", "left")):
        pytest.skip(f"{case}: the detected events give no stride (the very slow walk; see the events tests)")
    trial = read_trial(path)
    t = trial.markers.time_s
    pel = np.mean([trial.markers.trajectory(lab) for lab in pelvis], axis=0)
    p = np.array(st["progression"]["direction"])
    for s in ("right", "left"):
        for row in st[s]["per_stride"]:
            v_pelvis = float((_heel(t, pel, row["end_s"]) - _heel(t, pel, row["start_s"])) @ p) / row["stride_time_s"]
            assert row["walking_speed_m_s"] == pytest.approx(v_pelvis, rel=0.05), (s, row["start_s"])
        if "chiba" not in case:
            continue
        stats = st[s]
        assert 0.9 <= stats["walking_speed_m_s"]["mean"] <= 1.6
        assert 95 <= stats["cadence_steps_per_min"]["mean"] <= 130
        assert 55 <= stats["stance_pct"]["mean"] <= 65
        assert 12 <= stats["double_support_pct"]["mean"] <= 30
        assert 0.03 <= stats["step_width_m"]["mean"] <= 0.20
    # steps of both feet inside a stride add up to it (footprint definition)
    for s, o in (("right", "left"), ("left", "right")):
        own = {r["ic_s"]: r for r in st[s]["per_step"]}
        other = st[o]["per_step"]
        for row in st[s]["per_stride"]:
            mid = [r for r in other if row["start_s"] < r["ic_s"] < row["end_s"] and r["step_length_m"] is not None]
            end = own.get(row["end_s"])
            if mid and end and end["step_length_m"] is not None:
                assert mid[0]["step_length_m"] + end["step_length_m"] == pytest.approx(row["stride_length_m"], abs=0.03)


def test_a_treadmill_trial_gives_times_and_phases_but_no_lengths():
    """The OpenSim example walk keeps the pelvis in place (its sacrum marker travels under 0.1 m:
    a treadmill-like lab frame), so the heels give no progression: stride and step lengths,
    speed and width are None with the reason; stride time, cadence, stance and double support of
    the right foot (plate events) are given."""
    path, _, _, _, _, heels, pelvis = CASES["opensim"]
    trial = read_trial(path)
    sacrum = trial.markers.trajectory(pelvis[0])
    assert np.hypot(*(sacrum[-1] - sacrum[0])[:2]) < 0.1
    st = _doc("opensim")["spatiotemporal"]
    assert st["progression"]["direction"] is None and "horizontally over the trial" in st["progression"]["reason"]
    right = st["right"]
    assert right["n_strides"] >= 1
    for key in ("stride_length_m", "walking_speed_m_s", "step_length_m", "step_width_m"):
        assert right[key]["mean"] is None and right[key]["reason"] == st["progression"]["reason"]
    for key in ("stride_time_s", "cadence_steps_per_min", "stance_pct", "swing_pct", "double_support_pct"):
        assert right[key]["mean"] is not None and math.isfinite(right[key]["mean"])


def test_process_writes_the_spatiotemporal_block_and_the_report_page(tmp_path, capsys):
    """``legfoot process`` on chiba NP1023a03 writes summary.json ``spatiotemporal`` with the
    documented keys per side (the values equal the independent ones) and the report page
    report/spatiotemporal.svg (the table's values as text)."""
    from legfoot_ros.outputs.process_spatiotemporal import FILE
    from legfoot_ros.cli import main

    path, _, _, _, _, heels, _ = CASES["chiba03"]
    out = tmp_path / "out"
    assert main(["process", "--no-rrd", str(path), "--markers", "chiba_msfoot", "--side", "right", "--out", str(out),
                 "--no-recording"]) == 0
    capsys.readouterr()
    doc = json.loads((out / "summary.json").read_text())
    st = doc["spatiotemporal"]
    keys = {"walking_speed_m_s", "cadence_steps_per_min", "stride_time_s", "stride_length_m", "step_length_m",
            "step_width_m", "stance_pct", "swing_pct", "double_support_pct"}
    for side in ("right", "left"):
        assert keys | {"n_strides", "n_steps", "per_stride", "per_step"} <= set(st[side])
        assert st[side]["n_strides"] >= 2
    _check_against_independent(doc, independent(path, heels, doc["events"]))
    texts = svg_texts(out / "report" / FILE)
    assert texts[0].startswith("Spatiotemporal parameters — walkNorm_NP1023a03.c3d")
    speed = st["right"]["walking_speed_m_s"]
    assert f"{speed['mean']:.2f} ± {speed['sd']:.2f}  (n={speed['n']})" in texts


def test_the_very_slow_walk_with_the_files_own_events():
    """The Rehazenter very slow walk with the events stored in its C3D (Foot Strike / Foot Off,
    the lab's own): the core module on the reader's heel markers gives the independent values
    (one stride per foot of about 2.5 s, under 0.6 m/s), and the heel speed agrees with the
    pelvis (posterior iliac spines) within 5 %."""
    from legfoot_ros.core.events import GaitEvent
    from legfoot_ros.core.spatiotemporal import spatiotemporal

    path, _, _, _, _, heels, pelvis = CASES["reha"]
    trial = read_trial(path)
    kind = {"Foot Strike": "IC", "Foot Off": "TO"}
    events = [GaitEvent(e.context.lower(), kind[k], e.time_s, "file") for e in trial.events
              for k in kind if e.label.startswith(k)]
    assert len(events) == len(trial.events) == 7
    hs = {s: trial.markers.trajectory(lab) for s, lab in heels.items()}
    doc = {"spatiotemporal": spatiotemporal(trial.markers.time_s, hs, events).to_dict()}
    ind = independent(path, heels, [{"side": e.side, "kind": e.kind, "time_s": e.time_s} for e in events])
    _check_against_independent(doc, ind)
    st = doc["spatiotemporal"]
    t = trial.markers.time_s
    pel = np.mean([trial.markers.trajectory(lab) for lab in pelvis], axis=0)
    p = np.array(st["progression"]["direction"])
    for s in ("right", "left"):
        assert st[s]["n_strides"] == 1
        row = st[s]["per_stride"][0]
        assert 2.3 < row["stride_time_s"] < 2.7 and row["walking_speed_m_s"] < 0.6
        v_pelvis = float((_heel(t, pel, row["end_s"]) - _heel(t, pel, row["start_s"])) @ p) / row["stride_time_s"]
        assert row["walking_speed_m_s"] == pytest.approx(v_pelvis, rel=0.05)
