"""How the core's kernels are compiled: ahead of time, or by numba's JIT as a development fallback.

Every kernel is written once, in Python, with the :func:`kernel` decorator (numba's ``@njit``
options). Built (``python -m legfoot_ros.cli.build_kernels``: ``./dev env``, ``pip install``
and ``colcon build`` run it), they are one extension module, ``_built``, made by numba's
ahead-of-time compiler (``numba.pycc``) from the same sources: a process then imports no numba
and compiles nothing (the module loads in about a millisecond). :func:`kernel` returns the built
module's entry for the function, an ordinary compiled function with fixed argument types
(``_built.json`` lists them: the types the package's commands and nodes call the kernel with,
recorded by the build's workload).

The built module is used when its stamp (``_built.json``) names the kernel sources as they are
now and this CPU (:func:`read_stamp`); else (not built, a kernel source edited since, another
CPU, or ``LEGFOOT_KERNELS=jit``) every kernel is numba's ``@njit(cache=True)``, and the first
kernel says so once on stderr (the JIT is a development fallback: about 1 s per process, a
minute on a cold cache).

An entry built for fixed types reads what it is given as the declared type (a float32 or a
strided array would be misread, or crash the process), so :func:`kernel` wraps each in a
generated check of the arguments' types, what numba's dispatcher checks (an array or tuple that
is the object last checked at its place is not checked again: the preallocated workspace and
tables passed at every frame cost an identity test); a mismatch raises
:class:`KernelArgumentError` naming the kernel and the argument. ``LEGFOOT_KERNELS_CHECK=1`` (the
test suite sets it) checks each array's writeability too.
:func:`mode` says which compiler is in use.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from collections.abc import Callable
from importlib import import_module
from pathlib import Path
from typing import Any, TypeVar

from legfoot_ros.core.errors import LegfootError

F = TypeVar("F", bound=Callable[..., Any])

HERE = Path(os.path.abspath(__file__)).parent
PACKAGE_DIR = HERE.parents[1]
BUILT_NAME = "_built"
"""The extension module's name (``legfoot_ros.core.kernels._built``)."""
STAMP_PATH = HERE / f"{BUILT_NAME}.json"

KERNEL_MODULES: tuple[str, ...] = (
    "core.kernels.geometry", "core.kernels.rows", "core.kernels.filters", "core.kernels.streaming",
    "core.kernels.solve", "core.contact", "core.forceplates", "core.guards", "core.jumps", "core.leg", "core.screen")
"""The modules that define kernels (relative to the package; ``test_kernels_built`` checks that
every module using :func:`kernel` is listed)."""


class KernelArgumentError(LegfootError, TypeError):
    """A built kernel was given an argument of another type than it was built for."""


NO_CACHE_DIR = ("no writable cache directory for the kernels numba compiles (the JIT fallback): neither __pycache__ "
                "beside the package's sources nor numba's user cache (~/.cache/numba) nor $NUMBA_CACHE_DIR can be "
                "written; set NUMBA_CACHE_DIR to a writable directory, or build the kernels (legfoot compile-kernels)")
"""The error when the JIT fallback has nowhere to keep what it compiles (numba then refuses)."""


_MEANWHILE = "LEGFOOT_KERNELS=jit runs on numba's JIT meanwhile (please report it)"
"""The recovery a user has when a built kernel refuses a call: the JIT compiles for any types."""


class KernelNotBuiltError(LegfootError):
    """A kernel was called from Python that the build never saw called from Python."""


def kernel_sources() -> list[Path]:
    """The source files of :data:`KERNEL_MODULES` and this file."""
    return [PACKAGE_DIR.joinpath(*m.split(".")).with_suffix(".py") for m in KERNEL_MODULES] + [Path(__file__)]


def cpu() -> str:
    """The CPU model and feature flags of this machine (the built module is compiled for the host's
    CPU, as numba's JIT compiles: another CPU may lack its instructions)."""
    import platform

    try:
        text = Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace")
    except OSError:
        return platform.processor() or platform.machine()
    keep: list[str] = []
    for line in text.splitlines():
        key = line.split(":", 1)[0].strip()
        if key in ("model name", "flags", "Features", "CPU part") and line not in keep:
            keep.append(line)
        if not line.strip() and keep:  # the first processor's block is enough
            break
    return "\n".join(keep)


def cpu_fingerprint() -> str:
    """sha256 (hex, 16 digits) of :func:`cpu`."""
    return hashlib.sha256(cpu().encode()).hexdigest()[:16]


