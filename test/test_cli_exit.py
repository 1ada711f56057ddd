"""The ``legfoot`` executable's end (``cli.end_process``, issue #24 point 3): once what it wrote
is flushed it ends without the interpreter's teardown (numba's and LLVM's unloading: 0.2 s of
every command), unless something still needs the ordinary exit: a thread still running, an exit
cleanup (a temporary directory's), rclpy or rerun loaded. Each case in a fresh interpreter."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(code: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=120,
                          cwd=ROOT)


def test_the_output_is_whole_and_the_status_kept_on_the_short_way_out():
    """200 kB printed to a pipe (block-buffered) and status 5: every byte arrives, the status is 5,
    and the exit took the short way (an exit handler of this interpreter did not run)."""
    done = _run("import atexit, sys\n"
                "from legfoot_ros.cli import end_process\n"
                "import numba  # the compiled core's exit cleanups are the teardown to skip\n"
                "atexit.register(lambda: print('teardown ran', file=sys.stderr))\n"
                "print('x' * 200_000, end='')\n"
                "end_process(5)\n")
    assert done.returncode == 5, done.stderr
    assert done.stdout == "x" * 200_000
    assert "teardown ran" not in done.stderr


def test_a_temporary_directory_is_still_removed(tmp_path):
    """A temporary directory left open at the end is an exit cleanup: the ordinary exit runs it."""
    done = _run("import sys, tempfile\n"
                "from legfoot_ros.cli import end_process\n"
                "d = tempfile.TemporaryDirectory(dir=sys.argv[1])\n"
                "open(d.name + '/x', 'w').close()\n"
                "print(d.name)\n"
                "end_process(0)\n", str(tmp_path))
    assert done.returncode == 0, done.stderr
    assert not Path(done.stdout.strip()).exists()


def test_a_thread_still_writing_is_waited_for(tmp_path):
    """A (non-daemon) thread still working at the end: the ordinary exit waits for it."""
    out = tmp_path / "late.txt"
    done = _run("import sys, threading, time\n"
                "from legfoot_ros.cli import end_process\n"
                "def late():\n"
                "    time.sleep(0.3)\n"
                "    open(sys.argv[1], 'w').write('done')\n"
                "threading.Thread(target=late).start()\n"
                "end_process(0)\n", str(out))
    assert done.returncode == 0, done.stderr
    assert out.read_text() == "done"
