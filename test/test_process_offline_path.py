"""The offline path of ``legfoot process`` (issue #22 point 4): the trial mapped once per side
(``pipeline.MappedTrial``), one ``write_outputs`` behind the command, the per-frame files from
one ``ResultColumns``."""

from __future__ import annotations

import csv
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from support import CHIBA03, REHAZENTER, needs

import legfoot_ros.core.pipeline as pipeline
from legfoot_ros.files.marker_maps import load_marker_map
from legfoot_ros.files.trials import read_trial
from legfoot_ros.cli import main
from legfoot_ros.core.protocol import MarkerMap, MarkerMapError
from legfoot_ros.core.pipeline import MappedTrial, ProcessingError

FAST = ["--no-recording", "--no-report", "--no-rrd"]


@pytest.fixture
def map_calls(monkeypatch):
    """Every ``apply_marker_map`` call of the pipeline, as (trial file name, side, with a static
    trial's markers)."""
    calls: Counter = Counter()
    real = pipeline.apply_marker_map

    def counted(markers, mmap, side, *, static=None, source=""):
        calls[(Path(source).name, side, static is not None)] += 1
        return real(markers, mmap, side, static=static, source=source)

    monkeypatch.setattr(pipeline, "apply_marker_map", counted)
    return calls


@needs(CHIBA03)
def test_process_maps_each_side_of_the_trial_once(tmp_path, map_calls):
    """Both legs of a trial (side check, legs found, events, calibration, leg inputs, both legs'
    runs): the map is applied once per side, not 4-6 times."""
    assert main(["process", str(CHIBA03), "--markers", "chiba_msfoot", "--out", str(tmp_path / "o"), *FAST]) == 0
    assert map_calls == {(CHIBA03.name, "right", False): 1, (CHIBA03.name, "left", False): 1}


@needs(REHAZENTER)
def test_process_with_a_static_trial_maps_each_trial_once_per_side(tmp_path, map_calls):
    """With --static, each side of the walking trial and of the static trial (calibration) is
    mapped once, the walking one with the static trial's markers for its clusters."""
    walk, static = REHAZENTER / "2014001_C1_01.c3d", REHAZENTER / "2014001_ST.c3d"
    assert main(["process", str(walk), "--static", str(static), "--markers", "rehazenter_2014001", "--side", "right",
                 "--out", str(tmp_path / "o"), *FAST]) == 0
    assert set(map_calls.values()) == {1}
    assert {(name, side) for name, side, _ in map_calls} == {(walk.name, "right"), (walk.name, "left"),
                                                            (static.name, "right")}
    assert all(with_static for _, _, with_static in map_calls)


@needs(REHAZENTER)
def test_calibrate_maps_the_static_trial_once(tmp_path, map_calls):
    """``legfoot calibrate``: the side check, the calibration and the reference pose read one
    mapping of the static trial's side."""
    static = REHAZENTER / "2014001_ST.c3d"
    assert main(["calibrate", str(static), "--markers", "rehazenter_2014001", "--side", "right", "--mass", "67",
                 "--height", "1.655", "--out", str(tmp_path / "s.yaml")]) == 0
    assert map_calls == {(static.name, "right", True): 1}


@needs(CHIBA03)
def test_mapped_trial_gives_each_step_its_own_object_and_keeps_a_side_error(map_calls):
    """Each ``leg`` call is a new ProtocolMarkers (a step replacing its ``positions`` does not
    change another's) over the same mapping; a side the map cannot apply raises its error at
    every call, the map applied once; a trial mapped with another map is refused."""
    trial = read_trial(CHIBA03)
    mmap = load_marker_map("chiba_msfoot")
    broken = MarkerMap(mmap.name, mmap.description, {"right": mmap.sides["right"],
                                                     "left": {**mmap.sides["left"], "M9": _missing_label()}})
    mt = MappedTrial(trial, broken)
    a, b = mt.leg("right"), mt.leg("right")
    assert a is not b
    a.positions = {}
    assert set(b.positions) == set(mt.leg("right").positions) != set()
    messages = []
    for _ in range(2):
        with pytest.raises(MarkerMapError) as exc:
            mt.leg("left")
        messages.append(str(exc.value))
    assert messages[0] == messages[1] and "NO_SUCH_LABEL" in messages[0]
    assert map_calls[(CHIBA03.name, "left", False)] == 1
    assert map_calls[(CHIBA03.name, "right", False)] == 1
    with pytest.raises(ProcessingError, match="chiba_msfoot"):
        MappedTrial.of(mt, mmap)


