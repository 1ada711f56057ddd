"""The compiled (numba) kernels' disk cache: compiled once after installing (``legfoot
compile-kernels``, run by ``./dev env``), checked cheaply before every later use.

Every kernel of the core is ``@njit(cache=True)``: numba compiles a specialization (a kernel for
one set of argument types) on its first call and keeps it on disk, in ``__pycache__`` beside the
source when that is writable (else ``$NUMBA_CACHE_DIR``, else numba's user cache directory,
``~/.cache/numba``); later processes load it (milliseconds) instead of compiling it (up to
seconds each, about a minute for all of them on 2 cores). :func:`compile_kernels` runs the
package's own code paths over small synthetic inputs (:data:`COMPILE_STAGES`: ``legfoot process``
of a synthetic walk with and without a static trial, ``demo --offline``, and the per-frame work
of every node, ``warm_up``), so the specializations compiled are exactly those the commands use, and then
writes a stamp beside the cache: the :func:`fingerprint` of the kernel sources and of the
numba, llvmlite, numpy, Python and CPU they were compiled for, and the
:func:`workload_fingerprint` of the files that define the workload. :func:`compiled` compares
the stamp with both (hashing a dozen source files, no numba import: a few ms).

A kernel fingerprint that does not match (a kernel source edited, numba upgraded) makes
:func:`compile_kernels` delete the package's cache files first: numba checks only the source file
of a cached kernel, not those of the kernels it calls (``core.kernels`` docstring), so after an
edit of ``geometry.py`` its callers' cached code would be stale. A workload that changed only
runs again (what is cached loads in seconds; what is new is compiled).

This module imports numba only when it compiles or counts kernels.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager, redirect_stderr, redirect_stdout
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from legfoot_ros.core.errors import LegfootError
from legfoot_ros.core.kernels.cache import (  # noqa: F401 - the cache's names the compile-kernels command uses
    COMPILE_ESTIMATE, NO_CACHE_DIR, STAMP_NAME, KernelCacheError, _version, cache_dir, cache_files, clear_cache, compiled,
    fingerprint, loaded_specializations, new_kernels_since, read_stamp, specializations_by_kernel, state,
    workload_fingerprint)


# ------------------------------------------------------------------------------ the compile workload
_legfoot: Callable[[list[str]], int] | None = None
"""The ``legfoot`` command the workload runs in this process (``compile_kernels(legfoot=...)``: the
CLI passes its own ``main``, so this module does not import the CLI that imports it)."""


def _main(argv: list[str]) -> None:
    """``legfoot ARGV`` in this process; a failure is an error of the compile step."""
    if _legfoot is None:
        raise KernelCacheError("compiling the kernels: no legfoot command given (compile_kernels(legfoot=...))")
    status = _legfoot(argv)
    if status != 0:
        raise LegfootError(f"compiling the kernels: 'legfoot {' '.join(argv)}' failed (exit {status})")


def _inputs(tmp: Path) -> dict[str, Path]:
    """A three-cycle synthetic walk (the fewest with both plates stepped on) and a static trial as
    QTM TSV files, and the walk as a recording, in ``tmp`` (made once)."""
    walk, static, bag = tmp / "walk.tsv", tmp / "static.tsv", tmp / "walk_bag"
    if not walk.exists():
        from legfoot_ros.files.qtm_tsv import write_qtm_tsv
        from legfoot_ros.files.synth import synthetic_static, synthetic_trial, write_recording

        trial = synthetic_trial(cycles=3)
        write_qtm_tsv(trial, walk)
        write_qtm_tsv(synthetic_static(duration_s=0.5), static)
        write_recording(trial, bag)
    return {"walk": walk, "static": static, "bag": bag}


def _process(tmp: Path) -> None:
    f = _inputs(tmp)
    _main(["process", str(f["walk"]), "--static", str(f["static"]), "--markers", "legfoot_synthetic",
           "--out", str(tmp / "process_static")])
    _main(["process", str(f["walk"]), "--markers", "legfoot_synthetic", "--out", str(tmp / "process")])


def _offline_demo(tmp: Path) -> None:
    _main(["demo", "--offline", "--cycles", "1", "--out", str(tmp / "demo")])


def _subject(tmp: Path):
    from legfoot_ros.outputs.process_outputs import read_subject

    path = tmp / "subject.yaml"
    if not path.exists():
        _main(["calibrate", str(_inputs(tmp)["static"]), "--markers", "legfoot_synthetic", "--side", "right",
               "--out", str(path)])
    return read_subject(path)[0]


def _dynamics(tmp: Path) -> None:
    from legfoot_ros.core.warm_up import leg_stream

    calibration = _subject(tmp)
    for stage in ("fixed_lag", "causal", "none", "controller"):
        leg_stream(calibration, stage=stage, lag_frames=10, n_plates=2)


def _filter(tmp: Path) -> None:
    from legfoot_ros.core.warm_up import filter_stream

    filter_stream(10, 2)


def _sources(tmp: Path) -> None:
    from legfoot_ros.nodes import qtm_source
    from legfoot_ros.nodes.marker_source import load_playlist

    f = _inputs(tmp)
    for plate_samples in ("frame", "all"):
        load_playlist(str(f["walk"]), "legfoot_synthetic", str(f["static"]), 0.0, -1.0, plate_samples)
    load_playlist(str(f["bag"]), "legfoot_synthetic", "", 0.0, -1.0, "frame")
    load_playlist(str(f["bag"]), "", "", 0.0, -1.0, "frame")
    qtm_source._warm_up()


COMPILE_STAGES: tuple[tuple[str, Callable[[Path], None]], ...] = (
    ("legfoot process of a synthetic walk, with and without a static trial", _process),
    ("legfoot demo --offline", _offline_demo),
    ("the dynamics node's frames (fixed_lag, causal, prefiltered, controller)", _dynamics),
    ("the filter node's frames", _filter),
    ("the sources (capture file, recording, QTM plates)", _sources),
)
"""The compile workload (:func:`compile_kernels`): each stage takes a scratch directory. The
nodes' own warm-ups (``warm_up``) are run as the nodes run them."""


