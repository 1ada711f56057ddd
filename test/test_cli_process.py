"""``legfoot calibrate`` and ``legfoot process`` end to end on shared real trials."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from conftest import svg_texts

from legfoot_ros.outputs.process_outputs import results_columns
from legfoot_ros.cli import main

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
CHIBA03 = DATA / "chiba_msfoot" / "walkNorm_NP1023a03.c3d"
REHA = DATA / "rehazenter_2014001"
OSIM = DATA / "opensim_gait2354"
REPO = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.skipif(not DATA.is_dir(), reason=f"shared data not found at {DATA}")


def _csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_process_writes_results_summary_recording_and_report(tmp_path, capsys):
    """A chiba trial gives results.csv (one row per marker frame, every documented column),
    summary.json (strides with their events and per-stride moment peaks, what was measured vs.
    assumed, flagged frame counts), a rosbag2 MCAP recording readable with rosbags, and the
    report figures (SVG by default, the stride count in the panel titles)."""
    out = tmp_path / "out"
    assert main(["process", str(CHIBA03), "--markers", "chiba_msfoot", "--side", "right", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "peak talocrural moment" in text
    rows = _csv(out / "results.csv")
    assert len(rows) == 552
    assert list(rows[0]) == results_columns()
    doc = json.loads((out / "summary.json").read_text())
    assert doc["frames"] == 552 and doc["side"] == "right"
    assert doc["subject"]["mass_kg"] == pytest.approx(57.0)
    with_kinetics = [s for s in doc["strides"] if s["moment_peaks"]]
    assert with_kinetics, doc["strides"]
    peak = with_kinetics[0]["moment_peaks"]["talocrural_flexion"]["max_nm_per_kg"]
    assert 1.0 < peak < 1.9
    assert doc["measured"]["markers"]["M5"].startswith("measured")
    assert any("talus" in a for a in doc["assumed"])
    assert doc["frames_flagged"]["unmeasured_contact"] > 0  # the steps off the plates
    # frames without kinetics have empty moment cells, never numbers
    for row in rows:
        if row["kinetics"] == "0":
            assert row["talocrural_flexion_moment_nm"] == ""
    from legfoot_ros.recordings.recording import FORCEPLATES_TOPIC, REACTIONS_TOPIC, read_recording
    rec = read_recording(out / "recording")
    assert len(rec["/legfoot/markers"]) == 552
    assert len(rec["/legfoot/joint_states"]) == len(rec[REACTIONS_TOPIC]) == doc["frames_with_kinetics"]
    assert FORCEPLATES_TOPIC in rec and "/legfoot/reaction/talocrural" not in rec
    n = len(doc["strides"])
    for name in ("angles", "grf", "moments", "powers", "reaction_forces"):
        counts = [t for t in svg_texts(out / "report" / f"{name}.svg") if t.startswith("n = ")]
        assert counts and all(t == f"n = {n} strides" or f" of {n} " in t for t in counts), (name, counts)
    assert "Walking speed" in svg_texts(out / "report" / "spatiotemporal.svg")
    assert not list((out / "report").glob("*.png"))


def test_calibrate_then_process_with_subject_equals_process_with_static(tmp_path, capsys):
    """A subject.yaml from 'legfoot calibrate' rebuilds exactly the model that '--static' builds:
    the same moments to 1e-9 N·m."""
    subject = tmp_path / "subject.yaml"
    static, trial = REHA / "2014001_ST.c3d", REHA / "2014001_C1_01.c3d"
    assert main(["calibrate", str(static), "--markers", "rehazenter_2014001", "--side", "right",
                 "--mass", "67", "--height", "1.655", "--out", str(subject)]) == 0
    assert "assumed" in capsys.readouterr().out
    common = ["--markers", "rehazenter_2014001", "--side", "right", "--no-recording", "--no-report", "--no-rrd"]
    assert main(["process", str(trial), "--static", str(static), "--out", str(tmp_path / "a"), *common]) == 0
    assert main(["process", str(trial), "--subject", str(subject), "--out", str(tmp_path / "b"), *common]) == 0
    a, b = _csv(tmp_path / "a" / "results.csv"), _csv(tmp_path / "b" / "results.csv")
    col = "talocrural_flexion_moment_nm"
    va = np.array([float(r[col]) if r[col] else np.nan for r in a])
    vb = np.array([float(r[col]) if r[col] else np.nan for r in b])
    assert np.isfinite(va).sum() > 100
    assert np.allclose(va, vb, atol=1e-9, equal_nan=True)


# --no-rrd: the rerun writer's child (it imports rerun, 0.6 CPU-s) is left out where no run gets that far;
# test_truncated_c3d_is_named ends a run that started one
@pytest.mark.parametrize("argv, needle", [
    (["process", "nope.c3d", "--markers", "chiba_msfoot", "--side", "right", "--out", "X", "--no-rrd"], "nope.c3d"),
    (["process", str(CHIBA03), "--markers", "no_such_map", "--side", "right", "--out", "X", "--no-rrd"], "no_such_map"),
    (["process", str(OSIM / "subject01_walk1.trc"), "--markers", "opensim_gait2354", "--side", "right",
      "--static", str(OSIM / "subject01_static.trc"), "--out", "X", "--no-rrd"], "--mass"),
    (["process", str(CHIBA03), "--markers", "rehazenter_2014001", "--side", "right", "--out", "X", "--no-rrd"],
     "R_FM1"),
    (["process", str(CHIBA03), "--markers", "chiba_msfoot", "--side", "right", "--max-gap", "-1", "--out", "X"],
     "--max-gap"),
])
def test_user_errors_are_one_line_messages(tmp_path, capsys, monkeypatch, argv, needle):
    """A missing file, an unknown map, missing subject data, a map that does not fit the trial
    and a bad option each exit non-zero with a message naming the item, without a traceback."""
    monkeypatch.chdir(tmp_path)
    code = main(argv)
    err = capsys.readouterr().err
    assert code in (1, 2)
    assert needle in err and "Traceback" not in err


def test_truncated_c3d_is_named(tmp_path, capsys):
    """A truncated C3D file gives an error naming the file."""
    bad = tmp_path / "cut.c3d"
    bad.write_bytes(CHIBA03.read_bytes()[: 200_000])
    code = main(["process", str(bad), "--markers", "chiba_msfoot", "--side", "right", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 1 and "cut.c3d" in err and "Traceback" not in err


@pytest.fixture(scope="module")
def both_run(tmp_path_factory) -> Path:
    """DIR of ``legfoot process`` of chiba a03 without --side (both legs), with its report."""
    both = tmp_path_factory.mktemp("both") / "out"
    assert main(["process", str(CHIBA03), "--markers", "chiba_msfoot", "--out", str(both), "--no-recording",
                 "--no-rrd"]) == 0
    return both


def test_both_legs_by_default_equal_each_leg_alone(both_run, tmp_path, capsys):
    """Without --side, a map and trial with both legs give DIR/right/ and DIR/left/, each the
    one-leg outputs of --side right and --side left (the same results.csv), DIR/summary.json
    over both (each leg's summary, the warnings with their side) and DIR/report/ with both legs
    on the same axes; --side both with a subject file (one leg's model) is refused."""
    both = both_run
    for side in ("right", "left"):
        alone = tmp_path / side
        assert main(["process", str(CHIBA03), "--markers", "chiba_msfoot", "--side", side, "--out", str(alone),
                     "--no-recording", "--no-report", "--no-rrd"]) == 0
        assert (both / side / "results.csv").read_text() == (alone / "results.csv").read_text()
        one = json.loads((alone / "summary.json").read_text())
        doc = json.loads((both / "summary.json").read_text())
        assert doc["legs"][side]["side"] == side and doc["legs"][side]["strides"] == one["strides"]
    doc = json.loads((both / "summary.json").read_text())
    assert doc["sides"] == ["right", "left"] and doc["subject"]["mass_kg"] == pytest.approx(57.0)
    assert {w["side"] for w in doc["warnings"]} == {"right", "left"}
    for name in ("angles.svg", "moments.svg", "powers.svg", "grf.svg", "reaction_forces.svg"):
        texts = svg_texts(both / "report" / name)
        assert "right mean over strides" in texts and "left mean over strides" in texts, name
        assert (both / "right" / "report" / name).is_file()
    capsys.readouterr()
    subject = tmp_path / "subject.yaml"
    assert main(["calibrate", str(REHA / "2014001_ST.c3d"), "--markers", "rehazenter_2014001", "--side", "right",
                 "--mass", "67", "--height", "1.655", "--out", str(subject)]) == 0
    assert main(["process", str(REHA / "2014001_C1_01.c3d"), "--markers", "rehazenter_2014001", "--subject",
                 str(subject), "--side", "both", "--out", str(tmp_path / "x"), "--no-rrd"]) == 1
    assert "a subject file holds one leg's model (the right leg)" in capsys.readouterr().err


def test_every_file_of_a_both_legs_run_shows_the_same_numbers(both_run):
    """One event set and one spatiotemporal table per trial: each leg's summary.json has the same
    events and the same spatiotemporal parameters of both feet, the both-legs summary.json the
    same per foot; the three spatiotemporal pages (each leg's, the both-legs one) show the same
    table, holding each foot's stride time and speed from the summaries, the both-legs one titled
    so; every curve page gives each leg the stride count and mean toe-off of its own report.
    (Before: each leg's run detected both feet's events on its own, from its own filtered markers
    and the other's raw ones, so the feet's numbers differed between the files of one run and the
    both-legs table was titled '(processed: right leg)'.)"""
    import re

    docs = {side: json.loads((both_run / side / "summary.json").read_text()) for side in ("right", "left")}
    combined = json.loads((both_run / "summary.json").read_text())
    assert docs["right"]["events"] == docs["left"]["events"] and docs["right"]["events"]
    assert docs["right"]["spatiotemporal"] == docs["left"]["spatiotemporal"]
    for side in ("right", "left"):
        assert combined["spatiotemporal"][side] == docs["right"]["spatiotemporal"][side]
        assert combined["legs"][side]["spatiotemporal"] == docs["right"]["spatiotemporal"]
        starts = [s["start_s"] for s in docs[side]["strides"]]
        assert starts == [s["start_s"] for s in docs[side]["spatiotemporal"][side]["per_stride"]]
    pages = {where: svg_texts(both_run / where / "spatiotemporal.svg")
             for where in ("right/report", "left/report", "report")}
    titles = {where: next(t for t in texts if t.startswith("Spatiotemporal parameters")) for where, texts in pages.items()}
    assert "(both legs processed)" in titles["report"] and "processed: right leg" not in titles["report"]
    body = {where: [t for t in texts if t != titles[where]] for where, texts in pages.items()}
    assert body["right/report"] == body["left/report"] == body["report"]
    st = docs["right"]["spatiotemporal"]
    for side in ("right", "left"):
        for key, dec in (("stride_time_s", 3), ("walking_speed_m_s", 2)):
            mean = st[side][key]["mean"]
            assert any(t.startswith(f"{mean:.{dec}f}") for t in body["report"]), (side, key, mean)
    for name in ("angles.svg", "moments.svg", "grf.svg"):
        both_text = " ".join(svg_texts(both_run / "report" / name))
        for side in ("right", "left"):
            own = " ".join(svg_texts(both_run / side / "report" / name))
            n = len(docs[side]["strides"])
            assert re.search(rf"\b{n} strides?\b", own) and re.search(rf"\b{side} {n} strides?\b", both_text), name
            to = re.search(r"mean toe-off (\d+) %", own)[1]
            assert re.search(rf"mean toe-off .*\b{side} {to} %", both_text), (name, side, to)


def test_process_loads_only_what_it_uses(tmp_path):
    """``legfoot process`` with its default outputs (results, MCAP recording, SVG report, rerun
    file) never imports scipy.signal/scipy.stats (core.dsp has the filters and peak finding),
    matplotlib (the SVG report is the package's own) or rerun (the .rrd is written by a forked
    child) into the main process: together they were 1.4 s of a 1.5 s budget (issue #13)."""
    import subprocess
    import sys

    probe = ("import json, sys\nfrom legfoot_ros.cli import main\n"
             f"rc = main(['process', {str(CHIBA03)!r}, '--markers', 'chiba_msfoot', '--side', 'right', "
             f"'--out', {str(tmp_path / 'out')!r}])\n"
             "print(json.dumps({'rc': rc, 'modules': sorted(sys.modules)}))\n")
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300)
    doc = json.loads(proc.stdout.strip().splitlines()[-1])
    assert doc["rc"] == 0, proc.stderr
    loaded = [m for m in doc["modules"] if m.split(".")[0] in ("matplotlib", "rerun")
              or m.startswith(("scipy.signal", "scipy.stats"))]
    assert not loaded, loaded
    assert (tmp_path / "out" / "legfoot.rrd").stat().st_size > 100_000
    assert (tmp_path / "out" / "report" / "moments.svg").is_file()


def _first_frames(path: Path, n: int, out: Path) -> Path:
    """A copy of the C3D ``path`` cut to its first ``n`` frames (points and analogs), by ezc3d."""
    import ezc3d

    c = ezc3d.c3d(str(path))
    ratio = int(round(c["parameters"]["ANALOG"]["RATE"]["value"][0] / c["parameters"]["POINT"]["RATE"]["value"][0]))
    c["data"]["points"] = c["data"]["points"][:, :, :n]
    c["data"]["analogs"] = c["data"]["analogs"][:, :, :n * ratio]
    for key in ("residuals", "camera_masks"):
        c["data"]["meta_points"][key] = c["data"]["meta_points"][key][:, :, :n]
    c.write(str(out))
    return out


@pytest.mark.parametrize("frames", [1, 2, 12])
def test_a_trial_too_short_to_filter_is_refused_by_name(tmp_path, capsys, frames):
    """A walking trial of 1, 2 or 12 frames (fewer than the 13 the zero-phase filter's odd padding
    needs): ``process`` and ``replay`` end with one line naming the file, its frame count and the
    13 needed (exit 1), before any node starts; no traceback (a 1-frame C3D used to end in
    ``np.gradient``'s)."""
    short = _first_frames(CHIBA03, frames, tmp_path / f"first{frames}.c3d")
    for cmd in (["process", str(short), "--markers", "chiba_msfoot", "--side", "right", "--out", str(tmp_path / "p"),
                 "--no-rrd"],
                ["replay", str(short), "--markers", "chiba_msfoot", "--out", str(tmp_path / "r")]):
        assert main(cmd) == 1
        err = capsys.readouterr().err
        assert f"{short}: {frames} marker frame" in err and "at least 13" in err and "Traceback" not in err
    assert not (tmp_path / "r" / "logs" / "dynamics.log").exists()


def test_an_empty_out_is_refused(tmp_path, capsys, monkeypatch):
    """``--out ""`` (an empty path, the working directory) is a usage error (exit 2) naming the
    option, for process and the graph commands, and nothing is written."""
    monkeypatch.chdir(tmp_path)
    for cmd in (["process", str(CHIBA03), "--markers", "chiba_msfoot", "--out", ""],
                ["replay", str(CHIBA03), "--markers", "chiba_msfoot", "--out", " "],
                ["calibrate", str(CHIBA03), "--markers", "chiba_msfoot", "--side", "right", "--out", ""]):
        assert main(cmd) == 2
        assert "argument --out: expected a directory or file path" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def _garbled_c3d(tmp_path: Path) -> Path:
    """The 1-frame static C3D with POINT:UNITS overwritten by control bytes and 240 characters."""
    import ezc3d

    c = ezc3d.c3d(str(REHA / "2014001_ST.c3d"))
    c["parameters"]["POINT"]["UNITS"]["value"] = ["\x1b[2J\x07\x9b" + "Z" * 240]
    path = tmp_path / "garbled.c3d"
    c.write(str(path))
    return path


def _garbled_tsv(tmp_path: Path) -> Path:
    """The bundled synthetic static TSV with an EVENT line of terminal control bytes and 3000
    characters (the reader quotes the line it cannot read)."""
    lines = (REPO / "bags" / "synthetic_static.tsv").read_text().splitlines()
    at = next(i for i, line in enumerate(lines) if line.startswith("MARKER_NAMES"))
    lines.insert(at, "EVENT\t\x1b]0;owned\x07\x1b[31m" + "x" * 3000 + "\tnot a frame")
    path = tmp_path / "garbled.tsv"
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("make, markers", [(_garbled_c3d, "rehazenter_2014001"), (_garbled_tsv, "legfoot_synthetic")])
def test_a_damaged_field_is_shown_as_printable_text_of_bounded_length(tmp_path, capsys, make, markers):
    """A file whose damaged field holds terminal control bytes and thousands of characters gives
    one error line naming the file, with the bytes escaped (only printable characters reach the
    terminal) and the field's text cut to a bounded length."""
    path = make(tmp_path)
    code = main(["calibrate", str(path), "--markers", markers, "--side", "right", "--mass", "70", "--height", "1.7",
                 "--out", str(tmp_path / "s.yaml")])
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert code == 1 and len(lines) == 1 and str(path) in lines[0], err
    assert lines[0].isprintable() and "\\x1b" in lines[0] and len(lines[0]) < 700, lines[0]
    assert "more characters" in lines[0]


def _zero_frame_c3d(src: Path, out: Path) -> Path:
    """A copy of the C3D ``src`` whose header frame range (last = first - 1) and POINT:FRAMES
    announce no frame (the data section is left as it was: ezc3d reads one frame of it)."""
    import struct

    b = bytearray(src.read_bytes())
    struct.pack_into("<H", b, 8, struct.unpack_from("<H", b, 6)[0] - 1)
    i = b.find(b"FRAMES", (b[0] - 1) * 512)
    while not (b[i - 2] == 6 and b[i + 8] == 2):  # the INT record named FRAMES
        i = b.find(b"FRAMES", i + 1)
    struct.pack_into("<h", b, i + 10 + b[i + 9], 0)
    out.write_bytes(bytes(b))
    return out


def _first_trc_frames(src: Path, n: int, out: Path) -> Path:
    """A copy of the TRC ``src`` cut to its first ``n`` frames (NumFrames set to ``n``)."""
    lines = src.read_text().splitlines()
    keys, values = lines[1].split("\t"), lines[2].split("\t")
    values[keys.index("NumFrames")] = str(n)
    rows = [line for line in lines[5:] if line.strip()][:n]
    out.write_text("\n".join(lines[:2] + ["\t".join(values)] + lines[3:5] + rows) + "\n")
    return out


@pytest.mark.parametrize("kind", ["c3d", "trc"])
def test_a_static_trial_without_frames_is_refused_and_one_frame_calibrates(tmp_path, capsys, kind):
    """``calibrate`` on a static trial announcing 0 frames (a C3D whose header and POINT:FRAMES say
    none, from which ezc3d used to read a phantom frame; a TRC of no data row) ends with one
    line naming the file and the frame count (exit 1), and ``process --static`` with it too;
    a 1-frame static trial is legitimate and calibrates (the opensim map's static-cluster
    markers from the static trial itself)."""
    if kind == "c3d":
        empty = _zero_frame_c3d(REHA / "2014001_ST.c3d", tmp_path / "empty.c3d")
        one, markers, walk = REHA / "2014001_ST.c3d", "rehazenter_2014001", REHA / "2014001_C1_01.c3d"
    else:
        empty = _first_trc_frames(OSIM / "subject01_static.trc", 0, tmp_path / "empty.trc")
        one = _first_trc_frames(OSIM / "subject01_static.trc", 1, tmp_path / "one.trc")
        markers, walk = "opensim_gait2354", OSIM / "subject01_walk1.trc"
    subject = ["--markers", markers, "--side", "right", "--mass", "70", "--height", "1.7"]
    for argv in (["calibrate", str(empty), *subject, "--out", str(tmp_path / "s.yaml")],
                 ["process", str(walk), "--static", str(empty), *subject, "--out", str(tmp_path / "p"),
                  "--no-recording", "--no-report", "--no-rrd"]):
        assert main(argv) == 1, argv
        lines = capsys.readouterr().err.splitlines()
        assert len(lines) == 1 and f"{empty}: " in lines[0] and "0 " in lines[0] and "at least 1" in lines[0], lines
    assert main(["calibrate", str(one), *subject, "--out", str(tmp_path / "one.yaml")]) == 0, capsys.readouterr().err
    assert (tmp_path / "one.yaml").is_file()


@pytest.mark.parametrize("command", ["process", "replay"])
def test_an_implausible_subject_mass_in_the_file_is_bad_data_naming_the_file(tmp_path, capsys, command):
    """A C3D whose PROCESSING:Bodymass is 0 (no --mass given) ends with one line naming the file
    and the flag that overrides it, exit 1 (bad data), not a usage error of a flag not given."""
    import ezc3d

    c = ezc3d.c3d(str(CHIBA03))
    c["parameters"]["PROCESSING"]["Bodymass"]["value"] = [0.0]
    path = tmp_path / "mass0.c3d"
    c.write(str(path))
    argv = [command, str(path), "--markers", "chiba_msfoot", "--out", str(tmp_path / "o")]
    assert main(argv + (["--side", "right", "--no-recording", "--no-report", "--no-rrd"] if command == "process"
                        else [])) == 1
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and f"{path}: the file's subject mass_kg" in lines[0] and "give --mass" in lines[0], lines


def test_calibrate_refuses_a_trc_unit_the_markers_contradict_unless_marker_units_is_given(tmp_path, capsys):
    """``calibrate`` on a static TRC whose header says m over mm numbers ends with one line naming
    the file, the Units field and what the data look like (exit 1); ``--marker-units mm`` reads it
    and calibrates the same foot as the original file."""
    lines = (OSIM / "subject01_static.trc").read_text().splitlines()
    keys, values = lines[1].split("\t"), lines[2].split("\t")
    assert values[keys.index("Units")] == "mm"
    values[keys.index("Units")] = "m"
    lying = tmp_path / "static_m.trc"
    lying.write_text("\n".join(lines[:2] + ["\t".join(values)] + lines[3:]) + "\n")
    subject = ["--markers", "opensim_gait2354", "--side", "right", "--mass", "72.6", "--height", "1.8"]
    assert main(["calibrate", str(lying), *subject, "--out", str(tmp_path / "a.yaml")]) == 1
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and f"{lying}: field Units (line 3)" in err[0] and "look like mm" in err[0], err
    assert main(["calibrate", str(lying), *subject, "--marker-units", "mm", "--out", str(tmp_path / "b.yaml")]) == 0
    assert main(["calibrate", str(OSIM / "subject01_static.trc"), *subject, "--out", str(tmp_path / "c.yaml")]) == 0
    foot = [line for line in capsys.readouterr().out.splitlines() if line.startswith("legfoot calibrate:")]
    assert len(foot) == 2 and foot[0] == foot[1], foot


# ------------------------------------------------------------------ the output directory rules (issue #15 point 9)
BAGS = Path(__file__).resolve().parents[1] / "bags"
SAMPLE = ["--markers", "legfoot_synthetic", "--static", str(BAGS / "synthetic_static.tsv")]


def _other_tools_bag(path: Path) -> None:
    """A rosbag2 directory written by another tool (the plain mcap writer: its own library name)."""
    from mcap.writer import Writer
    path.mkdir(parents=True)
    with open(path / f"{path.name}.mcap", "wb") as f:
        w = Writer(f)
        w.start(profile="ros2")
        w.finish()
    (path / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 9}\n")


def _process(out: Path, *extra: str) -> int:
    return main(["process", str(BAGS / "synthetic_walk.tsv"), *SAMPLE, "--side", "right", "--out", str(out),
                 "--no-report", "--no-rrd", *extra])


def test_process_replaces_only_the_recordings_it_wrote(tmp_path, capsys):
    """DIR/recording/ written by legfoot is replaced by the next run; one another tool wrote is
    refused (exit 2, one line naming it and --overwrite) and left as it was, replaced only with
    --overwrite; a folder holding anything that is not a recording is never deleted."""
    out = tmp_path / "out"
    assert _process(out) == 0
    assert _process(out) == 0  # its own recording: replaced
    capsys.readouterr()
    rec = out / "recording"
    import shutil
    shutil.rmtree(rec)
    _other_tools_bag(rec)
    before = {p.name: p.read_bytes() for p in rec.iterdir()}
    assert _process(out) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(rec) in err[0] and "--overwrite" in err[0] and "another tool" in err[0]
    assert {p.name: p.read_bytes() for p in rec.iterdir()} == before
    assert _process(out, "--overwrite") == 0
    from legfoot_ros.recordings.recording import written_by_legfoot
    assert written_by_legfoot(rec)
    (rec / "notes.txt").write_text("mine")
    assert _process(out, "--overwrite") == 2
    assert "notes.txt" in capsys.readouterr().err and (rec / "notes.txt").read_text() == "mine"


@pytest.mark.parametrize("name", ["results.csv", "recording"])
def test_process_never_writes_through_a_link_out_of_its_out(tmp_path, capsys, name):
    """A symbolic link in DIR to somewhere outside it (a file the run would write, or its
    recording folder) is refused before anything is written, naming the link (exit 2), with
    --overwrite too; what it points to is untouched."""
    out = tmp_path / "out"
    out.mkdir()
    elsewhere = tmp_path / "elsewhere"
    if name == "recording":
        _other_tools_bag(elsewhere)
    else:
        elsewhere.write_text("mine")
    (out / name).symlink_to(elsewhere)
    before = sorted(p.name for p in elsewhere.iterdir()) if elsewhere.is_dir() else elsewhere.read_text()
    assert _process(out) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(out / name) in err[0] and "symbolic link" in err[0]
    assert _process(out, "--overwrite") == 2
    assert (sorted(p.name for p in elsewhere.iterdir()) if elsewhere.is_dir() else elsewhere.read_text()) == before
    assert sorted(p.name for p in out.iterdir()) == [name]  # nothing written


@pytest.mark.parametrize("command", ["replay", "live"])
def test_a_graph_run_refuses_an_existing_recording_without_overwrite(tmp_path, capsys, command, monkeypatch):
    """replay and live refuse to start over any existing DIR/recording/ (even their own: an
    earlier run's bag is never replaced silently), exit 2, one line naming it and --overwrite,
    before any node starts; the bag is left as it was."""
    import shutil
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    out = tmp_path / "out"
    out.mkdir()
    shutil.copytree(BAGS / "synthetic_walk", out / "recording")
    before = {p.name: p.read_bytes() for p in (out / "recording").iterdir()}
    argv = (["replay", str(BAGS / "synthetic_walk"), *SAMPLE] if command == "replay" else
            ["live", "--qtm", "127.0.0.1:9", "--plates", "2", "--duration", "1", *SAMPLE])
    assert main([*argv, "--out", str(out), "--no-rrd"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(out / "recording") in err[0] and "--overwrite" in err[0], err
    assert {p.name: p.read_bytes() for p in (out / "recording").iterdir()} == before
    assert not (out / "logs").exists()
