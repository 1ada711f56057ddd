"""``legfoot process`` memory grows with the trial and no faster (issue #23 point 7: a 10-minute
300 Hz trial took 2.41 GB). The peak of Python's traced allocations (tracemalloc: numpy's arrays
and every Python object) while one leg is processed, and while its results.csv is written, is
measured on the synthetic walk of 3 and of 5 gait cycles at 150 Hz: what a frame adds to the peak is the
difference over the frames between. The bounds are the columns a frame needs kept, with room:

* processing: the frame's kept float64 columns (the mapped, gap-filled and filtered markers
  3 x 39, drivers 43, solved coordinates and their rates 3 x 63, moments and forces about 60,
  the foot's load 9: ~3.6 kB, allocated before the frames are solved) and the whole-trial
  filter's arrays (both legs' markers, screened and filtered, 12 channels a pass): measured
  7.0 kB a frame, 8.2 kB on 2026-12-25 (the same 8,236 B a frame between 3, 5, 6 and 8 cycles:
  the peak grows linearly, so 3 and 5 cycles measure it as 3 and 8 did),
  bound 9 kB; the leg processor's frame objects of the trial held until its end,
  as before, and the filter's passes over every channel at once gave 10.9-11.2 kB;
* results.csv: written a block of rows at a time: measured 2.0 kB a frame (its numeric table of
  ~130 float64 columns and the finite-values copy of it), bound 3.5 kB; all rows as Python floats
  and their lines at once gave 4.7 kB.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

RATE_HZ = 150.0
"""Half the lab rate: tracemalloc costs about 9x the processing time, and what a frame keeps
does not depend on the rate (8,255 B a frame at 150 Hz, 8,236 at 300 Hz, measured)."""
PROCESS_BYTES_PER_FRAME = 9_000
CSV_BYTES_PER_FRAME = 3_500
ROWS_PER_BLOCK = 256
"""The writer's block in this test, smaller than its own (4,096) so that both trials span blocks."""


_PEAKS = """
import json, sys, tracemalloc
from pathlib import Path
import legfoot_ros.outputs.process_outputs as outputs
from legfoot_ros.core.pipeline import process_trial
from legfoot_ros.files.marker_maps import load_marker_map
from legfoot_ros.files.synth import synthetic_static, synthetic_trial

cycles, rate, rows, folder = int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3]), Path(sys.argv[4])
outputs._ROWS_PER_BLOCK = rows
trial, static = synthetic_trial(cycles=cycles, rate_hz=rate), synthetic_static(rate_hz=rate)
mmap = load_marker_map("legfoot_synthetic")
tracemalloc.start()
base = tracemalloc.get_traced_memory()[0]
tracemalloc.reset_peak()
result = process_trial(trial, mmap, "right", mass_kg=87.0, height_m=1.87, static=static)
processing = tracemalloc.get_traced_memory()[1] - base
columns = outputs.ResultColumns.of(result)
held = tracemalloc.get_traced_memory()[0]
tracemalloc.reset_peak()
outputs.write_results_table(folder / f"results_{cycles}.csv", columns)
writing = tracemalloc.get_traced_memory()[1] - held
tracemalloc.stop()
print(json.dumps([len(result.time_s), processing, writing]))
"""


def _start(cycles: int, folder: Path) -> subprocess.Popen[str]:
    """The measurement of ``cycles`` in a process of its own (its result: frames, the peak bytes
    above the start while one leg is processed, the same while its results.csv is written): the
    package as a user runs it (the suite's check of the kernels' arguments' writeability,
    ``LEGFOOT_KERNELS_CHECK``, off), the two side by side."""
    env = {k: v for k, v in os.environ.items() if k != "LEGFOOT_KERNELS_CHECK"}
    return subprocess.Popen([sys.executable, "-c", _PEAKS, str(cycles), str(RATE_HZ), str(ROWS_PER_BLOCK), str(folder)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def _result(proc: subprocess.Popen[str]) -> tuple[int, int, int]:
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err[-3000:]
    n, processing, writing = json.loads(out.strip().splitlines()[-1])
    return n, processing, writing


@pytest.fixture(scope="module")
def peaks(tmp_path_factory):
    folder = tmp_path_factory.mktemp("memory")
    procs = [_start(3, folder), _start(5, folder)]  # side by side
    return tuple(_result(p) for p in procs)


def test_processing_a_leg_grows_by_the_columns_a_frame_keeps(peaks):
    (n1, p1, _), (n2, p2, _) = peaks
    per_frame = (p2 - p1) / (n2 - n1)
    assert n2 > 1.6 * n1 > 450  # 496 and 826 frames
    assert 0 < per_frame < PROCESS_BYTES_PER_FRAME, f"{per_frame:.0f} bytes a frame ({p1} B at {n1}, {p2} B at {n2})"


def test_writing_results_csv_holds_a_block_of_rows_not_the_trial(peaks):
    (n1, _, w1), (n2, _, w2) = peaks
    per_frame = (w2 - w1) / (n2 - n1)
    assert per_frame < CSV_BYTES_PER_FRAME, f"{per_frame:.0f} bytes a frame ({w1} B at {n1}, {w2} B at {n2})"
