"""``legfoot process`` of several trials or a folder (a visit): each trial's outputs as a
one-trial run writes them, worker processes, a failed trial recorded and the run going on
(exit status 1), and a report over every stride of every trial."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import svg_texts

from legfoot_ros.cli import main

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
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
    from legfoot_ros.cli_process import trial_paths
    from legfoot_ros.core.errors import LegfootError

    for name in ("b.c3d", "a.tsv", "a_f_1.tsv", "static.c3d", "notes.txt", "c.TRC"):
        (tmp_path / name).write_text("x")
    got = [p.name for p in trial_paths([tmp_path], static=tmp_path / "static.c3d")]
    assert got == ["a.tsv", "b.c3d", "c.TRC"]
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(LegfootError, match="empty: no trial files"):
        trial_paths([empty])
