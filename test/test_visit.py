"""``legfoot process`` of several trials or a folder (a visit): each trial's outputs as a
one-trial run writes them, worker processes, a failed trial recorded and the run going on
(exit status 1), and a report over every stride of every trial."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import svg_texts

from legfoot_ros.cli import main
from support import DATA

CHIBA = DATA / "chiba_msfoot"

pytestmark = pytest.mark.skipif(not CHIBA.is_dir(), reason=f"shared data not found at {CHIBA}")


def test_a_folder_on_two_workers_equals_each_trial_alone_and_survives_a_bad_trial(tmp_path, capsys):
    """A folder with two chiba trials and a truncated C3D, on 2 workers: DIR/<stem>/ of each good
    trial holds the same results.csv as a one-trial run; the truncated file is an error naming
    it in DIR/summary.json and on stderr, the others are processed, the exit status is 1; the
    visit report pools every stride of the two trials (its title counts them). Each good trial's
    legfoot.rrd (written by the run's one rerun writer from the columns its worker sent back) is
    that trial's, and the run summary keeps none of those columns."""
    visit = tmp_path / "visit"
    visit.mkdir()
    for name in ("walkNorm_NP1023a03.c3d", "walkNorm_NP1023a04.c3d"):
        (visit / name).symlink_to(CHIBA / name)
    (visit / "broken.c3d").write_bytes((CHIBA / "walkNorm_NP1023a03.c3d").read_bytes()[:3000])
    out = tmp_path / "out"
    rc = main(["process", str(visit), "--markers", "chiba_msfoot", "--side", "right", "--jobs", "2",
               "--out", str(out), "--no-recording"])
    assert rc == 1
    err = capsys.readouterr().err
    assert "broken.c3d" in err
    doc = json.loads((out / "summary.json").read_text())
    status = {Path(t["trial"]).name: t["status"] for t in doc["trials"]}
    assert status == {"broken.c3d": "error", "walkNorm_NP1023a03.c3d": "ok", "walkNorm_NP1023a04.c3d": "ok"}
    assert doc["processed"] == 2 and doc["failed"] == 1 and doc["jobs"] == 2
    broken = next(t for t in doc["trials"] if t["status"] == "error")
    assert "broken.c3d" in broken["error"]
    assert not any("rrd_jobs" in t for t in doc["trials"])
    from test_process_rrd import _rows

    for name in ("walkNorm_NP1023a03", "walkNorm_NP1023a04"):
        _, static, _ = _rows(out / name / "legfoot.rrd")
        assert [f"{name}.c3d (right leg)"] in static["/__properties"]["RecordingInfo:name"]
    for name in ("walkNorm_NP1023a03", "walkNorm_NP1023a04"):
        alone = tmp_path / f"alone_{name}"
        assert main(["process", str(CHIBA / f"{name}.c3d"), "--markers", "chiba_msfoot", "--side", "right",
                     "--out", str(alone), "--no-recording", "--no-report"]) == 0
        assert (out / name / "results.csv").read_text() == (alone / "results.csv").read_text()
    strides = sum(t["legs"]["right"]["strides"] for t in doc["trials"] if t["status"] == "ok")
    assert doc["strides"]["right"] == strides >= 4
    texts = svg_texts(out / "report" / "moments.svg")
    assert any(f" — {strides} strides, mean ± 1 SD" in t for t in texts), texts[:3]


def test_trial_list_skips_force_files_and_the_static(tmp_path):
    """A folder's trials: .c3d, .tsv and .trc files, sorted, without QTM force files
    (``*_f_1.tsv``) and without the --static file; an empty folder is an error naming it."""
    from legfoot_ros.cli.process import trial_paths
    from legfoot_ros.core.errors import LegfootError

    for name in ("b.c3d", "a.tsv", "a_f_1.tsv", "static.c3d", "notes.txt", "c.TRC"):
        (tmp_path / name).write_text("x")
    got = [p.name for p in trial_paths([tmp_path], static=tmp_path / "static.c3d")]
    assert got == ["a.tsv", "b.c3d", "c.TRC"]
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(LegfootError, match="empty: no trial files"):
        trial_paths([empty])


TWO_SUBJECTS = [CHIBA / "walkNorm_NP1001a16.c3d", CHIBA / "walkNorm_NP1023a03.c3d"]
"""A visit of a child (NP1001a16, 28.3 kg) and an adult (NP1023a03, 57 kg)."""


@pytest.fixture(scope="module")
def two_subjects(tmp_path_factory) -> Path:
    """The visit of ``TWO_SUBJECTS``, both legs, one worker, no recording or rerun file."""
    out = tmp_path_factory.mktemp("visit") / "two"
    assert main(["process", *map(str, TWO_SUBJECTS), "--markers", "chiba_msfoot", "--jobs", "1", "--out", str(out),
                 "--no-recording", "--no-rrd"]) == 0
    return out


def _rows(path: Path) -> list[dict[str, str]]:
    import csv

    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_a_visit_of_two_subjects_states_each_ones_mass(two_subjects):
    """The visit report's figures divide each trial's kinetics by its own body mass, so their
    footnote states each subject's own mass (28.3 kg and 57 kg), not one mass and body weight for
    all ("body mass 28.3 kg; 1 BW = 278 N"); DIR/summary.json lists the two subjects with their
    mass, height and trials."""
    out = two_subjects
    for name in ("angles", "moments", "grf"):
        text = "\n".join(svg_texts(out / "report" / f"{name}.svg")).replace("\u00a0", " ")
        assert "body mass 28.3 kg; 1 BW" not in text, name
        assert "28.3 kg" in text and "57 kg" in text, (name, text[-400:])
    doc = json.loads((out / "summary.json").read_text())
    subjects = sorted(doc["subjects"], key=lambda s: s["mass_kg"])  # the files' float32 masses
    assert [s["mass_kg"] for s in subjects] == [pytest.approx(28.3, rel=1e-6), pytest.approx(57.0, rel=1e-6)]
    assert subjects[0]["trials"] == ["walkNorm_NP1001a16.c3d"] and subjects[1]["trials"] == ["walkNorm_NP1023a03.c3d"]
    assert subjects[1]["height_m"] == pytest.approx(1.555, rel=1e-6)


def test_a_visit_has_its_spatiotemporal_table(two_subjects):
    """The visit's spatiotemporal table, in DIR/summary.json (``spatiotemporal``) and as the
    report's first page: per foot the mean ± SD (ddof 1) over every included stride of both
    trials, equal to pooling the trials' strides.csv here (steps: their summaries' ``per_step``);
    the page names each subject's trials and mass."""
    import numpy as np

    out = two_subjects
    page = svg_texts(out / "report" / "spatiotemporal.svg")
    assert page[0] == "Spatiotemporal parameters — visit: 2 trials" and "Walking speed" in page
    assert any("walkNorm_NP1001a16.c3d" in t and "28.3 kg" in t for t in page)
    doc = json.loads((out / "summary.json").read_text())
    per_trial = [_rows(out / p.stem / "strides.csv") for p in TWO_SUBJECTS]
    for side in ("right", "left"):
        included = [r for t in per_trial for r in t if r["side"] == side and r["included"] == "1"]
        table = doc["spatiotemporal"][side]
        assert table["n_strides"] >= len(included) >= 2 and table["n_trials"] == 2
        for name in ("stride_time_s", "stride_length_m", "walking_speed_m_s", "cadence_steps_per_min", "stance_pct"):
            v = np.array([float(r[name]) for r in included if r[name]])
            assert table[name]["n"] == v.size
            assert table[name]["mean"] == pytest.approx(v.mean(), rel=1e-5), (side, name)
            assert table[name]["sd"] == pytest.approx(v.std(ddof=1), rel=1e-4), (side, name)
        steps = [s["step_length_m"] for p in TWO_SUBJECTS
                 for s in json.loads((out / p.stem / "summary.json").read_text())["legs"][side]["spatiotemporal"][side][
                     "per_step"] if s["step_length_m"] is not None]
        assert table["step_length_m"]["mean"] == pytest.approx(np.mean(steps), rel=1e-5)


def test_a_visit_has_the_trials_strides_cycles_and_one_document(two_subjects):
    """DIR/strides.csv and cycles.csv are the trials' rows one after the other (the header once);
    DIR/report.html holds the visit's table and its five figure pages inline."""
    out = two_subjects
    assert _rows(out / "strides.csv") == [r for p in TWO_SUBJECTS for r in _rows(out / p.stem / "strides.csv")]
    assert _rows(out / "cycles.csv") == [r for p in TWO_SUBJECTS for r in _rows(out / p.stem / "cycles.csv")]
    html = (out / "report.html").read_text(encoding="utf-8")
    assert html.count("<svg") == 5 and "Walking speed" in html and "visit: 2 trials" in html
