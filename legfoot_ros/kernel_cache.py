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

import hashlib
import io
import json
import os
import platform
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager, redirect_stderr, redirect_stdout
from dataclasses import dataclass
from importlib import import_module
from pathlib import Path
from typing import Any

from .core.errors import LegfootError

def _user_cache_root_text() -> str:
    return str(Path(os.environ.get("XDG_CACHE_HOME") or Path("~/.cache").expanduser()) / "numba")


PACKAGE_DIR = Path(os.path.abspath(__file__)).parent
"""This package's folder as numba sees its sources (``abspath``: links not resolved, as numba does)."""

KERNEL_MODULES: tuple[str, ...] = (
    "core.kernels.geometry", "core.kernels.rows", "core.kernels.filters", "core.kernels.streaming",
    "core.kernels.solve", "core.contact", "core.forceplates", "core.guards", "core.leg")
"""The modules that define compiled kernels (relative to the package; ``test_kernel_cache``
checks that every module importing numba is listed)."""

STAMP_NAME = "legfoot-kernels.json"
"""The stamp's file name, in the cache directory of ``core/kernels`` (:func:`cache_dir`)."""

COMPILE_ESTIMATE = "about a minute on 2 cores"
"""What a first compile takes (measured: 45-65 s on a 2-core machine, docs/performance.md)."""

WORKLOAD_FILES: tuple[str, ...] = ("warm_up.py", "kernel_cache.py", "nodes/qtm_source.py")
"""The files that define what :func:`compile_kernels` runs (relative to the package)."""

_ENV_KEYS = ("NUMBA_CPU_NAME", "NUMBA_CPU_FEATURES", "NUMBA_OPT", "NUMBA_BOUNDSCHECK", "NUMBA_FASTMATH")
"""Environment variables that change the code numba generates."""


NO_CACHE_DIR = (f"no writable cache directory for the compiled kernels: neither __pycache__ beside the package's "
                f"sources ({PACKAGE_DIR}) nor numba's user cache ({_user_cache_root_text()}) nor $NUMBA_CACHE_DIR can "
                "be written; set NUMBA_CACHE_DIR to a writable directory")
"""The error when numba has nowhere to keep the kernels (it then refuses to load them)."""


class KernelCacheError(LegfootError):
    """The kernels cannot be compiled into a cache (names the directory and why)."""


def kernel_sources() -> list[Path]:
    """The source files of :data:`KERNEL_MODULES`."""
    return [PACKAGE_DIR.joinpath(*m.split(".")).with_suffix(".py") for m in KERNEL_MODULES]


def _cpu() -> str:
    """The CPU model and feature flags (numba's cache is per CPU: it compiles for the host's)."""
    try:
        text = Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace")
    except OSError:
        return platform.processor()
    keep = []
    for line in text.splitlines():
        key = line.split(":", 1)[0].strip()
        if key in ("model name", "flags", "Features", "CPU part") and line not in keep:
            keep.append(line)
        if not line.strip() and keep:  # the first processor's block is enough
            break
    return "\n".join(keep)


def _version(dist: str) -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version(dist)
    except PackageNotFoundError:
        return "none"


def fingerprint() -> str:
    """sha256 (hex) of what the cached kernels depend on: the kernel sources (:func:`kernel_sources`),
    the numba, llvmlite and numpy versions, the Python version, the machine and CPU, and the
    environment variables that change numba's code generation."""
    h = hashlib.sha256()
    for path in kernel_sources():
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    for dist in ("numba", "llvmlite", "numpy"):
        h.update(f"{dist} {_version(dist)}\0".encode())
    h.update(f"{sys.version}\0{platform.machine()}\0{_cpu()}\0".encode())
    h.update(json.dumps({k: os.environ.get(k) for k in _ENV_KEYS}).encode())
    return h.hexdigest()


def workload_fingerprint() -> str:
    """sha256 (hex) of :data:`WORKLOAD_FILES`."""
    h = hashlib.sha256()
    for rel in WORKLOAD_FILES:
        path = PACKAGE_DIR / rel
        h.update(rel.encode() + b"\0" + (path.read_bytes() if path.is_file() else b"") + b"\0")
    return h.hexdigest()


def _writable(path: Path) -> bool:
    """As numba's locators decide: the directory can be made and a file created in it."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
        return True
    except OSError:
        return False


def _user_cache_root() -> Path:
    """numba's user-wide cache directory (``appdirs.user_cache_dir('numba')`` on Linux)."""
    return Path(_user_cache_root_text())


def cache_dir_of(source: Path) -> Path | None:
    """The directory numba keeps the cached kernels of ``source`` in (the order of numba's
    locators: ``$NUMBA_CACHE_DIR``, ``__pycache__`` beside the source, the user cache), or None
    when none is writable (numba then refuses ``cache=True`` at import)."""
    source = Path(os.path.abspath(source))
    sub = f"{source.parent.name}_{hashlib.sha1(str(source.parent).encode()).hexdigest()}"
    candidates = []
    if os.environ.get("NUMBA_CACHE_DIR"):
        candidates.append(Path(os.environ["NUMBA_CACHE_DIR"]) / sub)
    candidates += [source.parent / "__pycache__", _user_cache_root() / sub]
    return next((c for c in candidates if _writable(c)), None)


def cache_dir() -> Path | None:
    """Where the kernels of ``core/kernels`` are cached and the stamp is kept (:func:`cache_dir_of`)."""
    return cache_dir_of(PACKAGE_DIR / "core" / "kernels" / "rows.py")


