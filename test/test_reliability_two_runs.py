"""Two `legfoot replay` runs started at the same moment on one ROS domain (issue #23 point 4): one
runs, the other is refused at once (exit 2, one line naming the first run's pid, its --out and
the domain) before any node of it starts. Today both fail, one after 65 s of "nodes not ready"
without naming the other, or the second's nodes join the first's graph."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from support import ros_domain

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[1]
BAGS = ROOT / "bags"
REFUSED_WITHIN_S = 8.0
"""A refusal comes before the run reads its input: the interpreter's start and the imports only."""


def test_two_replays_started_together_one_runs_the_other_is_refused(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
           "ROS_DOMAIN_ID": str(ros_domain()), "LEGFOOT_CLAIM_DIR": str(tmp_path / "claims")}
    outs = [tmp_path / "a", tmp_path / "b"]
    t0 = time.monotonic()
    procs = [subprocess.Popen([sys.executable, "-m", "legfoot_ros.cli", "replay", str(BAGS / "synthetic_walk"),
                               "--markers", "legfoot_synthetic", "--static", str(BAGS / "synthetic_static.tsv"),
                               "--out", str(out), "--rate", "4", "--no-rrd", "--late-ms", "60000"],
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
             for out in outs]
    ended: dict[int, float] = {}
    try:
        while len(ended) < 2 and time.monotonic() - t0 < 150:
            for i, p in enumerate(procs):
                if i not in ended and p.poll() is not None:
                    ended[i] = time.monotonic() - t0
            time.sleep(0.05)
        results = [p.communicate(timeout=10) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    codes = [p.returncode for p in procs]
    assert sorted(codes) == [0, 2], (codes, [r[1] for r in results])
    loser = codes.index(2)
    winner = 1 - loser
    assert ended[loser] < REFUSED_WITHIN_S, ended
    line, = results[loser][1].strip().splitlines()
    assert line.startswith("legfoot replay: refused: ") and f"ROS domain {env['ROS_DOMAIN_ID']}" in line
    assert f"pid {procs[winner].pid} " in line and f"--out {outs[winner]}" in line
    assert not (outs[loser] / "logs").exists()  # refused before anything of the run was made
    doc = json.loads((outs[winner] / "summary.json").read_text())
    assert doc["losses"] == {} and doc["restarts"] == [], doc["losses"]
    assert doc["frames_missing"]["frames"] == 0
