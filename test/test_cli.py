"""The `legfoot` command line: anthropometry, demo, conventions, errors and help.

Most tests call `legfoot_ros.cli.main([...])` in-process (fast); one runs the installed
console script to prove the entry point works. Expected anthropometry values are computed here
from thesis table 3.18 directly, not taken from the core.
"""
from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from legfoot_ros import __version__
from legfoot_ros.cli import main
from legfoot_ros.cli.commands import SIDES

REPO = Path(__file__).resolve().parents[1]

MASS, HEIGHT, FOOT = 87.0, 1.87, 0.27

# Table 3.18: mass % of body mass, length % of foot length (leg: of height), radii of gyration %.
TABLE_3_18 = {
    "toes": (0.289, 27.0, "foot", (30.29, 30.29, 42.84)),
    "midfoot": (0.676, 33.0, "foot", (39.81, 41.18, 43.70)),
    "rearfoot": (1.014, 40.0, "foot", (21.94, 34.21, 34.28)),
    "leg": (4.943, 24.0, "height", (27.11, 25.31, 8.60)),
}

DOFS = ("mtp_flexion", "midtarsal_flexion", "midtarsal_abduction", "midfoot_rotation",
        "talocrural_flexion", "talocalcaneal_inversion", "leg_rotation")
REACTIONS = ("mtp", "midtarsal", "talocalcaneal", "talocrural")


def _subject_args(mass=MASS, height=HEIGHT, foot=FOOT, side="right"):
    return ["--mass", str(mass), "--height", str(height), "--foot-length", str(foot), "--side", side]


