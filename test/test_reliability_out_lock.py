"""Issue #23 point 4 (process): one writer per ``--out``. Two ``legfoot process`` runs on one
directory both said "wrote" while one's files replaced the other's (once a ``left/`` with one
trial's summary.json and the other's results.csv); now the second is refused at once."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from legfoot_ros.outputs.out_lock import LOCK_NAME, OutputLock, OutputLockedError

BAGS = Path(__file__).resolve().parents[1] / "bags"
PROCESS = ["process", BAGS / "synthetic_walk.tsv", "--markers", "legfoot_synthetic", "--static",
           BAGS / "synthetic_static.tsv", "--side", "right", "--no-report", "--no-rrd", "--no-recording"]

HOLD = """
import sys, time
from legfoot_ros.outputs.out_lock import OutputLock
lock = OutputLock(sys.argv[1]).acquire()
print("holding", flush=True)
sys.stdin.read()
"""


def test_a_second_process_on_one_out_is_refused_at_once_naming_the_first(tmp_path, legfoot):
    """While another process holds DIR's lock, `legfoot process --out DIR` exits 2 with one line
    naming that process's pid and writes nothing into DIR; once it is gone, the run goes ahead."""
    out = tmp_path / "out"
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(out)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              text=True)
    try:
        assert holder.stdout.readline().strip() == "holding"
        run = legfoot(*PROCESS, "--out", out)
        assert run.code == 2, run
        lines = run.err.strip().splitlines()
        assert len(lines) == 1 and f"pid {holder.pid}" in lines[0] and str(out) in lines[0], run.err
        assert sorted(p.name for p in out.iterdir()) == [LOCK_NAME]
    finally:
        holder.communicate("")
    run = legfoot(*PROCESS, "--out", out)
    assert run.code == 0, run.err
    assert (out / "right" / "results.csv").is_file() or (out / "results.csv").is_file()
    assert not (out / LOCK_NAME).exists()  # released at the end


def test_a_stale_lock_of_a_dead_process_is_taken_over_and_said(tmp_path, legfoot):
    """A lock file left by a run that was killed (its pid no longer runs, nobody holds the lock):
    the next run takes it over, says so on stderr naming that pid, and exits 0."""
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True,
                          check=True)
    pid = int(dead.stdout)
    out = tmp_path / "out"
    out.mkdir()
    (out / LOCK_NAME).write_text(f"{pid} legfoot process\n")
    run = legfoot(*PROCESS, "--out", out)
    assert run.code == 0, run.err
    assert f"took over the lock of pid {pid}" in run.err, run.err
    assert not (out / LOCK_NAME).exists()


def test_the_lock_is_exclusive_between_two_holders(tmp_path):
    """Two locks of one directory in one process (two open file descriptions): the second fails
    naming the first's pid; after the first is released the second is taken."""
    first = OutputLock(tmp_path / "d").acquire()
    try:
        second = OutputLock(tmp_path / "d")
        try:
            second.acquire()
        except OutputLockedError as exc:
            assert exc.pid is not None and f"pid {exc.pid}" in str(exc)
        else:
            raise AssertionError("a second lock of a held directory was taken")
    finally:
        first.release()
    second.acquire().release()
