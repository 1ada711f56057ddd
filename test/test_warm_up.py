"""The nodes' warm-ups and streams on the kernels built ahead of time: after ``warm_up.leg_stream``
(the dynamics node's, per filter stage) and ``warm_up.filter_stream`` (the filter node's), a
stream of the synthetic walk through the same per-frame calls runs with numba never imported, so
no live frame waits for a kernel to be loaded or compiled (the JIT fallback's cost: milliseconds a
load, seconds a compile). The cases run in fresh interpreters, as a node does."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from support import DATA

ROOT = Path(__file__).resolve().parents[1]

LEG = """
import json, sys
import numpy as np
from legfoot_ros.core.kernels import compiled
from legfoot_ros.core import warm_up
from legfoot_ros.outputs.process_outputs import read_subject
from legfoot_ros.core.forceplates import resample_plate
from legfoot_ros.core.leg import LegProcessor
from legfoot_ros.core.protocol import PROTOCOL_MARKERS
from legfoot_ros.files.synth import synthetic_trial

subject = sys.argv[1]
calibration = read_subject(__import__("pathlib").Path(subject))[0]
trial = synthetic_trial(cycles=3)
t = trial.markers.time_s
plates = np.stack([np.column_stack([a.force_n, a.cop_m, a.free_moment_nm])
                   for a in (resample_plate(p, t) for p in trial.plates)], axis=1)
def leg(prefix):
    cols = [trial.markers.labels.index(prefix + m) if prefix + m in trial.markers.labels else -1
            for m in PROTOCOL_MARKERS]
    out = np.full((len(t), 13, 3), np.nan)
    for j, c in enumerate(cols):
        if c >= 0:
            out[:, j] = trial.markers.positions_m[:, c]
    return out
own, other = leg("R_"), leg("L_")
docs = {}
for stage in sys.argv[2:]:
    done = warm_up.leg_stream(calibration, stage=stage, lag_frames=10, n_plates=2)
    # the dynamics node's per-frame calls: the processor (plate outlines from the labels) and the quaternions
    proc = LegProcessor(calibration, rate_hz=100.0, stage=stage, lag_frames=10, n_plates=2,
                        plate_outlines=[p.corners_m for p in trial.plates])
    solved = 0
    for k in range(len(t)):
        # the controller estimate pushes a batch's older frames unsolved (dynamics node _control)
        for out in proc.push_all(float(t[k]), own[k], other[k], plates[k], solve=stage != "controller" or k % 3 == 0):
            if out.result is not None:
                solved += 1
                proc.model.frame_quaternions(out.result.q)
    proc.flush()
    docs[stage] = {"warm_up_solved": done.solved, "stream_solved": solved, "mode": compiled.mode(),
                   "jit": sorted(m for m in ("numba", "llvmlite") if m in sys.modules)}
print(json.dumps(docs))
"""

FILTER = """
import json, sys
import numpy as np
from legfoot_ros.core.kernels import compiled
from legfoot_ros.core import warm_up
from legfoot_ros.core.filters import CausalButterworth, FixedLagSmoother
from legfoot_ros.core.leg import plate_filter_input
from legfoot_ros.core.screen import FrameScreen
from legfoot_ros.files.synth import synthetic_trial

trial = synthetic_trial(cycles=3)
markers = np.full((len(trial.markers.time_s), 26, 3), np.nan)  # both legs' 13 (M10, M11 not in a walk)
markers[:, :22] = trial.markers.positions_m
warm_up.filter_stream(10, 2)
screen = FrameScreen()
for mode in ("causal", "fixed_lag"):  # the filter node's frames (nodes/filter.py _filter)
    mf = CausalButterworth(78, 100.0, 6.0) if mode == "causal" else FixedLagSmoother(78, 100.0, 6.0, 10)
    ff = CausalButterworth(18, 100.0, 16.0) if mode == "causal" else FixedLagSmoother(18, 100.0, 16.0, 10)
    for k in range(len(markers)):
        raw = np.zeros((2, 9))
        raw[0, 2] = 10.0 * k
        screen.markers(markers[k])
        screen.plates(raw, 20.0)
        mf.step(markers[k].reshape(-1))
        ff.step(plate_filter_input(raw, 20.0))
    if mode == "fixed_lag":
        mf.tail(), ff.tail()
print(json.dumps({"mode": compiled.mode(), "jit": sorted(m for m in ("numba", "llvmlite") if m in sys.modules)}))
"""


@pytest.fixture(scope="module")
def subject(tmp_path_factory) -> Path:
    from legfoot_ros.cli import main

    path = tmp_path_factory.mktemp("warm_up") / "subject.yaml"
    assert main(["calibrate", str(ROOT / "bags" / "synthetic_static.tsv"), "--markers", "legfoot_synthetic",
                 "--side", "right", "--out", str(path)]) == 0
    return path


def _start(code: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", code, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def _result(proc: subprocess.Popen) -> dict:
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err[-3000:]
    return json.loads(out.strip().splitlines()[-1])


def test_the_warm_ups_reach_every_kernel_of_a_stream(subject):
    """The dynamics warm-up per stage, fixed_lag, causal and none (the node's modes fixed_lag,
    causal, prefiltered) and controller (its controller estimate's): it solves frames (its stage
    settled: the inverse dynamics ran), and the walk after it (both plates stepped on, outlines given, 150-odd frames solved; the controller's
    older frames pushed unsolved, as the node does) on the built kernels, numba never imported.
    The filter node's: both filters over the walk's markers and a loading plate, screened, likewise.
    (The dynamics node's stages one after the other in one interpreter, the filter node's in
    another, side by side: on the built kernels nothing is loaded late whatever ran before.)"""
    stages = ("fixed_lag", "causal", "none", "controller")
    leg_proc, filter_proc = _start(LEG, str(subject), *stages), _start(FILTER)
    docs = {**_result(leg_proc), "filter": _result(filter_proc)}
    for stage in stages:
        solved = 40 if stage == "controller" else 100  # the controller here solves one frame in three
        assert docs[stage]["warm_up_solved"] > 0 and docs[stage]["stream_solved"] > solved, (stage, docs[stage])
    assert {name: (doc["mode"], doc["jit"]) for name, doc in docs.items()} == {name: ("aot", []) for name in docs}


@pytest.mark.skipif(not (DATA / "chiba_msfoot").is_dir(), reason="needs ../shared/data")
@pytest.mark.parametrize("side", ["right", "left"])
def test_the_dynamics_warm_up_solves_for_the_subject_it_is_given(side):
    """The warm-up stands the node's own subject in its calibration pose, so its frames pass the
    rigid-segment and plausibility checks and are solved for any subject: here each leg of a
    real 57 kg adult calibrated from the walk itself (no static trial), in every stage, with 0,
    2 and 4 plates."""
    from legfoot_ros.core import warm_up
    from legfoot_ros.files.marker_maps import load_marker_map
    from legfoot_ros.files.trials import read_trial
    from legfoot_ros.core.pipeline import leg_calibration

    trial = read_trial(DATA / "chiba_msfoot" / "walkNorm_NP1023a03.c3d")
    cal = leg_calibration(trial, load_marker_map("chiba_msfoot"), side, mass_kg=trial.subject["mass_kg"],
                          height_m=trial.subject["height_m"])
    for stage in ("fixed_lag", "causal", "none", "controller"):
        for plates in (0, 2, 4):
            assert warm_up.leg_stream(cal, stage=stage, lag_frames=10, n_plates=plates).solved > 0, (stage, plates)
