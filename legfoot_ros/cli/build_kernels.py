"""Build the core's kernels ahead of time: ``python -m legfoot_ros.cli.build_kernels [--force | --check]``
(``legfoot compile-kernels`` runs it; so do ``./dev env``, ``pip install`` and ``colcon build``).

Runs the package's commands and the nodes' per-frame paths once with numba's JIT (:data:`STAGES`:
``legfoot process``, the offline demo, the dynamics and filter nodes' streams in every mode, the
sources, and the kernels' Python entries that no command reaches), records every kernel's argument
types as Python called it, and compiles each kernel for those types into one extension module with
numba's ahead-of-time compiler (``numba.pycc``): ``legfoot_ros/core/kernels/_built*.so`` and its
stamp ``_built.json`` (the sources' and the CPU's fingerprints, each kernel's argument types; see
``core.kernels.compiled``). A kernel's own numba options (``error_model`` ...) hold in the built
module: each export is a forwarding function that calls the kernel as numba compiled it.

Nothing is done when the stamp is current (unless ``--force``). Needs numba, a C compiler and the
Python headers (what ``numba.pycc`` needs); takes about a minute and a half on 2 cores (the JIT
pass starts from an empty numba cache, :func:`clear_jit_cache`, and leaves it filled for the JIT
fallback).
"""

from __future__ import annotations

import os

os.environ["LEGFOOT_KERNELS"] = "jit"  # before any kernel module is imported: the build compiles them

import argparse  # noqa: E402
import io  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from contextlib import redirect_stderr, redirect_stdout  # noqa: E402
from importlib import import_module  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

from legfoot_ros.core.errors import LegfootError  # noqa: E402
from legfoot_ros.core.kernels.compiled import (  # noqa: E402
    BUILT_NAME,
    HERE,
    KERNEL_MODULES,
    STAMP_PATH,
    cpu_fingerprint,
    export_name,
    key_of,
    read_stamp,
    sources_fingerprint,
)


class KernelBuildError(LegfootError):
    """The kernels could not be built (names the stage or the compiler's complaint)."""


# ------------------------------------------------------------------------------ the workload
def _legfoot(argv: list[str]) -> None:
    """``legfoot ARGV`` in this process; a failure is an error of the build."""
    from legfoot_ros.cli import main

    status = main(argv)
    if status != 0:
        raise KernelBuildError(f"'legfoot {' '.join(argv)}' failed (exit {status})")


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
    _legfoot(["process", str(f["walk"]), "--static", str(f["static"]), "--markers", "legfoot_synthetic",
              "--out", str(tmp / "process_static")])
    _legfoot(["process", str(f["walk"]), "--markers", "legfoot_synthetic", "--out", str(tmp / "process")])


def _offline_demo(tmp: Path) -> None:
    _legfoot(["demo", "--offline", "--cycles", "1", "--out", str(tmp / "demo")])