def _missing_label():
    from legfoot_ros.core.protocol import MarkerSource
    return MarkerSource("label", ("NO_SUCH_LABEL",))


@needs(CHIBA03)
def test_gap_filled_markers_are_shared_but_not_the_filtered_ones():
    """``MappedTrial.filled`` fills a side once; the events and the leg's run each get their own
    object, so ``process_trial`` putting the filtered markers in its result leaves the trial's
    gap-filled ones as they were."""
    trial = read_trial(CHIBA03)
    mmap = load_marker_map("chiba_msfoot")
    mt = MappedTrial(trial, mmap)
    before = {m: p.copy() for m, p in mt.filled("right", 10)[0].positions.items()}
    result = pipeline.process_trial(mt, mmap, "right", mass_kg=57.0, height_m=1.555)
    after = mt.filled("right", 10)[0].positions
    assert set(after) == set(before)
    assert all(np.array_equal(after[m], before[m], equal_nan=True) for m in before)
    changed = [m for m in before if not np.allclose(result.markers.positions[m], before[m], equal_nan=True)]
    assert changed, "the result's markers are the filtered ones, not the gap-filled ones"


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


@needs(CHIBA03)
def test_write_outputs_writes_what_is_asked_and_the_files_agree(tmp_path):
    """With the recording, report and rerun file off, a leg's directory holds exactly the
    tables; with --export opensim also angles.mot and moments.sto. The tables read one set of
    columns: results.csv's angles are angles.mot's (same frames, 6 significant digits), its
    per-kg moments its moments over the subject file's body mass, and cycles.csv's first point
    of a stride's angle curve results.csv's angle interpolated at the stride's start."""
    out = tmp_path / "o"
    assert main(["process", str(CHIBA03), "--markers", "chiba_msfoot", "--side", "right", "--out", str(out),
                 "--export", "opensim", *FAST]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["angles.mot", "cycles.csv", "moments.sto", "results.csv",
                                                      "strides.csv", "summary.json", "thesis_angles.csv"]
    rows = _rows(out / "results.csv")
    mass = 57.0  # walkNorm_NP1023a03.c3d's subject data (docs of the chiba set)
    import json
    assert json.loads((out / "summary.json").read_text())["subject"]["mass_kg"] == pytest.approx(mass)
    for r in rows:
        if r["talocrural_flexion_moment_nm"]:
            assert float(r["talocrural_flexion_moment_nm_per_kg"]) == pytest.approx(
                float(r["talocrural_flexion_moment_nm"]) / mass, rel=2e-5)
    mot = (out / "angles.mot").read_text().splitlines()
    head = mot.index("endheader")
    names = mot[head + 1].split("\t")
    col = next(i for i, n in enumerate(names) if n.startswith("talocrural_flexion"))
    by_time = {f"{float(r['time_s']):.6f}": r["talocrural_flexion_angle_deg"] for r in rows}
    checked = 0
    for line in mot[head + 2:]:
        cells = line.split("\t")
        csv_value = by_time[f"{float(cells[0]):.6f}"]
        assert float(cells[col]) == pytest.approx(float(csv_value), rel=1e-5, abs=1e-6)
        checked += 1
    assert checked > 100
    cycles = _rows(out / "cycles.csv")
    strides = _rows(out / "strides.csv")
    curve = next(c for c in cycles if c["DOF"] == "talocrural_flexion" and c["Label"].endswith("Angles")
                 and c["Cycle"] == "1")
    start = float(next(s for s in strides if s["cycle"] == "1")["start_s"])
    t = np.array([float(r["time_s"]) for r in rows])
    angle = np.array([float(r["talocrural_flexion_angle_deg"] or "nan") for r in rows])
    k = np.searchsorted(t, start)
    assert np.isfinite(angle[k - 1:k + 1]).all()
    # the stride's 0 % point: the angle interpolated linearly between the frames around its start
    assert float(curve["Frame0"]) == pytest.approx(float(np.interp(start, t[k - 1:k + 1], angle[k - 1:k + 1])),
                                                   rel=1e-4, abs=1e-3)
