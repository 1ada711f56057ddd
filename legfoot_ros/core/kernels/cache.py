"""The compiled (numba) kernels' disk cache and its stamp: where numba keeps the kernels, what they
were compiled for, and the cheap check run before every use (``python -m
legfoot_ros.core.kernels.cache``: exit 0 when compiled; no numba, no numpy imported).

Every kernel of the core is ``@njit(cache=True)``: numba compiles a specialization (a kernel for
one set of argument types) on its first call and keeps it on disk, in ``__pycache__`` beside the
source when that is writable (else ``$NUMBA_CACHE_DIR``, else numba's user cache directory,
``~/.cache/numba``); later processes load it (milliseconds) instead of compiling it. The workload
that compiles them all (``legfoot compile-kernels``) writes a stamp beside the cache: the
:func:`fingerprint` of the kernel sources and of the numba, llvmlite, numpy, Python and CPU they
were compiled for, and the :func:`workload_fingerprint` of the files that define the workload.
:func:`compiled` compares the stamp with both (hashing a dozen source files: a few ms).
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import sys
import tempfile
from importlib import import_module
from pathlib import Path
from typing import Any

from legfoot_ros.core.errors import LegfootError


def _user_cache_root_text() -> str:
    return str(Path(os.environ.get("XDG_CACHE_HOME") or Path("~/.cache").expanduser()) / "numba")


PACKAGE_DIR = Path(os.path.abspath(__file__)).parents[2]
"""The package's folder as numba sees its sources (``abspath``: links not resolved, as numba does)."""

KERNEL_MODULES: tuple[str, ...] = (
    "core.kernels.geometry", "core.kernels.rows", "core.kernels.filters", "core.kernels.streaming",
    "core.kernels.solve", "core.contact", "core.forceplates", "core.guards", "core.leg")
"""The modules that define compiled kernels (relative to the package; ``test_kernel_cache``
checks that every module importing numba is listed)."""

STAMP_NAME = "legfoot-kernels.json"
"""The stamp's file name, in the cache directory of ``core/kernels`` (:func:`cache_dir`)."""

COMPILE_ESTIMATE = "about a minute on 2 cores"
"""What a first compile takes (measured: 45-65 s on a 2-core machine, docs/performance.md)."""

WORKLOAD_FILES: tuple[str, ...] = ("core/warm_up.py", "cli/kernel_cache.py", "nodes/qtm_source.py")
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
        name = f"legfoot_ros.{rel}"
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

if __name__ == "__main__":  # the cheap check of ./dev: exit 0 when compiled (no numba, no numpy imported)
    sys.exit(0 if compiled() else 1)