def _subject(tmp: Path) -> Any:
    from legfoot_ros.outputs.process_outputs import read_subject

    path = tmp / "subject.yaml"
    if not path.exists():
        _legfoot(["calibrate", str(_inputs(tmp)["static"]), "--markers", "legfoot_synthetic", "--side", "right",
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


def _entries_stage(tmp: Path) -> None:
    """The kernels' Python entries that no command calls: the row kernels one at a time (the
    tests' second formulation of a frame), the batch driver angles, the rigid-segment guard, the
    compiled pieces the tests check one at a time (contact rule, Kabsch fit, LU) and the leg
    processor's contact rule for a foot on several plates."""
    import numpy as np

    from legfoot_ros.core import guards
    from legfoot_ros.core.kernels import rows
    from legfoot_ros.core.model import N_ANGLE_DRIVERS, N_COORDINATES
    from legfoot_ros.core.protocol import PROTOCOL_MARKERS

    from legfoot_ros.core.model import LegFootModel

    calibration = _subject(tmp)
    model = LegFootModel(calibration.anthropometry)
    q = model.q_reference.copy()
    m = model.n_equations
    weights, knee = np.zeros((3, 1 + 2 * N_ANGLE_DRIVERS)), np.zeros((3, 9))
    eye = np.eye(3)
    z3 = np.zeros(3)
    rows.frame_factors(np.zeros(N_ANGLE_DRIVERS), np.zeros(N_ANGLE_DRIVERS), np.zeros(N_ANGLE_DRIVERS), z3, z3.copy(),
                       z3.copy(), eye[0].copy(), eye[1].copy(), z3.copy(), z3.copy(), model._driver_args, weights, knee)
    rows.position(q, weights[0], knee[0], model._constraint_args, np.empty(m), np.empty((m, N_COORDINATES)))
    rows.velocity(q, weights[1], knee[1], model._constraint_args, np.empty(m))
    rows.acceleration(q, np.zeros(N_COORDINATES), weights, knee[2], model._constraint_args, np.empty(m))
    rows.reactions(q, np.zeros(m), model._reaction_args, np.empty((4, 3)), np.empty((4, 3)), np.empty(3), np.empty(3))
    model.driver_angles_raw(np.stack([q, q]))
    pose = calibration.reference_markers_m
    positions = {name: np.tile(np.asarray(pose[name], dtype=float).reshape(1, 3), (4, 1))
                 for name in PROTOCOL_MARKERS if name in pose}
    guards.rigid_segment_faults(positions, 100.0, reference_pose=pose, side="right")  # _subject calibrates the right leg
    # the compiled pieces the tests compare with numpy one at a time
    from legfoot_ros.core.contact import planted_frame
    from legfoot_ros.core.dynamics import _BODY_SLOTS
    from legfoot_ros.core.kernels import solve

    z = np.zeros(3)
    planted_frame(z, z.copy(), z.copy(), 0.1, 0.01)
    square = np.array([[0.0, 0, 0], [0.1, 0, 0], [0.0, 0.1, 0], [0.0, 0, 0.1]])
    guards._kabsch_predict(square, square.copy(), 4, 0, np.empty(3))
    rows.external_force(q, _BODY_SLOTS[next(iter(_BODY_SLOTS))], z, z.copy(), z.copy(), np.zeros(N_COORDINATES))
    a = np.eye(4) + 0.1
    piv = np.empty(4, dtype=np.intp)
    solve.lu_factor(a, piv)
    compact = np.empty(5, dtype=np.intp), np.empty(16, dtype=np.intp), np.empty(16)
    solve.lu_compact(a, *compact)
    solve.lu_solve(piv, *compact, np.ones(4), np.empty(4))
    solve.lu_solve_transposed(piv, *compact, np.ones(4), np.empty(4))
    from legfoot_ros.core.dynamics import _frame_work

    jac = np.eye(m, N_COORDINATES) + 0.1 * model.jacobian_pattern
    static = _frame_work(model)[-1]
    piv = np.arange(N_COORDINATES, dtype=np.intp)
    solve.lu_analyse(piv, model.solve_args[-1], static)
    solve.lu_refactor(jac, model.solve_args[-1], static)
    # the leg processor's contact rule after it combined a foot's several plates (no sample walk has one)
    from legfoot_ros.core import leg

    leg._foot_contact(np.array([0.0, 0.0, 30.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0]), np.zeros((13, 3)), 20.0,
                      np.zeros(7, dtype=np.int64))


STAGES: tuple[tuple[str, Callable[[Path], None]], ...] = (
    ("legfoot process of a synthetic walk, with and without a static trial", _process),
    ("legfoot demo --offline", _offline_demo),
    ("the dynamics node's frames (fixed_lag, causal, prefiltered, controller)", _dynamics),
    ("the filter node's frames", _filter),
    ("the sources (capture file, recording, QTM plates)", _sources),
    ("the kernels' other Python entries", _entries_stage),
)
"""The build's workload: each stage takes a scratch directory. Every kernel Python calls must be
called here with the types the package calls it with (a kernel the build never saw called raises
``KernelNotBuiltError`` when called; the test suite runs on the built module)."""


def run_workload(say: Callable[[str], None]) -> None:
    """Run :data:`STAGES` (their own output shown only when one fails)."""
    with tempfile.TemporaryDirectory(prefix="legfoot-build-") as tmp:
        for label, stage in STAGES:
            t0 = time.perf_counter()
            out, err = io.StringIO(), io.StringIO()
            try:
                with redirect_stdout(out), redirect_stderr(err):
                    stage(Path(tmp))
            except Exception as exc:
                raise KernelBuildError(f"stage {label!r}: {type(exc).__name__}: {exc}"
                                       + (f"; its output: {err.getvalue().strip()[-2000:]}" if err.getvalue() else "")
                                       ) from exc
            say(f"  {label}: {time.perf_counter() - t0:.1f} s")


# ------------------------------------------------------------------------------ compiling
def _spec(t: Any) -> list[Any]:
    """The stamp's form of a numba type (what ``compiled._guarded`` checks a call against)."""
    import numpy as np
    from numba.core import types

    if isinstance(t, types.Array):
        return ["array", np.dtype(str(t.dtype)).str, t.ndim, t.layout, not t.mutable]
    if isinstance(t, types.BaseTuple):
        return ["tuple", [_spec(x) for x in t.types]]
    if isinstance(t, types.Boolean):
        return ["bool"]
    if isinstance(t, types.Integer):
        return ["int"]
    if isinstance(t, types.Float):
        return ["float"]
    raise TypeError(f"a kernel argument of numba type {t} cannot be built ahead of time")


def _forwarder(dispatcher: Any, n: int) -> Any:
    """A function of ``n`` arguments that calls ``dispatcher`` (compiled with its own options)."""
    names = ", ".join(f"a{i}" for i in range(n))
    scope: dict[str, Any] = {"kernel": dispatcher}
    exec(f"def forward({names}):\n    return kernel({names})\n", scope)  # noqa: S102 - generated, fixed text
    return scope["forward"]


def clear_jit_cache() -> int:
    """Delete numba's cache files of the kernel modules (beside the sources, under
    ``$NUMBA_CACHE_DIR`` and numba's user cache); returns how many. numba checks only a cached
    function's own source file, so after an edit of a kernel another one calls, the caller's
    cached code would be stale: the build compiles its JIT pass from nothing."""
    from legfoot_ros.core.kernels.compiled import kernel_sources

    stems = {p.stem for p in kernel_sources()}
    roots = [p.parent / "__pycache__" for p in kernel_sources()]
    for extra in (os.environ.get("NUMBA_CACHE_DIR"), str(Path("~/.cache/numba").expanduser())):
        if extra and Path(extra).is_dir():
            roots += [d for d in Path(extra).rglob("*") if d.is_dir() and "legfoot_ros" in str(d)]
    removed = 0
    for root in set(roots):
        for path in root.glob("*.nb[ic]") if root.is_dir() else ():
            if path.name.split(".", 1)[0] in stems:
                path.unlink(missing_ok=True)
                removed += 1
    return removed


def build(*, force: bool = False, say: Callable[[str], None] = print) -> bool:
    """Build the module unless its stamp is current (or ``force``); True when it built. Raises
    :class:`KernelBuildError`."""
    if not force and read_stamp()[0] is not None:
        return False
    t0 = time.perf_counter()
    fingerprint = sources_fingerprint()
    say("building the numerical kernels ahead of time (once after installing or editing a kernel; "
        "a minute and a half on 2 cores) ...")
    clear_jit_cache()
    run_workload(say)
    from numba.core.registry import CPUDispatcher
    from numba.pycc import CC

    cc = CC(BUILT_NAME)
    cc.output_dir = str(HERE)
    cc.verbose = False
    cc.target_cpu = "host"  # as numba's JIT: this CPU's instructions (the stamp names the CPU)
    exports: dict[str, list[list[Any]]] = {}
    for rel in KERNEL_MODULES:
        module = import_module(f"legfoot_ros.{rel}")
        for value in vars(module).values():
            if not (isinstance(value, CPUDispatcher) and value.__module__ == module.__name__):
                continue
            if value.targetoptions.get("inline") == "always":
                continue  # only ever part of its callers
            key = key_of(value.py_func)
            specs: list[list[Any]] = []
            for args in value.signatures:
                signature = value.overloads[args].signature
                try:
                    spec = [_spec(t) for t in signature.args]
                except TypeError:
                    continue  # a type only other kernels pass (e.g. a NamedTuple of tables)
                cc.export(export_name(key, len(specs)), signature)(_forwarder(value, len(signature.args)))
                specs.append(spec)
            if specs:
                exports[key] = specs
    t1 = time.perf_counter()
    try:
        with redirect_stdout(io.StringIO()):
            cc.compile()
    except Exception as exc:  # the C compiler or linker (distutils errors), numba's lowering
        raise KernelBuildError(f"numba.pycc: {type(exc).__name__}: {exc}") from exc
    from importlib.metadata import version

    stamp = {"sources": fingerprint, "cpu": cpu_fingerprint(), "numba": version("numba"), "numpy": version("numpy"),
             "python": sys.version.split()[0], "exports": exports,
             "seconds": {"workload": round(t1 - t0, 1), "compile": round(time.perf_counter() - t1, 1)},
             "built": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    tmp_stamp = STAMP_PATH.with_name(f".{STAMP_PATH.name}.{os.getpid()}")
    tmp_stamp.write_text(json.dumps(stamp, indent=1) + "\n", encoding="utf-8")
    os.replace(tmp_stamp, STAMP_PATH)
    say(f"kernels built in {time.perf_counter() - t0:.0f} s: {sum(map(len, exports.values()))} entries of "
        f"{len(exports)} kernels in {HERE / BUILT_NAME}")
    return True


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m legfoot_ros.cli.build_kernels",
                                     description="Build the numerical kernels ahead of time (numba.pycc).")
    parser.add_argument("--force", action="store_true", help="build even when the stamp is current")
    parser.add_argument("--check", action="store_true",
                        help="only say whether the built kernels are current (exit 0) or not (exit 1)")
    parser.add_argument("--quiet", action="store_true", help="print nothing when there is nothing to do")
    parser.add_argument("--prog", default="legfoot compile-kernels", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    stamp, why = read_stamp()
    if args.check:
        if not args.quiet or stamp is None:
            print(f"{args.prog}: " + (f"built ({HERE / BUILT_NAME})" if stamp is not None else f"not built: {why}"))
        return 0 if stamp is not None else 1
    if stamp is not None and not args.force:
        if not args.quiet:
            print(f"{args.prog}: built already ({HERE / BUILT_NAME})")
        return 0
    try:
        build(force=True, say=lambda text: print(f"{args.prog}: {text}", file=sys.stderr, flush=True))
    except KernelBuildError as exc:
        print(f"{args.prog}: error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