def sources_fingerprint() -> str:
    """sha256 (hex) of the kernel sources (:func:`kernel_sources`): what the built module was built from."""
    h = hashlib.sha256()
    for path in kernel_sources():
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def read_stamp() -> tuple[dict[str, Any] | None, str]:
    """The built module's stamp when it is current, else None and why not (no numba, no numpy
    imported: ``python -m legfoot_ros.cli.build_kernels --check`` and ``./dev`` use it)."""
    try:
        stamp = json.loads(STAMP_PATH.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None, "the kernels are not built"
    except (OSError, ValueError) as exc:
        return None, f"{STAMP_PATH} unreadable ({exc})"
    if not isinstance(stamp, dict) or not isinstance(stamp.get("exports"), dict):
        return None, f"{STAMP_PATH}: not a stamp of the kernel build"
    if stamp.get("sources") != sources_fingerprint():
        return None, "a kernel source changed since the kernels were built"
    if stamp.get("cpu") != cpu_fingerprint():
        return None, "the kernels were built on another CPU"
    return stamp, ""


_state: dict[str, Any] = {}


def _decide() -> dict[str, Any]:
    """The mode, once per process: ``aot`` (the built module, current) or ``jit`` (and why)."""
    if _state:
        return _state
    if os.environ.get("LEGFOOT_KERNELS") == "jit":
        stamp, why = None, "LEGFOOT_KERNELS=jit"
    else:
        stamp, why = read_stamp()
    if stamp is not None:
        try:
            module = import_module(f"{__package__}.{BUILT_NAME}")
        except ImportError as exc:
            why = f"the built kernels do not load ({exc})"
        else:
            _state.update(mode="aot", module=module, exports=stamp["exports"],
                          check=os.environ.get("LEGFOOT_KERNELS_CHECK") == "1")
            return _state
    _state.update(mode="jit", why=why, said=False)
    return _state


def mode() -> str:
    """``aot`` (the built module) or ``jit`` (numba compiles or loads from its cache)."""
    return str(_decide()["mode"])


def jit_reason() -> str:
    """Why the JIT is in use ('' when the built module is)."""
    return str(_decide().get("why", ""))


def _say_jit() -> None:
    state = _decide()
    if not state["said"] and os.environ.get("LEGFOOT_KERNELS") != "jit":
        state["said"] = True
        print(f"legfoot: {state['why']}: the kernels are compiled by numba at run time (a development fallback: "
              "about 1 s a process, a minute on a cold cache); build them: legfoot compile-kernels",
              file=sys.stderr)


def key_of(fn: Callable[..., Any]) -> str:
    """``module.name`` of a kernel, the module relative to the package (``core.kernels.rows.position``)."""
    return f"{fn.__module__.removeprefix('legfoot_ros.')}.{fn.__name__}"


def export_name(key: str, index: int) -> str:
    """The built module's name of signature ``index`` of kernel ``key``."""
    return key.replace(".", "__") + f"__{index}"


def kernel(fn: F | None = None, **options: Any) -> Any:
    """The kernel of ``fn`` (``@kernel`` or ``@kernel(error_model="numpy", ...)``, numba's
    ``njit`` options): the built entry (see the module docstring) or numba's ``njit(cache=True,
    **options)``."""
    if fn is None:
        return lambda f: kernel(f, **options)
    state = _decide()
    if state["mode"] == "jit":
        from numba import njit

        _say_jit()
        return njit(cache=True, **options)(fn)
    key = key_of(fn)
    signatures = state["exports"].get(key)
    if not signatures:
        return _not_built(key)
    entries = [getattr(state["module"], export_name(key, i)) for i in range(len(signatures))]
    guarded = _guarded(key, entries, signatures, strict=state["check"])
    guarded.__module__, guarded.__qualname__, guarded.__doc__ = fn.__module__, fn.__qualname__, fn.__doc__
    guarded.__wrapped__ = fn  # what inspect.signature and help() read: the kernel's own parameters
    return guarded


def _not_built(key: str) -> Callable[..., Any]:
    def missing(*args: Any) -> Any:
        raise KernelNotBuiltError(f"kernel {key} was not built for calls from Python (the build's workload never "
                                  f"called it from Python: add such a call to legfoot_ros.cli.build_kernels); {_MEANWHILE}")
    missing.__name__ = key.rsplit(".", 1)[-1]
    return missing


def _matches(value: Any, spec: list[Any], strict: bool = True) -> str:
    """'' when ``value`` is of type ``spec`` (the stamp's form of a numba type), else what differs."""
    import numpy as np

    kind = spec[0]
    if kind == "array":
        _, dtype, ndim, layout, readonly = spec
        if not isinstance(value, np.ndarray):
            return f"expected an array, got {type(value).__name__}"
        if value.dtype.str != dtype or value.ndim != ndim:
            return f"expected {ndim}-d {np.dtype(dtype).name}, got {value.ndim}-d {value.dtype.name}"
        if layout == "C" and not value.flags.c_contiguous:
            return "expected a C-contiguous array, got a strided one"
        if strict and not readonly and not value.flags.writeable:
            return "expected a writeable array, got a read-only one"
        return ""
    if kind == "tuple":
        if not isinstance(value, tuple) or len(value) != len(spec[1]):
            return f"expected a tuple of {len(spec[1])}, got {type(value).__name__}"
        for i, (v, s) in enumerate(zip(value, spec[1], strict=True)):
            why = _matches(v, s, strict)
            if why:
                return f"[{i}]: {why}"
        return ""
    if kind == "float":
        return "" if isinstance(value, float | int | np.floating | np.integer) and not isinstance(value, bool) \
            else f"expected a float, got {type(value).__name__}"
    if kind == "int":
        return "" if isinstance(value, int | np.integer) and not isinstance(value, bool) \
            else f"expected an int, got {type(value).__name__}"
    if kind == "bool":
        return "" if isinstance(value, bool | np.bool_) else f"expected a bool, got {type(value).__name__}"
    return ""


def _guarded(key: str, entries: list[Callable[..., Any]], signatures: list[list[Any]], *, strict: bool) -> Any:
    """A function that calls the entry whose argument types the arguments have, else raises
    :class:`KernelArgumentError` (what numba's dispatcher checks; a built entry given another type
    reads it as the declared one, or crashes). Generated per kernel: the dtype, dimensions and
    contiguity of each array (of each member of a tuple), the type of each scalar; an array or
    tuple that is the object last checked at its place is not checked again (a caller's
    preallocated workspace and a model's tables, passed at every frame, are checked once).
    ``strict``: each array's writeability too (where the kernel may write)."""
    import numpy as np

    scope: dict[str, Any] = {"ndarray": np.ndarray, "np": np, "refuse": lambda *a: _refuse(key, signatures, a)}
    last: list[Any] = []
    scope["last"] = last

    def expr(x: str, spec: list[Any]) -> str:
        kind = spec[0]
        if kind == "array":
            _, dtype, ndim, layout, readonly = spec
            name = f"d{len(scope)}"
            scope[name] = np.dtype(dtype)
            # ``is`` first: numpy's own dtype objects are singletons, those of arrays a built
            # kernel returns are not (unpickled with the module)
            e = f"isinstance({x}, ndarray) and ({x}.dtype is {name} or {x}.dtype == {name}) and {x}.ndim == {ndim}"
            if layout == "C":
                e += f" and {x}.flags.c_contiguous"
            if strict and not readonly:
                e += f" and {x}.flags.writeable"
            return f"({e})"
        if kind == "tuple":
            parts = [f"isinstance({x}, tuple)", f"len({x}) == {len(spec[1])}"]
            parts += [expr(f"{x}[{j}]", member) for j, member in enumerate(spec[1])]
            return f"({' and '.join(parts)})"
        if kind == "float":
            return f"(type({x}) is float or (isinstance({x}, (int, np.floating, np.integer)) and not isinstance({x}, bool)))"
        if kind == "int":
            return f"(type({x}) is int or (isinstance({x}, np.integer) and not isinstance({x}, bool)))"
        if kind == "bool":
            return f"(type({x}) is bool or isinstance({x}, np.bool_))"
        raise ValueError(f"kernel {key}: argument type {spec!r} in {STAMP_PATH}")

    n = len(signatures[0])
    names = ", ".join(f"a{i}" for i in range(n))
    body = []
    for s, (entry, spec) in enumerate(zip(entries, signatures, strict=True)):
        if len(spec) != n:
            raise ValueError(f"kernel {key}: signatures of different lengths in {STAMP_PATH}")
        scope[f"e{s}"] = entry
        conds = []
        for i, arg in enumerate(spec):
            cond = expr(f"a{i}", arg)
            if arg[0] in ("array", "tuple"):
                k = len(last)
                last.append(None)
                cond = f"(a{i} is last[{k}] or ({cond} and not last.__setitem__({k}, a{i})))"
            conds.append(cond)
        body.append(f"    if {' and '.join(conds) or 'True'}:\n        return e{s}({names})")
    name = key.rsplit(".", 1)[-1]
    exec(f"def {name}({names}):\n" + "\n".join(body) + f"\n    refuse({names})\n", scope)  # noqa: S102
    return scope[name]


def _refuse(key: str, signatures: list[list[Any]], args: tuple[Any, ...]) -> None:
    whys = []
    for spec in signatures:
        if len(args) != len(spec):
            whys.append(f"expected {len(spec)} arguments, got {len(args)}")
            continue
        whys.append(next((f"argument {i}: {w}" for i, (a, s) in enumerate(zip(args, spec, strict=True))
                          if (w := _matches(a, s, strict=True))), "the types match (writeability)"))
    raise KernelArgumentError(f"kernel {key} (built ahead of time for fixed types): " + "; or ".join(whys)
                              + f"; {_MEANWHILE}")