# ------------------------------------------------------------------------------------- compiling
@dataclass
class CompileReport:
    """What :func:`compile_kernels` did."""

    already: bool
    """The stamp matched: nothing was done."""
    compilations: int = 0
    """Compilations numba ran (its ``numba:compile`` events: numba's own overloads that the
    kernels use, array constructors, string formatting, linear algebra, are compiled with them,
    so there are more of them than kernel specializations)."""
    specializations: int = 0
    """Kernel specializations in the cache at the end (its ``.nbc`` files)."""
    removed: int = 0
    """Stale cache files deleted first."""
    seconds: float = 0.0
    cache_dir: Path | None = None


class _Progress:
    """Counts numba's compile events; tells ``say`` at each stage and every ``every_s``."""

    def __init__(self, say: Callable[[str], None] | None, stages: int, every_s: float = 10.0) -> None:
        self.say, self.stages, self.every_s = say, stages, every_s
        self.compiled = 0
        self.t0 = time.perf_counter()
        self._last = self.t0
        self._said = ""
        self.stage = ""
        self.index = 0

    def line(self) -> str:
        return (f"[{self.index}/{self.stages}] {self.stage}: {self.compiled} compilations, "
                f"{time.perf_counter() - self.t0:.0f} s")

    def _say(self) -> None:
        line = self.line()
        if self.say is not None and line != self._said:
            self.say(line)
        self._said, self._last = line, time.perf_counter()

    def tick(self) -> None:
        self.compiled += 1
        if time.perf_counter() - self._last >= self.every_s:
            self._say()

    def begin(self, index: int, stage: str) -> None:
        self.index, self.stage = index, stage

    def end(self) -> None:
        self._say()


@contextmanager
def _counting(progress: _Progress) -> Iterator[None]:
    from numba.core import event

    class Listener(event.Listener):
        def on_start(self, ev: Any) -> None:
            pass

        def on_end(self, ev: Any) -> None:
            progress.tick()

    with event.install_listener("numba:compile", Listener()):
        yield


@contextmanager
def _lock(where: Path) -> Iterator[None]:
    """One compile at a time per cache directory (a second ``./dev`` waits, then finds it done)."""
    import fcntl

    with open(where / "legfoot-kernels.lock", "a+") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def compile_kernels(*, force: bool = False, say: Callable[[str], None] | None = None,
                    legfoot: Callable[[list[str]], int] | None = None) -> CompileReport:
    """Compile every kernel specialization the package uses at run time into numba's cache
    (nothing when :func:`compiled`, unless ``force``); ``say`` gets the progress lines, ``legfoot``
    is the command the workload runs (``cli.main``). Raises :class:`KernelCacheError` when no cache
    directory is writable."""
    global _legfoot
    _legfoot = legfoot
    where = cache_dir()
    if where is None:
        raise KernelCacheError(NO_CACHE_DIR)
    if not force and compiled():
        return CompileReport(already=True, cache_dir=where)
    with _lock(where):
        if not force and compiled():  # another process compiled them while this one waited
            return CompileReport(already=True, cache_dir=where)
        t0 = time.perf_counter()
        stamp = read_stamp()
        kernels = fingerprint()
        removed = clear_cache() if force or stamp is None or stamp.get("fingerprint") != kernels else 0
        stages = COMPILE_STAGES
        progress = _Progress(say, len(stages))
        with tempfile.TemporaryDirectory(prefix="legfoot-kernels-") as tmp, _counting(progress):
            for i, (label, stage) in enumerate(stages, start=1):
                progress.begin(i, label)
                out, err = io.StringIO(), io.StringIO()  # the commands' own output, shown only if one fails
                try:
                    with redirect_stdout(out), redirect_stderr(err):
                        stage(Path(tmp))
                except Exception as exc:
                    raise KernelCacheError(f"compiling the kernels, stage {label!r}: {type(exc).__name__}: {exc}"
                                           + (f"; its output: {err.getvalue().strip()[-2000:]}" if err.getvalue() else "")
                                           ) from exc
                progress.end()
        report = CompileReport(already=False, compilations=progress.compiled,
                               specializations=sum(p.suffix == ".nbc" for p in cache_files()), removed=removed,
                               seconds=time.perf_counter() - t0, cache_dir=where)
        stamp = {"fingerprint": kernels, "workload": workload_fingerprint(), "numba": _version("numba"), "specializations": report.specializations,
                 "compilations": report.compilations, "seconds": round(report.seconds, 1),
                 "written": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        tmp_stamp = where / f".{STAMP_NAME}.{os.getpid()}"
        tmp_stamp.write_text(json.dumps(stamp, indent=1) + "\n", encoding="utf-8")
        os.replace(tmp_stamp, where / STAMP_NAME)
        return report


__all__ = ["COMPILE_STAGES", "CompileReport", "compile_kernels"]
