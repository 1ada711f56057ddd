"""``legfoot process`` writes DIR/legfoot.rrd: read back with rerun's own reader
(``rerun.chunk.RrdReader``) and compared with the results.csv and summary.json of the same run."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from legfoot_ros.outputs.rerun_log import GAIT_TIMELINE, GRF_ARROW_M_PER_N, REACTION_ARROW_M_PER_N, TIMELINE
from legfoot_ros.cli import main
from legfoot_ros.core.conventions import REACTION_JOINTS
from legfoot_ros.wire import SEGMENT_BODIES
from support import DATA

CHIBA03 = DATA / "chiba_msfoot" / "walkNorm_NP1023a03.c3d"

pytestmark = pytest.mark.skipif(not CHIBA03.is_file(), reason=f"shared trial {CHIBA03} not present")

KINDS = ("angle_deg", "moment_nm", "power_w")
JOINTS = (*REACTION_JOINTS, "knee")


def _csv(path: Path) -> dict[str, np.ndarray]:
    """results.csv as float columns (NaN for empty cells; text columns left out)."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    out = {}
    for name in rows[0]:
        try:
            out[name] = np.array([float(r[name]) if r[name] else np.nan for r in rows])
        except ValueError:
            continue
    return out


def _rows(path: Path) -> tuple[dict[str, dict[str, list]], dict[str, dict[str, list]], set[str]]:
    """(temporal, static, blueprint application ids) of an .rrd: per entity the rows of all its
    temporal chunks (sorted by their timeline, values as Python lists; time columns in s of the
    duration) and its static columns."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    (recording,) = reader.recordings()
    apps = {b.application_id for b in reader.blueprints()}
    temporal: dict[str, dict[str, list]] = {}
    static: dict[str, dict[str, list]] = {}
    for chunk in reader.stream(store=recording):
        rb = chunk.to_record_batch()
        cols = {}
        for name in rb.schema.names:
            if name.startswith("rerun."):
                continue
            col = rb.column(name)
            if pa.types.is_duration(col.type):
                cols[name] = (col.cast(pa.int64()).to_numpy() / 1e9).tolist()
            else:
                cols[name] = col.to_pylist()
        target = static if chunk.is_static else temporal
        entry = target.setdefault(chunk.entity_path, {})
        n_before = len(next(iter(entry.values()))) if entry else 0
        for name in set(entry) | set(cols):  # rows of chunks without a column get None there
            entry.setdefault(name, [None] * n_before).extend(cols.get(name, [None] * rb.num_rows))
    for entry in temporal.values():
        key = TIMELINE if TIMELINE in entry else GAIT_TIMELINE
        order = np.argsort(entry[key], kind="stable")
        for name in entry:
            entry[name] = [entry[name][i] for i in order]
    return temporal, static, apps


@pytest.fixture(scope="module")
def right(tmp_path_factory):
    """One run of ``legfoot process --side right`` (no MCAP, no report): the .rrd rows, the
    results.csv columns and summary.json."""
    out = tmp_path_factory.mktemp("rrd") / "right"
    assert main(["process", str(CHIBA03), "--markers", "chiba_msfoot", "--side", "right", "--out", str(out),
                 "--no-recording", "--no-report"]) == 0
    rrd = out / "legfoot.rrd"
    temporal, static, apps = _rows(rrd)
    return {"rrd": rrd, "rows": temporal, "static": static, "apps": apps, "csv": _csv(out / "results.csv"),
            "summary": json.loads((out / "summary.json").read_text())}


def test_rrd_is_a_complete_rerun_recording_with_the_expected_entities(right):
    """The file has rerun's footer and holds one recording and its blueprint (application
    'legfoot_process'); its temporal entities are exactly the markers, the six segments, the
    foot's GRF arrow, the five reaction arrows, the angle/moment/power series of the measured
    DOFs and the vertical GRF, each of these series once more per stride of summary.json."""
    import rerun_bindings

    assert rerun_bindings.check_for_rrd_footer(str(right["rrd"]))
    assert right["apps"] == {"legfoot_process"}
    doc = right["summary"]
    dofs = doc["measured"]["joint_angles"]
    series = {f"/joints/{k}/{d}" for k in KINDS for d in dofs} | {"/plates/fz_n/right_foot"}
    strides = len(doc["strides"])
    assert strides == 2
    expected = ({"/lab/markers", "/lab/grf/right_foot"} | {f"/lab/segments/{b}" for b in SEGMENT_BODIES}
                | {f"/lab/reactions/{j}" for j in JOINTS} | series
                | {f"{s}/stride{k}" for s in series for k in range(1, strides + 1)})
    assert set(right["rows"]) == expected
    assert right["static"]["/lab"]["ViewCoordinates:xyz"]  # Z up


def test_every_frame_is_on_the_capture_timeline_at_results_csv_time(right):
    """The markers, the GRF and reaction arrows and every capture series have one row per frame
    of results.csv (552), at its time_s; the markers are both legs' (right/ and left/ labels);
    the angle series equal results.csv's angles and the moment series are empty (a gap) exactly
    where results.csv has no moment."""
    rows, table = right["rows"], right["csv"]
    n = len(table["time_s"])
    assert n == 552
    for entity in ("/lab/markers", "/lab/grf/right_foot", *(f"/lab/reactions/{j}" for j in JOINTS),
                   "/joints/angle_deg/talocrural_flexion", "/joints/moment_nm/talocrural_flexion"):
        assert len(rows[entity][TIMELINE]) == n, entity
        np.testing.assert_allclose(rows[entity][TIMELINE], table["time_s"], atol=1e-6)
    labels = {lab for frame in rows["/lab/markers"]["Points3D:labels"] for lab in frame}
    assert {"right/M9", "left/M9", "right/M1"} <= labels
    angle = [v[0] for v in rows["/joints/angle_deg/talocrural_flexion"]["Scalars:scalars"]]
    np.testing.assert_allclose(angle, table["talocrural_flexion_angle_deg"], rtol=1e-5, atol=1e-4)
    moment = rows["/joints/moment_nm/talocrural_flexion"]["Scalars:scalars"]
    has = np.array([len(v) == 1 for v in moment])
    np.testing.assert_array_equal(has, np.isfinite(table["talocrural_flexion_moment_nm"]))
    np.testing.assert_allclose([v[0] for v in moment if v], table["talocrural_flexion_moment_nm"][has],
                               rtol=1e-5, atol=1e-4)


def test_reaction_and_grf_arrows_equal_results_csv_forces(right):
    """At frames across the stance (and at every frame with kinetics) each joint's arrow is
    results.csv's reaction force of that joint (N, lab axes) at 1 mm per N; frames without
    kinetics have no arrow. The arrows start at the joint centres: the MTP, midtarsal and
    talocrural ones at the origins of the toes, midfoot_a and leg_a segments (P2, P4, P8). The
    GRF arrow is results.csv's grf at its cop, at the frames where results.csv has both (contact
    with a measured load)."""
    rows, table = right["rows"], right["csv"]
    valid = table["kinetics"] == 1
    loaded = np.isfinite(table["cop_x_m"]) & np.isfinite(table["grf_z_n"])  # contact with a measured load
    stance = np.flatnonzero(valid & loaded)
    picked = stance[[0, len(stance) // 4, len(stance) // 2, -1]]
    for joint in JOINTS:
        vectors = rows[f"/lab/reactions/{joint}"]["Arrows3D:vectors"]
        csv_force = np.stack([table[f"{joint}_force_{a}_n"] for a in "xyz"], axis=1)
        assert [len(v) for v in vectors] == valid.astype(int).tolist(), joint
        got = np.array([vectors[k][0] for k in np.flatnonzero(valid)]) / REACTION_ARROW_M_PER_N
        np.testing.assert_allclose(got, csv_force[valid], rtol=1e-5, atol=2e-3, err_msg=joint)
        for k in picked:
            np.testing.assert_allclose(np.array(vectors[k][0]) / REACTION_ARROW_M_PER_N, csv_force[k],
                                       rtol=1e-5, atol=2e-3)
            assert np.linalg.norm(csv_force[k]) > 1.0
    seg = {b: rows[f"/lab/segments/{b}"] for b in ("toes", "midfoot_a", "leg_a")}
    for joint, body in (("mtp", "toes"), ("midtarsal", "midfoot_a"), ("talocrural", "leg_a")):
        t_seg = np.array(seg[body][TIMELINE])
        translation = seg[body]["Transform3D:translation"]
        by_time = {round(t, 6): tr for t, tr in zip(t_seg, translation) if tr}
        origins = rows[f"/lab/reactions/{joint}"]["Arrows3D:origins"]
        for k in picked:
            np.testing.assert_allclose(origins[k][0], by_time[round(table["time_s"][k], 6)][0], atol=1e-6)
    grf = rows["/lab/grf/right_foot"]
    assert [len(v) for v in grf["Arrows3D:vectors"]] == loaded.astype(int).tolist()
    for k in picked:
        np.testing.assert_allclose(np.array(grf["Arrows3D:vectors"][k][0]) / GRF_ARROW_M_PER_N,
                                   [table[f"grf_{a}_n"][k] for a in "xyz"], rtol=1e-5, atol=2e-3)
        np.testing.assert_allclose(grf["Arrows3D:origins"][k][0], [table[f"cop_{a}_m"][k] for a in "xyz"],
                                   atol=2e-6)


def test_segments_are_drawn_only_where_the_frame_has_kinetics(right):
    """Each segment has a pose (translation, quaternion, 6 cm axes) at every frame with
    kinetics and a Clear at the first frame of every run without: the solved configuration
    exists only there."""
    table = right["csv"]
    valid = table["kinetics"] == 1
    starts = ~valid & np.concatenate([[True], valid[:-1]])
    for body in SEGMENT_BODIES:
        seg = right["rows"][f"/lab/segments/{body}"]
        t = np.array(seg[TIMELINE])
        posed = np.array([tr is not None for tr in seg["Transform3D:translation"]])
        cleared = np.array([c is not None for c in seg["Clear:is_recursive"]])
        np.testing.assert_allclose(t[posed], table["time_s"][valid], atol=1e-6)
        np.testing.assert_allclose(t[cleared], table["time_s"][starts], atol=1e-6)
        quats = np.array([q[0] for q in seg["Transform3D:quaternion"] if q is not None])
        np.testing.assert_allclose(np.linalg.norm(quats, axis=1), 1.0, atol=1e-5)


def test_gait_cycle_timeline_equals_results_csv_gait_phase(right):
    """Every series is also on the gait_phase_pct timeline, one entity per stride: stride k's
    rows are the frames results.csv puts in that stride (its summary.json start..end; a frame on
    a shared boundary in the later stride), at
    results.csv's gait_phase_pct, with the same values as the capture series; the strides
    together cover every frame with a gait phase."""
    rows, table, doc = right["rows"], right["csv"], right["summary"]
    t, phase = table["time_s"], table["gait_phase_pct"]
    covered = 0
    spans = [(t >= s["start_s"]) & (t <= s["end_s"]) for s in doc["strides"]]
    for k, span in enumerate(spans, start=1):
        inside = span & ~np.any(spans[k:], axis=0) if k < len(spans) else span  # a shared frame: the later
        covered += int(inside.sum())
        for entity, column in (("/joints/angle_deg/talocrural_flexion", "talocrural_flexion_angle_deg"),
                               ("/joints/power_w/talocrural_flexion", "talocrural_flexion_power_w"),
                               ("/plates/fz_n/right_foot", "grf_z_n")):
            cyc = rows[f"{entity}/stride{k}"]
            assert TIMELINE not in cyc
            np.testing.assert_allclose(cyc[GAIT_TIMELINE], phase[inside], rtol=1e-5, atol=1e-4)
            values = np.array([v[0] if v else np.nan for v in cyc["Scalars:scalars"]])
            np.testing.assert_allclose(values, table[column][inside], rtol=1e-5, atol=1e-4, equal_nan=True)
    assert covered == int(np.isfinite(phase).sum()) > 250


def test_both_legs_give_one_rrd_per_leg_dir_and_no_rrd_writes_none(tmp_path, capsys):
    """Without --side (both legs), DIR/right/legfoot.rrd and DIR/left/legfoot.rrd are each that
    leg's recording (its foot's GRF, its recording name), none in DIR itself; --no-rrd writes
    no .rrd."""
    out = tmp_path / "both"
    assert main(["process", str(CHIBA03), "--markers", "chiba_msfoot", "--out", str(out), "--no-recording",
                 "--no-report"]) == 0
    assert "legfoot.rrd" in capsys.readouterr().out
    assert not (out / "legfoot.rrd").exists()
    for side in ("right", "left"):
        rows, static, _ = _rows(out / side / "legfoot.rrd")
        assert {e for e in rows if e.startswith("/lab/grf/")} == {f"/lab/grf/{side}_foot"}
        assert [f"{CHIBA03.name} ({side} leg)"] in static["/__properties"]["RecordingInfo:name"]
    none = tmp_path / "none"
    assert main(["process", str(CHIBA03), "--markers", "chiba_msfoot", "--side", "left", "--out", str(none),
                 "--no-recording", "--no-report", "--no-rrd"]) == 0
    assert (none / "results.csv").is_file() and not list(none.rglob("*.rrd"))


def test_columns_refuse_arrays_of_the_wrong_shape(tmp_path):
    """A ``*_columns`` call whose arrays do not match the frames raises RerunLogError naming
    the expected shape."""
    from legfoot_ros.outputs.rerun_log import RerunLog, RerunLogError

    log = RerunLog(tmp_path / "x.rrd")
    try:
        with pytest.raises(RerunLogError, match=r"expected shape \(3, 3\)"):
            log.reaction_columns("mtp", np.arange(3.0), np.zeros((4, 3)), np.zeros((3, 3)))
        with pytest.raises(RerunLogError, match=r"expected shape \(3, 2, 3\)"):
            log.markers_columns(np.arange(3.0), ["a", "b"], np.zeros((3, 3, 3)))
    finally:
        log.close()


def test_a_rerun_file_that_cannot_be_written_fails_the_run_and_names_it(tmp_path, capsys):
    """The .rrd is written by a forked child process (rerun's import on another core); when it
    fails (here DIR/legfoot.rrd is a directory) the run still writes the other outputs, then
    exits 1 with the file and the child's error, never 0."""
    out = tmp_path / "out"
    (out / "legfoot.rrd").mkdir(parents=True)
    rc = main(["process", str(CHIBA03), "--markers", "chiba_msfoot", "--side", "right", "--out", str(out),
               "--no-recording", "--no-report"])
    err = capsys.readouterr().err
    assert rc == 1
    assert f"{out / 'legfoot.rrd'}:" in err and "IsADirectoryError" in err
    assert (out / "results.csv").is_file()