def read_stamp() -> dict[str, Any] | None:
    """The stamp written by the last :func:`compile_kernels` here, or None."""
    where = cache_dir()
    try:
        doc = json.loads((where / STAMP_NAME).read_text(encoding="utf-8")) if where else None
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def state() -> str:
    """``compiled`` (the stamp matches), ``workload`` (the kernels match, the workload changed: it
    runs again in seconds), ``stale`` (compiled for other sources, numba or CPU) or ``missing``."""
    stamp = read_stamp()
    if stamp is None:
        return "missing"
    if stamp.get("fingerprint") != fingerprint():
        return "stale"
    return "compiled" if stamp.get("workload") == workload_fingerprint() else "workload"


def compiled() -> bool:
    """The kernels were compiled into the cache for the current sources, numba and CPU, by the
    current workload (:func:`state`)."""
    return state() == "compiled"


def cache_files() -> list[Path]:
    """The package's numba cache files (index ``.nbi`` and data ``.nbc``) where numba looks now."""
    out: list[Path] = []
    for source in kernel_sources():
        where = cache_dir_of(source)
        if where is not None:
            out += sorted(p for p in where.glob(f"{source.stem}.*.nb[ic]") if p.is_file())
    return sorted(set(out))


def clear_cache() -> int:
    """Delete the package's numba cache files and the stamp; returns how many files went."""
    files = cache_files()
    where = cache_dir()
    if where is not None and (where / STAMP_NAME).exists():
        files.append(where / STAMP_NAME)
    removed = 0
    for path in files:
        try:
            path.unlink()
            removed += 1
        except FileNotFoundError:
            pass
    return removed


# ------------------------------------------------------------------------------------- counting
def dispatchers() -> list[Any]:
    """Every compiled kernel (numba dispatcher) of :data:`KERNEL_MODULES` (imports them)."""
    from numba.core.registry import CPUDispatcher

    out = []
    for rel in KERNEL_MODULES:
        name = f"{__package__}.{rel}"
        mod = import_module(name)
        out += [v for v in vars(mod).values() if isinstance(v, CPUDispatcher) and v.__module__ == name]
    return out


def loaded_specializations() -> int:
    """Specializations this process has loaded or compiled so far, over every kernel: a count
    that grows when a kernel is first called with new argument types (from the cache: a few ms
    each; compiled: up to seconds)."""
    return sum(len(d.overloads) for d in dispatchers())


def new_kernels_since(before: dict[str, int]) -> list[str]:
    """The kernels (``module.name``) with more specializations now than in ``before`` (a
    :func:`specializations_by_kernel` taken earlier)."""
    now = specializations_by_kernel()
    return sorted(k for k, n in now.items() if n > before.get(k, 0))


def specializations_by_kernel() -> dict[str, int]:
    """``module.name`` -> specializations loaded or compiled in this process."""
    return {f"{d.__module__.rsplit('.', 1)[-1]}.{d.__name__}": len(d.overloads) for d in dispatchers()}


# ------------------------------------------------------------------------------ the compile workload
def _main(argv: list[str]) -> None:
    """``legfoot ARGV`` in this process; a failure is an error of the compile step."""
    from .cli import main

    status = main(argv)
    if status != 0:
        raise LegfootError(f"compiling the kernels: 'legfoot {' '.join(argv)}' failed (exit {status})")


def _inputs(tmp: Path) -> dict[str, Path]:
    """A three-cycle synthetic walk (the fewest with both plates stepped on) and a static trial as
    QTM TSV files, and the walk as a recording, in ``tmp`` (made once)."""
    walk, static, bag = tmp / "walk.tsv", tmp / "static.tsv", tmp / "walk_bag"
    if not walk.exists():
        from .adapters.qtm_tsv import write_qtm_tsv
        from .synth import synthetic_static, synthetic_trial, write_recording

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
    from .adapters.process_outputs import read_subject

    path = tmp / "subject.yaml"
    if not path.exists():
        _main(["calibrate", str(_inputs(tmp)["static"]), "--markers", "legfoot_synthetic", "--side", "right",
               "--out", str(path)])
    return read_subject(path)[0]


def _dynamics(tmp: Path) -> None:
    from .warm_up import leg_stream

    calibration = _subject(tmp)
    for stage in ("fixed_lag", "causal", "none", "controller"):
        leg_stream(calibration, stage=stage, lag_frames=10, n_plates=2)


def _filter(tmp: Path) -> None:
    from .warm_up import filter_stream

    filter_stream(10, 2)


def _sources(tmp: Path) -> None:
    from .nodes import qtm_source
    from .nodes.marker_source import load_playlist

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


def compile_kernels(*, force: bool = False, say: Callable[[str], None] | None = None) -> CompileReport:
    """Compile every kernel specialization the package uses at run time into numba's cache
    (nothing when :func:`compiled`, unless ``force``); ``say`` gets the progress lines. Raises
    :class:`KernelCacheError` when no cache directory is writable."""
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


__all__ = ["COMPILE_STAGES", "KERNEL_MODULES", "CompileReport", "KernelCacheError", "cache_dir", "cache_dir_of", "cache_files",
           "clear_cache", "compile_kernels", "compiled", "dispatchers", "fingerprint", "kernel_sources",
           "loaded_specializations", "new_kernels_since", "read_stamp", "specializations_by_kernel",
           "state", "workload_fingerprint"]


if __name__ == "__main__":  # the cheap check of ./dev: exit 0 when compiled (no numba, no numpy imported)
    sys.exit(0 if compiled() else 1)
