"""``legfoot process --export c3d,opensim``: the results back in the lab's formats, read back.

The exported C3D is read with ezc3d (and with the package's own reader) and the .mot/.sto
with the opensim package and with a parser of the storage format written here, and compared
with results.csv: every exported value equals the csv's within its printed precision (6
significant digits, plus float32 rounding in a C3D), NaN / invalid / no row where the csv is
empty, and the original markers, analogs and parameters of the input file unchanged. The
label -> csv column table below is written out here, independently of ``outputs.exports``.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np
import pytest

from legfoot_ros.cli import main
from support import DATA

CHIBA03 = DATA / "chiba_msfoot" / "walkNorm_NP1023a03.c3d"
CHIBA16 = DATA / "chiba_msfoot" / "walkNorm_NP1001a16.c3d"
REHA = DATA / "rehazenter_2014001"
OSIM = DATA / "opensim_gait2354"

pytestmark = pytest.mark.skipif(not DATA.is_dir(), reason=f"shared data not found at {DATA}")

ezc3d = pytest.importorskip("ezc3d")

# label (without R/L) -> (POINT group, scale from the csv value to the file's, {axis: csv columns summed})
ANGLES = {
    "MTPAngles": {"x": ["mtp_flexion_angle_deg"]},
    "MidtarsalAngles": {"x": ["midtarsal_flexion_angle_deg"], "z": ["midtarsal_abduction_angle_deg"]},
    "MidfootAngles": {"y": ["midfoot_rotation_angle_deg"]},
    "TalocruralAngles": {"x": ["talocrural_flexion_angle_deg"]},
    "TalocalcanealAngles": {"y": ["talocalcaneal_inversion_angle_deg"]},
    "LegAngles": {"z": ["leg_rotation_angle_deg"]},
}
MOMENTS = {k.replace("Angles", "Moment"): {a: [c.replace("angle_deg", "moment_nm_per_kg") for c in cols]
                                           for a, cols in v.items()} for k, v in ANGLES.items()}
POWERS = {
    "MTPPower": {"z": ["mtp_flexion_power_w_per_kg"]},
    "MidtarsalPower": {"z": ["midtarsal_flexion_power_w_per_kg", "midtarsal_abduction_power_w_per_kg"]},
    "MidfootPower": {"z": ["midfoot_rotation_power_w_per_kg"]},
    "TalocruralPower": {"z": ["talocrural_flexion_power_w_per_kg"]},
    "TalocalcanealPower": {"z": ["talocalcaneal_inversion_power_w_per_kg"]},
    "LegPower": {"z": ["leg_rotation_power_w_per_kg"]},
}
FORCES = {f"{stem}Force": {a: [f"{joint}_force_proximal_{a}_n"] for a in "xyz"}
          for stem, joint in (("MTP", "mtp"), ("Midtarsal", "midtarsal"), ("Talocalcaneal", "talocalcaneal"),
                              ("Talocrural", "talocrural"))}
GROUPS = {"ANGLES": ANGLES, "MOMENTS": MOMENTS, "POWERS": POWERS, "FORCES": FORCES}
DOFS = ["mtp_flexion", "midtarsal_flexion", "midtarsal_abduction", "midfoot_rotation", "talocrural_flexion",
        "talocalcaneal_inversion", "leg_rotation"]


def _scale(group: str, mass: float, units: dict[str, str]) -> float:
    """csv value -> the file's: N·m/kg -> N·mm/kg (Nmm) or N·m/kg, N -> N/kg."""
    if group == "MOMENTS":
        return {"Nmm": 1000.0, "Nm": 1.0}[units["MOMENT_UNITS"]]
    if group == "FORCES":
        return 1.0 / mass
    return 1.0


