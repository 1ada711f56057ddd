"""The same trial gives the same answer by every path: ``legfoot process`` (the leg processor
over the whole trial, zero-phase stage) against ``legfoot replay`` (the same processor frame by
frame in the dynamics node, fixed-lag stage), with the defaults of both (no subject file: both
calibrate the same way), through the node processes on two shared trials (the same processor on
every shared trial, in one process: test_core_leg)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from legfoot_ros.core.conventions import DOF_NAMES
from support import DATA, ros_domain

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[1]
CHIBA = DATA / "chiba_msfoot"
OSIM = DATA / "opensim_gait2354"
TRIALS = [  # the per-frame path on every shared trial is test_core_leg's (in one process); here the
    # whole graph with its defaults, on the two trials whose inputs differ most from the others
    pytest.param(CHIBA / "walkNorm_NP1001a16.c3d", "left", "chiba_msfoot", [], id="chiba-a16"),  # a child's left leg
    pytest.param(OSIM / "subject01_walk1.trc", "right", "opensim_gait2354",  # a TRC and a static trial
                 ["--static", str(OSIM / "subject01_static.trc"), "--mass", "72.6", "--height", "1.80"], id="opensim"),
]
LONG_LAG = 90
"""Frames (0.6 s at 150 Hz): longer than a plate stance, so the stream's smoother has seen each
load segment end before it estimates the frames in it."""


@pytest.fixture(autouse=True)
def _local_ros(monkeypatch):
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(ros_domain()))


def _legfoot(*args: str) -> None:
    from legfoot_ros.cli import main
    assert main(list(args)) == 0


def _replay_moments(recording: Path, rate_hz: float, n: int) -> np.ndarray:
    """Joint moments (n, 7) by frame index from the recording's joint states (NaN: none), in
    results.csv's (Winter's) sign: the joint state's effort is in the sense of its position, -moment."""
    from legfoot_ros.recordings.recording import read_recording
    js = read_recording(recording, topics=["/legfoot/joint_states"])["/legfoot/joint_states"]
    st = np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for _, m in js], dtype=np.int64)
    k = np.round((st - st.min()) * 1e-9 * rate_hz).astype(int)
    out = np.full((n, 7), np.nan)
    out[k] = np.array([-np.asarray(m.effort, dtype=float) for _, m in js])
    return out


@pytest.mark.skipif(not DATA.is_dir(), reason=f"shared data not found: {DATA}")
@pytest.mark.parametrize("trial,side,markers,subject", TRIALS)
def test_replay_with_a_long_lag_gives_the_moments_of_process(tmp_path, trial, side, markers, subject):
    """Every DOF's moment of the replay within 1 % RMS of its peak in ``process``, over the frames
    both give kinetics, and the same frames carry kinetics (the counts within 5 %); both paths
    read every plate of the file and calibrate alike (from the trial itself, or from the same
    static trial)."""
    name = trial.name
    _legfoot("process", str(trial), "--markers", markers, "--side", side, *subject, "--out", str(tmp_path / "p"),
             "--no-recording", "--no-report")
    rows = list(csv.DictReader(open(tmp_path / "p" / "results.csv")))
    offline = np.array([[float(r[f"{d}_moment_nm"] or "nan") for d in DOF_NAMES] for r in rows])
    rate = json.loads((tmp_path / "p" / "summary.json").read_text())["rate_hz"]
    _legfoot("replay", str(trial), "--markers", markers, "--side", side, *subject, "--out", str(tmp_path / "r"),
             "--filter", "fixed_lag", "--lag", str(LONG_LAG), "--rate", "3", "--no-rrd", "--late-ms", "60000")
    ours = _replay_moments(tmp_path / "r" / "recording", rate, len(offline))
    doc = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert doc["frames_missing"]["frames"] == 0
    k_off = np.isfinite(offline).all(axis=1)
    k_ours = np.isfinite(ours).all(axis=1)
    assert k_off.sum() > 100
    assert abs(int(k_ours.sum()) - int(k_off.sum())) <= 0.05 * k_off.sum(), (k_ours.sum(), k_off.sum())
    # the issue asks for 5 %; measured: the same frames (a plate outline missing in the stream, as once
    # on rehazenter, made 11 of 297 frames differ: both feet on a plate not seen as shared)
    assert (k_ours ^ k_off).sum() <= 0.01 * k_off.sum(), np.flatnonzero(k_ours ^ k_off)
    both = k_ours & k_off
    rel = np.sqrt(np.mean((ours[both] - offline[both]) ** 2, axis=0)) / np.max(np.abs(offline[both]), axis=0)
    print(f"{name} {side}: kinetics frames process {int(k_off.sum())}, replay {int(k_ours.sum())}, differing "
          f"{int((k_ours ^ k_off).sum())}; RMS/peak % " + " ".join(f"{d} {100 * r:.3f}" for d, r in zip(DOF_NAMES, rel)))
    assert np.all(rel <= 0.01), dict(zip(DOF_NAMES, rel.round(4)))
