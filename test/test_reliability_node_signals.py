"""A stop signal at any moment of a node's life leaves no traceback in its log (issue #23 point 7):
node processes started as the launcher starts them (``runner._start``), each signalled on its own
schedule: while the interpreter starts and imports, while the node is built, mid-run, and a second
signal while it finishes (its summary, ``destroy_node``; a killed launcher's parent-death signal
comes after its SIGINT). Each ends by itself (exit 0), its log without 'Traceback'. And the QTM
emulator: two Ctrl-C in a row end it cleanly (exit 0, no traceback)."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from legfoot_ros import wire
from support import local_ros_env

ROOT = Path(__file__).resolve().parents[1]
BAGS = ROOT / "bags"
END_S = 40.0
"""How long a signalled node may take to end (it finishes its start-up's step first)."""


def _nodes(tmp_path: Path) -> dict[str, tuple[str, dict]]:
    """The kinds of main a node has: ``run_node`` (filter), the recorder's, the marker source's."""
    return {"filter": ("filter", {"plates": 2, "summary_path": str(tmp_path / "{name}_summary.json")}),
            "recorder": ("recorder", {"out": str(tmp_path / "{name}")}),
            "source": ("marker_source", {"input": str(BAGS / "synthetic_walk.tsv"), "markers": "legfoot_synthetic",
                                         "wait_for_subscribers": 5})}


# (name, node kind, when: "start" s after the process started | "up" s after it said ready on its log)
SCHEDULES = [
    ("filter-at-exec", "filter", [("start", 0.0)]),
    ("filter-importing", "filter", [("start", 0.4)]),
    ("filter-importing-twice", "filter", [("start", 0.8), ("start", 0.81)]),
    ("filter-building-twice", "filter", [("start", 1.6), ("start", 1.605)]),
    ("filter-mid-run-then-finishing", "filter", [("up", 0.2), ("up", 0.21)]),
    ("recorder-importing", "recorder", [("start", 0.5)]),
    ("recorder-mid-run-then-finishing", "recorder", [("up", 0.2), ("up", 0.203)]),
    ("source-importing-twice", "source", [("start", 0.6), ("start", 0.62)]),
]


@pytest.mark.graph
def test_a_signal_at_any_moment_leaves_no_traceback(tmp_path):
    """Every schedule of ``SCHEDULES`` at once (one process each): each process ends with exit 0
    within ``END_S`` and its log has no 'Traceback' and no 'KeyboardInterrupt'."""
    from legfoot_ros.run.runner import _start

    env = local_ros_env()
    kinds = _nodes(tmp_path)
    procs = {}
    for name, kind, _ in SCHEDULES:
        module, params = kinds[kind]
        params = {k: v.format(name=name) if isinstance(v, str) else v for k, v in params.items()}
        procs[name] = (_start(module, params, env, tmp_path / f"{name}.log", namespace=wire.NAMESPACE), time.monotonic())
    pending = {name: sorted(when) for name, _, when in SCHEDULES}
    up_at: dict[str, float] = {}
    end = time.monotonic() + END_S
    while pending and time.monotonic() < end:
        now = time.monotonic()
        for name, when in list(pending.items()):
            proc, t0 = procs[name]
            if name not in up_at and "ready on" in (tmp_path / f"{name}.log").read_text(errors="replace"):
                up_at[name] = now
            while when:
                kind, after = when[0]
                base = t0 if kind == "start" else up_at.get(name)
                if base is None or now < base + after:
                    break
                when.pop(0)
                if proc.poll() is None:
                    proc.send_signal(signal.SIGINT)
            if not when:
                del pending[name]
        time.sleep(0.001)
    try:
        for name, (proc, _) in procs.items():
            if name in pending:  # not up in time: nothing more to wait for
                proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=max(5.0, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                pytest.fail(f"{name}: did not end after its signal")
        logs = {name: (tmp_path / f"{name}.log").read_text(errors="replace") for name in procs}
        traced = sorted(name for name, log in logs.items() if "Traceback" in log or "KeyboardInterrupt" in log)
        assert not traced, "\n\n".join(f"{name}:\n{logs[name]}" for name in traced)
        assert not pending, f"never signalled (not up in {END_S:g} s): {sorted(pending)}"
        for name, (proc, _) in procs.items():
            assert proc.returncode == 0, f"{name}: exit {proc.returncode}\n{logs[name]}"
    finally:
        for proc, _ in procs.values():
            if proc.poll() is None:
                proc.kill()


def test_two_ctrl_c_end_the_qtm_emulator_cleanly():
    """`legfoot qtm-emulator` serving, SIGINT twice 0, 0.02 and 0.3 s apart (three emulators at
    once; the second signal while it closes or while the interpreter exits): each exits 0 with its
    stopped line and no traceback (before: a KeyboardInterrupt inside a lock's release, a killed
    exit, or a hang in the signal handler). A process of its own, but no ROS node: a fast test."""
    import threading

    def serve() -> subprocess.Popen:
        return subprocess.Popen([sys.executable, "-m", "legfoot_ros.cli", "qtm-emulator",
                                 str(BAGS / "synthetic_walk.tsv"), "--port", "0"], stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True, env=local_ros_env())

    procs = {gap: serve() for gap in (0.0, 0.02, 0.3)}
    outs: dict[float, str] = {}

    def twice(gap: float, proc: subprocess.Popen) -> None:
        assert proc.stdout is not None
        lines = [proc.stdout.readline(), proc.stdout.readline()]
        if "listening on" not in lines[1]:
            outs[gap] = "not listening: " + "".join(lines)
            return
        proc.send_signal(signal.SIGINT)
        time.sleep(gap)
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        outs[gap] = "".join(lines) + proc.communicate(timeout=20)[0]

    threads = [threading.Thread(target=twice, args=item) for item in procs.items()]
    try:
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=60)
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
    for gap, proc in procs.items():
        out = outs.get(gap, "")
        assert proc.returncode == 0 and "Traceback" not in out and "stopped:" in out, (gap, out)