def _csv(path: Path) -> dict[str, list[str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    return {k: [r[k] for r in rows] for k in rows[0]}


def half_unit(cells: list[str]) -> np.ndarray:
    """Per cell, half a unit in the last of the 6 significant digits results.csv prints (0 for 0)."""
    v = np.array([float(c) if c else np.nan for c in cells])
    with np.errstate(divide="ignore", invalid="ignore"):
        exp = np.floor(np.log10(np.abs(v)))
    return np.where(v == 0, 0.0, 0.5 * 10.0 ** (exp - 5))


def mismatches(exported: np.ndarray, columns: list[list[str]], scale: float, *, float32: bool) -> np.ndarray:
    """Frames where ``exported`` (frames,) is not the sum of the csv ``columns`` times ``scale``
    within their printed precision (and float32 rounding), or is a number where a cell is empty,
    or NaN where every cell has a value."""
    vals = np.array([[float(c) if c else np.nan for c in col] for col in columns])
    empty = np.isnan(vals).any(axis=0)
    expected = vals.sum(axis=0) * scale
    tol = sum(half_unit(col) for col in columns) * abs(scale)
    if float32:
        tol = tol + np.abs(expected) * 2.0 ** -23
    with np.errstate(invalid="ignore"):
        wrong = ~(np.abs(exported - expected) <= tol + 1e-12)
    return np.where(empty, ~np.isnan(exported), wrong)


@pytest.fixture(scope="module")
def both(tmp_path_factory) -> Path:
    """chiba NP1023a03 processed with both legs and --export c3d,opensim."""
    out = tmp_path_factory.mktemp("export") / "both"
    assert main(["process", "--no-rrd", str(CHIBA03), "--markers", "chiba_msfoot", "--out", str(out), "--no-recording",
                 "--no-report", "--export", "c3d,opensim"]) == 0
    return out


def _continued(point, name: str) -> list[str]:
    """A POINT string list with its C3D continuations (NAME, NAME2, NAME3 ...)."""
    out, i = list(point[name]["value"]), 2
    while f"{name}{i}" in point:
        out += point[f"{name}{i}"]["value"]
        i += 1
    return out


def _labels(point) -> list[str]:
    return _continued(point, "LABELS")


def _descriptions(point) -> list[str]:
    return _continued(point, "DESCRIPTIONS")


def check_c3d_against_csv(c3d_path: Path, leg_dirs: dict[str, Path]) -> dict[str, int]:
    """Every exported point of each leg against its results.csv (``mismatches``), the
    components without a DOF exactly 0, invalid frames (residual -1, NaN) exactly where a cell
    is empty. Returns counts: values compared, invalid point-frames, points."""
    c = ezc3d.c3d(str(c3d_path))
    point = c["parameters"]["POINT"]
    labels = _labels(point)
    xyz = c["data"]["points"][:3]
    residual = c["data"]["meta_points"]["residuals"][0]
    units = {k: point[k]["value"][0] for k in ("ANGLE_UNITS", "MOMENT_UNITS", "POWER_UNITS", "FORCE_UNITS")}
    assert units["ANGLE_UNITS"] == "deg" and units["POWER_UNITS"] == "W" and units["FORCE_UNITS"] == "N"
    counts = {"values": 0, "invalid": 0, "points": 0}
    for side, leg in leg_dirs.items():
        table = _csv(leg / "results.csv")
        mass = json.loads((leg / "summary.json").read_text())["subject"]["mass_kg"]
        for group, outputs in GROUPS.items():
            listed = point[group]["value"]
            for stem, axes in outputs.items():
                label = side[0].upper() + stem
                assert label in listed, f"{label} not in POINT:{group}"
                i = labels.index(label)
                scale = _scale(group, mass, units)
                for k, axis in enumerate("xyz"):
                    if axis in axes:
                        bad = mismatches(xyz[k, i], [table[col] for col in axes[axis]], scale, float32=True)
                        assert not bad.any(), (label, axis, np.flatnonzero(bad)[:5])
                        counts["values"] += int(np.isfinite(xyz[k, i]).sum())
                    else:
                        assert np.all((xyz[k, i] == 0) | np.isnan(xyz[k, i])), (label, axis)
                empty = np.zeros(xyz.shape[2], bool)
                for cols in axes.values():
                    for col in cols:
                        empty |= np.array([cell == "" for cell in table[col]])
                assert np.array_equal(residual[i] < 0, empty), label
                assert np.isnan(xyz[:, i, empty]).all() and np.isfinite(xyz[:, i, ~empty]).all(), label
                counts["invalid"] += int(empty.sum())
                counts["points"] += 1
    return counts


def test_both_legs_c3d_equals_results_csv(both):
    """The both-legs C3D carries 22 points per leg (6 angles, 6 moments, 6 powers, 4 forces, R and
    L), each equal to the leg's results.csv (moments N·mm/kg, powers W/kg, forces N/kg), invalid
    exactly where the csv is empty, and some frames of each kind, so both branches are tested."""
    path = both / "walkNorm_NP1023a03_legfoot.c3d"
    counts = check_c3d_against_csv(path, {"right": both / "right", "left": both / "left"})
    assert counts["points"] == 44
    assert counts["values"] > 20_000 and counts["invalid"] > 1_000, counts


def test_c3d_outputs_sit_beside_nexus_plug_in_gait_on_its_scale(both):
    """The chiba file has Nexus's own Plug-in-Gait outputs: in the exported file our talocrural
    moment (x, N·mm/kg), angle (x, deg) and power (z, W/kg) of each leg follow PiG's ankle ones
    with the same sign and unit (correlation > 0.95 over the frames both have, moment peaks
    within 15 %), as a viewer plotting them together shows."""
    c = ezc3d.c3d(str(both / "walkNorm_NP1023a03_legfoot.c3d"))
    labels, xyz = _labels(c["parameters"]["POINT"]), c["data"]["points"][:3]
    for s in "RL":
        for ours, pig, k in (("TalocruralMoment", "AnkleMoment", 0), ("TalocruralAngles", "AnkleAngles", 0),
                             ("TalocruralPower", "AnklePower", 2)):
            a, b = xyz[k, labels.index(s + ours)], xyz[k, labels.index(s + pig)]
            ok = np.isfinite(a) & np.isfinite(b)
            assert ok.sum() > 250 and np.corrcoef(a[ok], b[ok])[0, 1] > 0.95, (s + ours, ok.sum())
            if ours.endswith("Moment"):
                assert 0.85 < np.nanmax(a) / np.nanmax(b) < 1.15, (np.nanmax(a), np.nanmax(b))


def test_c3d_keeps_the_original_points_analogs_and_parameters(both):
    """The exported C3D holds the original's points, residuals, camera masks and analogs bit for
    bit and the original's parameters; what changes is documented: POINT:USED, LABELS2/
    DESCRIPTIONS2, the model-output lists and the EVENT group grow (the old entries first; EVENT:USED
    counts the added events), DATA_START moves, and
    ezc3d adds POINT:UNITS2, the EZC3D and ROTATION groups and stores EVENT:GENERIC_FLAGS as
    integers. The package's own C3D reader gives the same markers and plates from both files
    (it leaves the listed model outputs out)."""
    old, new = ezc3d.c3d(str(CHIBA03)), ezc3d.c3d(str(both / "walkNorm_NP1023a03_legfoot.c3d"))
    n0 = old["data"]["points"].shape[1]
    assert new["data"]["points"].shape == (4, n0 + 44, old["data"]["points"].shape[2])
    assert np.array_equal(new["data"]["points"][:, :n0], old["data"]["points"], equal_nan=True)
    for key in ("residuals", "camera_masks"):
        assert np.array_equal(new["data"]["meta_points"][key][:, :n0], old["data"]["meta_points"][key])
    assert np.array_equal(new["data"]["analogs"], old["data"]["analogs"])
    assert new["header"]["points"] == old["header"]["points"] | {"size": n0 + 44}
    assert new["header"]["analogs"] == old["header"]["analogs"]

    p_old, p_new = old["parameters"], new["parameters"]
    assert int(p_new["POINT"]["USED"]["value"][0]) == len(_labels(p_new["POINT"])) == n0 + 44
    grown = {("POINT", k) for k in ("LABELS", "LABELS2", "DESCRIPTIONS", "DESCRIPTIONS2", "ANGLES", "MOMENTS",
                                    "POWERS", "FORCES")}
    grown |= {("EVENT", k) for k in ("LABELS", "CONTEXTS", "DESCRIPTIONS", "SUBJECTS", "ICON_IDS", "GENERIC_FLAGS")}
    skipped = {("POINT", "USED"), ("POINT", "DATA_START"), ("EVENT", "USED"), ("EVENT", "TIMES")}
    for group in p_old:
        assert group in p_new, group
        for name in p_old[group]:
            if name == "__METADATA__" or (group, name) in skipped:
                continue
            a, b = p_old[group][name], p_new[group][name]
            va, vb = a["value"], b["value"]
            if (group, name) in grown:
                assert list(vb[:len(va)]) == list(va), (group, name)
            elif isinstance(va, np.ndarray):
                assert np.array_equal(va, vb), (group, name)
            else:
                assert va == vb, (group, name)
            assert a["description"] == b["description"], (group, name)
    n_events = int(p_old["EVENT"]["USED"]["value"][0])
    times_old, times_new = p_old["EVENT"]["TIMES"]["value"], p_new["EVENT"]["TIMES"]["value"]
    assert np.array_equal(times_new[:, :n_events], times_old[:, :n_events])
    assert set(p_new) - set(p_old) == {"EZC3D", "ROTATION"}
    assert set(p_new["POINT"]) - set(p_old["POINT"]) == {"UNITS2"}

    from legfoot_ros.files.c3d import read_c3d
    a, b = read_c3d(CHIBA03), read_c3d(both / "walkNorm_NP1023a03_legfoot.c3d")
    assert a.markers.labels == b.markers.labels
    assert np.array_equal(a.markers.positions_m, b.markers.positions_m, equal_nan=True)
    assert len(a.plates) == len(b.plates) and all(np.array_equal(pa.force_n, pb.force_n, equal_nan=True)
                                                  for pa, pb in zip(a.plates, b.plates))


def test_the_c3d_event_group_holds_the_detected_events(both):
    """The exported C3D's EVENT group keeps the file's own events and adds every event the run
    detected (each leg's summary.json ``events`` of its own foot whose source is not the file):
    LABELS 'Foot Strike' (IC) / 'Foot Off' (TO), CONTEXTS 'Right'/'Left', TIMES (minutes,
    seconds) of capture time, i.e. the summary's time plus the header's first frame / rate (within
    float32), ICON_IDS 1/2 as Nexus's; ezc3d reads them, and so does the package's own reader."""
    path = both / "walkNorm_NP1023a03_legfoot.c3d"
    old, new = ezc3d.c3d(str(CHIBA03)), ezc3d.c3d(str(path))
    e0, e1 = old["parameters"]["EVENT"], new["parameters"]["EVENT"]
    n0, n1 = int(e0["USED"]["value"][0]), int(e1["USED"]["value"][0])
    start = old["header"]["points"]["first_frame"] / old["header"]["points"]["frame_rate"]
    expected = []
    for side in ("right", "left"):
        doc = json.loads((both / side / "summary.json").read_text())
        expected += [({"right": "Right", "left": "Left"}[side], {"IC": "Foot Strike", "TO": "Foot Off"}[e["kind"]],
                      e["time_s"] + start) for e in doc["events"] if e["side"] == side and e["source"] != "file"]
    expected.sort(key=lambda x: x[2])
    assert len(expected) >= 4, expected
    times = new["parameters"]["EVENT"]["TIMES"]["value"]
    got = [(e1["CONTEXTS"]["value"][i], e1["LABELS"]["value"][i], 60.0 * times[0, i] + times[1, i])
           for i in range(n0, n1)]
    assert n1 - n0 == len(expected) and len(e1["LABELS"]["value"]) == n1 and times.shape == (2, n1)
    for (c, lab, t), (ce, le, te) in zip(got, expected):
        assert (c, lab) == (ce, le) and abs(t - te) < 2e-6 * max(1.0, te), ((c, lab, t), (ce, le, te))
    assert [int(v) for v in e1["ICON_IDS"]["value"][n0:]] == [1 if lab == "Foot Strike" else 2 for _, lab, _ in got]
    assert all(d.startswith("legfoot_ros: ") for d in e1["DESCRIPTIONS"]["value"][n0:])

    from legfoot_ros.files.c3d import read_c3d
    read = [(e.context, e.label, e.time_s) for e in read_c3d(path).events if e.label in ("Foot Strike", "Foot Off")]
    for (c, lab, t) in expected:
        assert any(rc == c and rl == lab and abs(rt - (t - start)) < 1e-5 for rc, rl, rt in read), (c, lab, t)


def test_a_c3d_without_an_event_group_gets_one(tmp_path):
    """rehazenter's static trial has no EVENT group: ``add_events`` makes one that ezc3d writes and
    reads back (USED 2, the labels, contexts, Nexus's icons and the times in (minutes, seconds)),
    and the package's reader gives the events at their times."""
    ezc3d = pytest.importorskip("ezc3d")
    from legfoot_ros.files.c3d import read_c3d
    from legfoot_ros.outputs.exports import add_events
    from legfoot_ros.core.events import GaitEvent

    static = DATA / "rehazenter_2014001" / "2014001_ST.c3d"
    if not static.is_file():
        pytest.skip(f"shared trial not found: {static}")
    c = ezc3d.c3d(str(static))
    assert "EVENT" not in c["parameters"]
    events = [GaitEvent("right", "IC", 0.25, "plate"), GaitEvent("left", "TO", 0.75, "kinematic")]
    assert add_events(c["parameters"], events, start_s=0.0) == 2
    c.write(str(tmp_path / "st.c3d"))
    e = ezc3d.c3d(str(tmp_path / "st.c3d"))["parameters"]["EVENT"]
    assert int(e["USED"]["value"][0]) == 2
    assert list(e["LABELS"]["value"]) == ["Foot Strike", "Foot Off"] and list(e["CONTEXTS"]["value"]) == ["Right", "Left"]
    assert [int(v) for v in e["ICON_IDS"]["value"]] == [1, 2]
    assert np.allclose(e["TIMES"]["value"], [[0.0, 0.0], [0.25, 0.75]])
    read = [(ev.context, ev.label, round(ev.time_s, 6)) for ev in read_c3d(tmp_path / "st.c3d").events]
    assert read == [("Right", "Foot Strike", 0.25), ("Left", "Foot Off", 0.75)]


def read_storage_text(path: Path) -> tuple[dict[str, str], list[str], np.ndarray]:
    """An OpenSim storage file parsed here: header key=value lines (the first line is the name),
    ``endheader``, the column row, rows of numbers (NaN would be an error: Storage cannot read
    it). Returns (header, columns, values (rows, columns))."""
    lines = path.read_text(encoding="utf-8").splitlines()
    end = lines.index("endheader")
    header = {"name": lines[0], **dict(line.split("=", 1) for line in lines[1:end])}
    columns = lines[end + 1].split("\t")
    values = np.array([[float(x) for x in line.split("\t")] for line in lines[end + 2:]]).reshape(-1, len(columns))
    assert np.isfinite(values).all(), path
    assert int(header["nRows"]) == len(values) and int(header["nColumns"]) == len(columns)
    return header, columns, values


def check_storage_against_csv(columns: list[str], values: np.ndarray, table: dict[str, list[str]], side: str,
                              kind: str) -> int:
    """Rows exactly the csv frames where every one of the file's columns has a value; each value
    the csv's (angles deg; moments minus the Winter moment, N·m) within its printed precision.
    Returns the number of rows."""
    sfx = {"right": "_r", "left": "_l"}[side]
    if kind == "angles":
        want = [f"{d}{sfx}" for d in DOFS]
        csv_cols, sign = [f"{d}_angle_deg" for d in DOFS], 1.0
    else:
        want = [f"{d}{sfx}_moment" for d in DOFS]
        csv_cols, sign = [f"{d}_moment_nm" for d in DOFS], -1.0
    assert columns == ["time", *want]
    full = np.all([[cell != "" for cell in table[c]] for c in csv_cols], axis=0)
    times = np.array([float(t) for t in table["time_s"]])
    assert np.allclose(values[:, 0], times[full], atol=5e-7, rtol=0)
    for k, col in enumerate(csv_cols):
        exported = np.full(len(times), np.nan)
        exported[full] = values[:, k + 1]
        cells = [cell if f else "" for cell, f in zip(table[col], full)]
        bad = mismatches(exported, [cells], sign, float32=False)
        assert not bad.any(), (col, np.flatnonzero(bad)[:5])
    return int(full.sum())


def test_mot_and_sto_equal_results_csv(both):
    """Per leg, angles.mot (inDegrees=yes) and moments.sto (inDegrees=no), parsed here: the
    coordinate columns ``<dof>_r``/``_l`` and ``..._moment``, rows exactly the frames with every
    value (kinetics for the moments), values the csv's."""
    for side in ("right", "left"):
        table = _csv(both / side / "results.csv")
        h, cols, vals = read_storage_text(both / side / "angles.mot")
        assert h["inDegrees"] == "yes" and h["version"] == "1"
        assert check_storage_against_csv(cols, vals, table, side, "angles") == 552
        h, cols, vals = read_storage_text(both / side / "moments.sto")
        assert h["inDegrees"] == "no"
        rows = check_storage_against_csv(cols, vals, table, side, "moments")
        assert rows == sum(k == "1" for k in table["kinetics"]) and 200 < rows < 552


@pytest.fixture(scope="module")
def opensim():
    """The opensim package, imported with os.environ restored afterwards: on Linux its
    ``__init__`` sets LD_LIBRARY_PATH to PATH (and prepends to PATH, sets SIMBODY_HOME), which
    would break every later subprocess that needs the ROS wheels' libraries (test_ros_smoke).
    Its log goes to stdout only, not to an opensim.log in the working directory."""
    saved = dict(os.environ)
    try:
        module = pytest.importorskip("opensim", reason="the opensim package (requirements-dev.txt) is not installed")
    finally:
        os.environ.clear()
        os.environ.update(saved)
    module.Logger.removeFileSink()
    return module


def test_importing_opensim_leaves_the_environment(opensim):
    """The fixture's import leaves LD_LIBRARY_PATH, PATH and SIMBODY_HOME as they were."""
    assert "SIMBODY_HOME" not in os.environ or not os.environ["SIMBODY_HOME"].startswith(
        os.path.dirname(opensim.__file__))
    assert os.path.dirname(opensim.__file__) not in os.environ.get("LD_LIBRARY_PATH", "").split(os.pathsep)


def test_opensim_reads_the_mot_and_sto(both, opensim):
    """opensim.TimeSeriesTable and opensim.Storage read both files of both legs: the same
    labels, times and values as the file's text, inDegrees as written."""
    for side in ("right", "left"):
        for name, degrees in (("angles.mot", True), ("moments.sto", False)):
            path = both / side / name
            _, cols, vals = read_storage_text(path)
            table = opensim.TimeSeriesTable(str(path))
            assert list(table.getColumnLabels()) == cols[1:]
            assert np.array_equal(np.array(table.getIndependentColumn()), vals[:, 0])
            assert np.array_equal(table.getMatrix().to_numpy(), vals[:, 1:])
            assert table.getTableMetaDataAsString("inDegrees") == ("yes" if degrees else "no")
            storage = opensim.Storage(str(path))
            assert storage.getSize() == len(vals) and storage.isInDegrees() == degrees
            for k, col in enumerate(cols[1:]):
                arr = opensim.ArrayDouble()
                storage.getDataColumn(col, arr)
                assert np.array_equal([arr.get(i) for i in range(arr.getSize())], vals[:, k + 1]), (path, col)


def test_one_leg_over_255_points_and_the_files_units(tmp_path):
    """One leg of NP1001a16 (239 points: the 22 new ones straddle POINT:LABELS and LABELS2) in a
    copy whose POINT:MOMENT_UNITS says Nm: the moments are written in N·m/kg, the rest as
    results.csv; every new point keeps its description (ezc3d alone would blank the first 255);
    the file's own unit parameter is kept. A file without unit parameters gets Nexus's (deg, Nmm,
    W, N): rehazenter's right leg."""
    copy = tmp_path / "np16.c3d"
    c = ezc3d.c3d(str(CHIBA16))
    c["parameters"]["POINT"]["MOMENT_UNITS"]["value"] = ["Nm"]
    c.write(str(copy))
    out = tmp_path / "out"
    assert main(["process", "--no-rrd", str(copy), "--markers", "chiba_msfoot", "--side", "right", "--out", str(out),
                 "--no-recording", "--no-report", "--export", "c3d"]) == 0
    assert not (out / "angles.mot").exists()
    path = out / "np16_legfoot.c3d"
    counts = check_c3d_against_csv(path, {"right": out})
    assert counts["points"] == 22
    point = ezc3d.c3d(str(path))["parameters"]["POINT"]
    assert point["MOMENT_UNITS"]["value"] == ["Nm"]
    labels, descriptions = _labels(point), _descriptions(point)
    assert len(point["LABELS"]["value"]) == 255 and len(labels) == 239 + 22
    assert all(d.startswith("legfoot_ros ") for d in descriptions[239:]), descriptions[239:]
    assert "mtp angles, deg: x mtp_flexion angle; y, z 0" in descriptions[labels.index("RMTPAngles")]

    reha = tmp_path / "reha"
    assert main(["process", "--no-rrd", str(REHA / "2014001_C1_01.c3d"), "--static", str(REHA / "2014001_ST.c3d"), "--markers",
                 "rehazenter_2014001", "--side", "right", "--mass", "67", "--height", "1.655", "--out", str(reha),
                 "--no-recording", "--no-report", "--export", "c3d"]) == 0
    path = reha / "2014001_C1_01_legfoot.c3d"
    assert check_c3d_against_csv(path, {"right": reha})["points"] == 22
    point = ezc3d.c3d(str(path))["parameters"]["POINT"]
    assert [point[k]["value"][0] for k in ("ANGLE_UNITS", "MOMENT_UNITS", "POWER_UNITS", "FORCE_UNITS")] == \
        ["deg", "Nmm", "W", "N"]
    assert point["TYPE_GROUPS"]["value"] == ["ANGLES", "ANGLE", "POWERS", "POWER", "FORCES", "FORCE", "MOMENTS",
                                             "MOMENT"]


def test_export_refusals(tmp_path, capsys):
    """--export c3d of a .trc trial is refused naming the option and the file (the opensim export
    of it works); an unknown format is a usage error listing the formats; exporting into a file
    that already has the points (an exported file) is refused naming the labels."""
    common = ["--markers", "opensim_gait2354", "--static", str(OSIM / "subject01_static.trc"), "--mass", "72.6",
              "--height", "1.8", "--side", "right", "--no-recording", "--no-report"]
    trc = OSIM / "subject01_walk1.trc"
    assert main(["process", "--no-rrd", str(trc), *common, "--out", str(tmp_path / "a"), "--export", "c3d,opensim"]) == 1
    err = capsys.readouterr().err
    assert "--export c3d: needs a C3D trial" in err and "subject01_walk1.trc" in err and "Traceback" not in err
    assert main(["process", "--no-rrd", str(trc), *common, "--out", str(tmp_path / "b"), "--export", "opensim"]) == 0
    table = _csv(tmp_path / "b" / "results.csv")
    _, cols, vals = read_storage_text(tmp_path / "b" / "moments.sto")
    assert check_storage_against_csv(cols, vals, table, "right", "moments") > 100

    assert main(["process", "--no-rrd", str(CHIBA03), "--markers", "chiba_msfoot", "--out", "x", "--export", "c3d,vicon"]) == 2
    err = capsys.readouterr().err
    assert "--export" in err and "c3d, opensim" in err and "'c3d,vicon'" in err

    out = tmp_path / "c"
    args = ["--markers", "chiba_msfoot", "--side", "left", "--no-recording", "--no-report", "--export", "c3d"]
    assert main(["process", "--no-rrd", str(CHIBA03), *args, "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["process", "--no-rrd", str(out / "walkNorm_NP1023a03_legfoot.c3d"), *args, "--out", str(tmp_path / "d")]) == 1
    err = capsys.readouterr().err
    assert "already has points LLegAngles, LLegMoment" in err and "Traceback" not in err
    assert not (tmp_path / "d" / "walkNorm_NP1023a03_legfoot_legfoot.c3d").exists()


@pytest.mark.parametrize("change, flagged", [
    (lambda v: v, 0),                        # the values themselves
    (lambda v: v * (1 + 2e-5), 1),           # off in the 5th significant digit
    (lambda v: -v, 1),                       # a sign flipped
    (lambda v: np.nan, 1),                   # missing where the csv has a value
])
def test_the_comparison_can_fail(change, flagged):
    """``mismatches`` flags a value off in the 5th digit, a flipped sign and a NaN where the csv
    has a number, and a number where the csv cell is empty; it passes exact values."""
    cells = ["1234.56", "-0.00123457", "", "0"]
    exported = np.array([1234.56, -0.00123457, np.nan, 0.0])
    exported[1] = change(exported[1])
    bad = mismatches(exported, [cells], 1.0, float32=True)
    assert bad.tolist() == [False, bool(flagged), False, False]
    exported[2] = 0.5
    assert mismatches(exported, [cells], 1.0, float32=True)[2]