def _anthropometry_json(capsys, **kw) -> dict:
    assert main(["anthropometry", *_subject_args(**kw), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


# ------------------------------------------------------------------ anthropometry
def test_anthropometry_json_keys_and_units(capsys):
    """--json prints Anthropometry.to_dict(): subject, segments, bodies, points, vectors, with
    the units in the key names (length_m, mass_kg, com_m, inertia_kgm2, model_frame_m)."""
    d = _anthropometry_json(capsys)
    for key in ("subject", "segments", "bodies", "points", "vectors"):
        assert key in d
    assert d["subject"] == {"mass_kg": MASS, "height_m": HEIGHT, "foot_length_m": FOOT, "side": "right"}
    assert set(d["segments"]) == set(TABLE_3_18)
    for seg in d["segments"].values():
        for key in ("length_m", "mass_kg", "com_m", "inertia_kgm2"):
            assert key in seg
    assert [b["index"] for b in d["bodies"]] == [1, 2, 3, 4, 5, 6]
    assert all("mass_kg" in b and "com_model_frame_m" in b for b in d["bodies"])
    assert list(d["points"]) == [f"P{i}" for i in range(1, 10)]
    assert all("name" in p and len(p["model_frame_m"]) == 3 for p in d["points"].values())
    assert list(d["vectors"]) == [f"v{i}" for i in range(1, 13)]
    for v in d["vectors"].values():
        assert math.isclose(math.hypot(*v["model_frame"]), 1.0, abs_tol=1e-12)


def test_anthropometry_json_matches_table_3_18(capsys):
    """Every segment's length, mass and principal inertias equal the arithmetic of table 3.18
    done here: mass = m% M, length = L% (foot length or height), I = m (r% L)²; the toes'
    mass is 0.289 % of the body mass."""
    d = _anthropometry_json(capsys)
    assert math.isclose(d["segments"]["toes"]["mass_kg"], 0.00289 * MASS, rel_tol=1e-12)
    for name, (mass_pct, len_pct, ref, radii_pct) in TABLE_3_18.items():
        seg = d["segments"][name]
        mass = mass_pct / 100.0 * MASS
        length = len_pct / 100.0 * (FOOT if ref == "foot" else HEIGHT)
        inertia = [mass * (r / 100.0 * length) ** 2 for r in radii_pct]
        assert math.isclose(seg["mass_kg"], mass, rel_tol=1e-12), name
        assert math.isclose(seg["length_m"], length, rel_tol=1e-12), name
        for got, want in zip(seg["inertia_kgm2"], inertia):
            assert math.isclose(got, want, rel_tol=1e-12), name
    body_mass = {b["name"]: b["mass_kg"] for b in d["bodies"]}
    assert math.isclose(body_mass["midfoot_a"] + body_mass["midfoot_b"], 0.00676 * MASS, rel_tol=1e-12)
    assert math.isclose(body_mass["leg_a"] + body_mass["leg_b"], 0.04943 * MASS, rel_tol=1e-12)


def test_anthropometry_left_is_mirror_of_right(capsys):
    """The left leg's points and vectors are the right leg's with y -> -y; masses are the same."""
    right = _anthropometry_json(capsys, side="right")
    left = _anthropometry_json(capsys, side="left")
    assert left["subject"]["side"] == "left"
    for p, r in right["points"].items():
        x, y, z = r["model_frame_m"]
        assert left["points"][p]["model_frame_m"] == pytest.approx([x, -y, z], abs=1e-15)
    for v, r in right["vectors"].items():
        x, y, z = r["model_frame"]
        assert left["vectors"][v]["model_frame"] == pytest.approx([x, -y, z], abs=1e-15)
    assert right["points"]["P7"]["model_frame_m"][1] != 0.0  # the mirror is not trivial
    for name in TABLE_3_18:
        assert left["segments"][name]["mass_kg"] == right["segments"][name]["mass_kg"]


def test_anthropometry_table_output(capsys):
    """Without --json a readable table lists the four segments, six bodies, P1-P9 with their
    names, v1-v12, and says the units (m, kg, mm, kg·m²)."""
    assert main(["anthropometry", *_subject_args()]) == 0
    out = capsys.readouterr().out
    for word in ("toes", "midfoot", "rearfoot", "leg", "midfoot_a", "leg_b", "talocrural", "toe_tip",
                 "length m", "mass kg", "mm", "kg·m²"):
        assert word in out
    for i in range(1, 10):
        assert f"P{i} " in out
    for i in range(1, 13):
        assert f"v{i} " in out
    assert "-0.00 " not in out and "-0.0000 " not in out
    toes = next(line for line in out.splitlines() if line.strip().startswith("toes "))
    assert f"{0.00289 * MASS:.4f}" in toes


BAD_INPUTS = [
    (["--mass", "0"], "--mass"),
    (["--mass", "-3"], "--mass"),
    (["--mass", "nan"], "--mass"),
    (["--mass", "abc"], "--mass"),
    (["--height", "0"], "--height"),
    (["--height", "1.7", "--foot-length", "0.6"], "--foot-length"),
    (["--height", "1.7", "--foot-length", "0.4"], "--foot-length"),   # foot/height 0.24: implausible
    (["--side", "middle"], "--side"),
]


@pytest.mark.parametrize("override, flag", BAD_INPUTS, ids=[" ".join(o) for o, _ in BAD_INPUTS])
def test_anthropometry_bad_input_exits_2_naming_the_flag(capsys, override, flag):
    """A bad subject value (zero, negative, non-finite, implausible, unknown side, not a number)
    exits with status 2 and one stderr line naming the flag as typed; no traceback."""
    args = dict(zip(_subject_args()[0::2], _subject_args()[1::2]))
    args.update(dict(zip(override[0::2], override[1::2])))
    argv = ["anthropometry"] + [x for kv in args.items() for x in kv]
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert flag in lines[0]
    assert "_kg" not in lines[0] and "_m:" not in lines[0]  # core names are mapped to flags
    assert "Traceback" not in captured.err


def test_demo_bad_subject_exits_2(capsys, tmp_path):
    """demo validates the subject the same way and writes nothing when it is bad."""
    out = tmp_path / "demo"
    assert main(["demo", "--offline", "--out", str(out), "--mass", "-1"]) == 2
    err = capsys.readouterr().err
    assert "--mass" in err and "Traceback" not in err
    assert not out.exists()


def test_sides_match_core():
    """The CLI's side choices are the core's (kept separately so --help skips the core import)."""
    from legfoot_ros.core.conventions import SIDES as CORE_SIDES
    assert SIDES == CORE_SIDES


# ------------------------------------------------------------------ demo
@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory):
    """One run of `legfoot demo` (default subject, 2 cycles) shared by the demo tests."""
    out = tmp_path_factory.mktemp("demo") / "new" / "dir"
    assert main(["demo", "--offline", "--out", str(out)]) == 0
    return out


def test_demo_writes_three_files(demo_dir):
    """demo creates the missing output directory and writes anthropometry.json (the subject 1
    anthropometry), results.csv and summary.json."""
    for name in ("anthropometry.json", "results.csv", "summary.json"):
        assert (demo_dir / name).is_file()
    anth = json.loads((demo_dir / "anthropometry.json").read_text())
    assert anth["subject"] == {"mass_kg": 87.0, "height_m": 1.87, "foot_length_m": 0.27, "side": "right"}


def test_demo_results_csv_columns_and_rows(demo_dir):
    """results.csv has one row per frame (= summary frames, 2 cycles at 100 Hz) and every
    listed column; COP is empty exactly when no body is loaded."""
    summary = json.loads((demo_dir / "summary.json").read_text())
    with open(demo_dir / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == summary["frames"] == int(round(2 * 1.1 * 100)) + 1
    cols = set(rows[0])
    from legfoot_ros.outputs.process_outputs import results_columns
    assert list(rows[0]) == results_columns()  # the columns of legfoot process, in its order
    want = {"time_s", "gait_phase_pct", "loaded_body", "constraint_residual"}
    for dof in DOFS:
        want |= {f"{dof}_angle_deg", f"{dof}_moment_nm", f"{dof}_moment_nm_per_kg", f"{dof}_power_w"}
    for joint in REACTIONS:
        want |= {f"{joint}_force_{a}_n" for a in "xyz"}
    for a in "xyz":
        want |= {f"knee_force_{a}_n", f"knee_moment_{a}_nm", f"grf_{a}_n", f"cop_{a}_m"}
    assert want <= cols, want - cols
    times = [float(r["time_s"]) for r in rows]
    assert times == sorted(times)
    phase = [float(r["gait_phase_pct"]) for r in rows]
    assert min(phase) == 0.0 and 99.0 < max(phase) < 100.0  # % of the gait cycle
    assert all(r["kinetics"] == "1" and r["quality_flags"] == "ok" for r in rows)
    for r in rows:
        contact = r["loaded_body"] != ""
        assert (r["cop_x_m"] != "") == contact
        if contact:
            assert r["loaded_body"] in ("toes", "midfoot", "rearfoot")
        else:
            assert float(r["grf_z_n"]) == 0.0
        assert math.isclose(float(r["talocrural_flexion_moment_nm_per_kg"]),
                            float(r["talocrural_flexion_moment_nm"]) / 87.0, rel_tol=1e-5, abs_tol=1e-12)  # 6 digits each
    assert any(r["loaded_body"] for r in rows) and not all(r["loaded_body"] for r in rows)


def test_demo_summary_physics(demo_dir):
    """summary.json: whole-system force balance error < 1e-8 N; the peak talocrural moment is
    positive (plantarflexion, Winter) and 0.5-2.5 N·m/kg; a note says the motion is synthetic."""
    s = json.loads((demo_dir / "summary.json").read_text())
    assert s["balance_error_max_n"] < 1e-8
    tc = s["dofs"]["talocrural_flexion"]
    assert tc["peak_positive_moment_nm"] > 0.0
    assert tc["peak_positive_moment_nm"] > -tc["peak_negative_moment_nm"]
    assert 0.5 <= tc["peak_positive_moment_nm_per_kg"] <= 2.5
    assert math.isclose(tc["peak_positive_moment_nm_per_kg"], tc["peak_positive_moment_nm"] / 87.0, rel_tol=1e-12)
    assert set(s["dofs"]) == set(DOFS)
    for d in s["dofs"].values():
        assert d["angle_range_deg"] >= 0.0
    assert s["subject"]["mass_kg"] == 87.0 and s["side"] == "right"
    assert s["rate_hz"] == pytest.approx(100.0)
    assert 0.5 < s["peak_vertical_grf_bw"] < 2.0
    assert s["max_constraint_residual"] < 1e-9
    assert s["processing_time_s"] > 0 and s["frames_per_s"] > 0
    assert "synthetic" in s["note"]


def test_demo_prints_summary(tmp_path, capsys):
    """demo prints frames, peak talocrural moment in N·m/kg, peak vertical GRF in BW, the balance
    error and where the files are; --side left and --cycles work."""
    out = tmp_path / "left"
    assert main(["demo", "--offline", "--out", str(out), "--side", "left", "--cycles", "1"]) == 0
    text = capsys.readouterr().out
    for word in ("frames", "N·m/kg", "BW", "balance", str(out)):
        assert word in text
    s = json.loads((out / "summary.json").read_text())
    assert s["side"] == "left" and s["frames"] == 111
    assert s["balance_error_max_n"] < 1e-8
    assert 0.5 <= s["dofs"]["talocrural_flexion"]["peak_positive_moment_nm_per_kg"] <= 2.5


def test_the_graph_demo_replaces_only_its_own_recording(tmp_path, capsys, monkeypatch):
    """``legfoot demo`` (the graph) run again over its DIR: a recording legfoot wrote there is
    deleted before the replay starts (no --overwrite needed); another tool's recording, or a
    folder with a file that is not a recording, is refused (exit 2, one line naming it) and
    left as it was, and the replay does not start; --overwrite hands the choice to the replay.
    The replay itself is a stand-in here."""
    from mcap.writer import Writer

    from legfoot_ros.cli import commands as cli
    from legfoot_ros.recordings.recording import RecordingWriter, written_by_legfoot

    replays: list[list[str]] = []
    real = cli.main

    def stand_in(argv):
        if argv[0] != "replay":
            return real(argv)
        replays.append(argv)
        return 0

    monkeypatch.setattr(cli, "main", stand_in)
    out = tmp_path / "demo"
    rec = out / "recording"
    with RecordingWriter(rec) as w:
        w.write_marker_labels(["a"], stamp_ns=1)
    assert written_by_legfoot(rec)
    assert real(["demo", "--out", str(out)]) == 0
    assert not rec.exists() and len(replays) == 1 and "--overwrite" not in replays[0]

    rec.mkdir()
    with open(rec / "recording.mcap", "wb") as f:  # another tool's: the plain mcap writer's library name
        w = Writer(f)
        w.start(profile="ros2")
        w.finish()
    (rec / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 9}\n")
    before = {q.name: q.read_bytes() for q in rec.iterdir()}
    capsys.readouterr()
    assert real(["demo", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(rec) in err[0] and "another tool" in err[0] and "--overwrite" in err[0]
    assert {q.name: q.read_bytes() for q in rec.iterdir()} == before and len(replays) == 1
    assert real(["demo", "--out", str(out), "--overwrite"]) == 0 and "--overwrite" in replays[-1]

    (rec / "notes.txt").write_text("mine")
    assert real(["demo", "--out", str(out)]) == 2
    assert "notes.txt" in capsys.readouterr().err and (rec / "notes.txt").read_text() == "mine"
    assert len(replays) == 2


# ------------------------------------------------------------------ conventions, help, version
def test_conventions_prints_table(capsys):
    """conventions prints the Markdown table of the core (one row per DOF)."""
    from legfoot_ros.core.conventions import conventions_markdown
    assert main(["conventions"]) == 0
    out = capsys.readouterr().out
    assert out.strip() == conventions_markdown()
    for dof in DOFS:
        assert f"`{dof}`" in out


@pytest.mark.parametrize("argv, words", [
    ([], ["anthropometry", "demo", "conventions", "--version"]),
    (["anthropometry"], ["--mass", "kg", "--height", "--foot-length", " m", "--side", "--json"]),
    (["demo"], ["--out", "--side", "--cycles", "--mass", "kg", "--height", "--foot-length", "87"]),
    (["conventions"], ["conventions", "N·m"]),
])
def test_help_exits_0_and_lists_options(capsys, argv, words):
    """--help of the top level and of each subcommand exits 0 and mentions its options (with units)."""
    assert main([*argv, "--help"]) == 0
    out = capsys.readouterr().out
    for w in words:
        assert w in out


def test_version(capsys):
    """--version prints the package version."""
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"legfoot {__version__}"


def test_missing_command_and_unknown_option_exit_2(capsys):
    """No subcommand, or an unknown option, is a usage error: status 2, one stderr line."""
    assert main([]) == 2
    assert main(["demo", "--out", "x", "--frobnicate"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 2 and "Traceback" not in err


def test_console_script_entry_point():
    """The installed `legfoot` console script (pip install -e . into .venv, next to this
    interpreter) and `python -m legfoot_ros.cli` both run --help with status 0."""
    script = Path(sys.executable).parent / "legfoot"
    assert script.exists(), f"{script} missing: run ./dev env"
    for cmd in ([str(script), "--help"], [sys.executable, "-m", "legfoot_ros.cli", "--help"]):
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=REPO, env=os.environ.copy())
        assert proc.returncode == 0, (cmd, proc.stderr)
        assert "usage: legfoot" in proc.stdout and "demo" in proc.stdout


def test_the_command_line_parser_loads_no_compiled_core():
    """Building ``legfoot``'s parser (every command's options) imports neither numba nor scipy:
    ``legfoot --help`` starts in about 0.15 s, and ``legfoot process`` forks its rerun writer
    before the compiled core loads (issue #13)."""
    import subprocess
    import sys

    probe = ("import sys\nfrom legfoot_ros.cli.commands import build_parser\nbuild_parser()\n"
             "print(sorted(m for m in sys.modules if m.split('.')[0] in ('numba', 'scipy', 'rclpy')))")
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]", proc.stdout


# ------------------------------------------------------------------ subject numbers on every command
_SUBJECT_COMMANDS = {
    "process": ["process", "missing.c3d", "--markers", "chiba_msfoot", "--out", "OUT"],
    "calibrate": ["calibrate", "missing.c3d", "--markers", "chiba_msfoot", "--side", "right", "--out", "OUT/s.yaml"],
    "replay": ["replay", "missing.c3d", "--markers", "chiba_msfoot", "--out", "OUT"],
    "live": ["live", "--markers", "chiba_msfoot", "--out", "OUT"],  # no --qtm: nothing could connect
    "normative build": ["normative", "build", "missing.c3d", "--markers", "chiba_msfoot", "--out", "OUT/b.json"],
}
_BAD_SUBJECT_NUMBERS = [("--mass", "0"), ("--mass", "-70"), ("--mass", "nan"), ("--mass", "inf"), ("--mass", "7000"),
                        ("--height", "0"), ("--height", "175"), ("--foot-length", "0"), ("--foot-length", "260")]


_BAD_SUBJECT_CASES = [(c, f, v) for c in _SUBJECT_COMMANDS for f, v in _BAD_SUBJECT_NUMBERS
                      if f != "--foot-length" or c in ("process", "calibrate")]  # the others have no --foot-length


@pytest.mark.parametrize("command, flag, value", _BAD_SUBJECT_CASES, ids=[" ".join(c) for c in _BAD_SUBJECT_CASES])
def test_subject_numbers_out_of_bounds_are_refused_on_every_command(capsys, tmp_path, command, flag, value):
    """--mass/--height/--foot-length that are <= 0, non-finite or absurd (mass 2-400 kg, height
    0.4-2.8 m, foot 0.05-0.5 m) are refused at parsing by every command that takes them: exit 2,
    one line naming the flag and the bounds, nothing written."""
    argv = [a.replace("OUT", str(tmp_path / "out")) for a in _SUBJECT_COMMANDS[command]]
    assert main(argv + [flag, value]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and flag in err[0] and " to " in err[0], err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", ["process", "replay", "live"])
def test_subject_numbers_beside_a_subject_file_are_a_usage_error(capsys, tmp_path, command):
    """--mass (or --height) with --subject would be ignored (the subject file fixes the model):
    it is refused as a usage error, exit 2, naming both options, before anything runs."""
    argv = [a.replace("OUT", str(tmp_path / "out")) for a in _SUBJECT_COMMANDS[command]]
    assert main(argv + ["--subject", str(tmp_path / "subject.yaml"), "--mass", "70"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--mass" in err[0] and "--subject" in err[0], err
    assert not (tmp_path / "out").exists()


def test_the_lag_options_state_the_core_default_and_refuse_both_lags(capsys, tmp_path):
    """The help of --lag-ms states the lag the nodes use when none is given (core.leg's, written
    into the help without loading the compiled core), and a lag in frames and in ms together is a
    usage error naming both flags."""
    from legfoot_ros.cli import main
    from legfoot_ros.cli.replay import DEFAULT_LAG_HELP
    from legfoot_ros.core.leg import DEFAULT_LAG_MS

    assert float(DEFAULT_LAG_HELP) == DEFAULT_LAG_MS
    assert main(["replay", "--help"]) == 0
    assert f"default {DEFAULT_LAG_HELP} ms" in " ".join(capsys.readouterr().out.split())
    assert main(["replay", "x", "--markers", "m", "--out", str(tmp_path), "--lag", "5", "--lag-ms", "50"]) == 2
    assert "--lag" in capsys.readouterr().err
