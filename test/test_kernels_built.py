"""The kernels built ahead of time (``core.kernels.compiled``, ``cli.build_kernels``): which modules
hold kernels, that a command runs on the built module without numba, that the built module gives
the JIT's results bit for bit, that a wrong argument type is an error and not a misread, that a
stale or missing build is named as such, and that a process then falls back to the JIT and says
so. The suite itself runs on the built module (``./dev test`` builds it), the arrays'
writeability checked too (``LEGFOOT_KERNELS_CHECK``)."""

from __future__ import annotations

import ast
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from legfoot_ros.core.kernels import compiled

PACKAGE = compiled.PACKAGE_DIR.resolve()
ROOT = PACKAGE.parent
BAGS = ROOT / "bags"


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("LEGFOOT_KERNELS", "LEGFOOT_KERNELS_CHECK")}
    return {**env, **extra}


def _uses(path: Path, module: str, name: str | None = None) -> bool:
    text = path.read_text(encoding="utf-8")
    if module.split(".")[-1] not in text:
        return False
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith(module):
            if name is None or any(a.name == name for a in node.names):
                return True
        if isinstance(node, ast.Import) and name is None and any(a.name.startswith(module) for a in node.names):
            return True
    return False


def test_the_kernel_modules_are_every_module_with_kernels_and_only_the_build_imports_numba():
    """KERNEL_MODULES (whose sources the stamp hashes) are the modules that import ``kernel``;
    numba is imported by no module but the fallback inside ``compiled`` and the build."""
    files = [p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts]
    rel = {str(p.relative_to(PACKAGE).with_suffix("")).replace(os.sep, "."): p for p in files}
    with_kernels = {m for m, p in rel.items() if _uses(p, "legfoot_ros.core.kernels.compiled", "kernel")}
    assert with_kernels == set(compiled.KERNEL_MODULES)
    assert {m for m, p in rel.items() if _uses(p, "numba")} == {"core.kernels.compiled", "cli.build_kernels"}


def test_the_built_module_is_current_here():
    """``./dev`` built it for these sources and this CPU: the suite runs on it."""
    stamp, why = compiled.read_stamp()
    assert stamp is not None, why
    assert compiled.mode() == "aot"


_PROCESS = """
import json, sys
from legfoot_ros.cli import main
status = main(["process", sys.argv[1], "--markers", "legfoot_synthetic", "--static", sys.argv[2],
               "--out", sys.argv[3], "--no-report", "--no-rrd", "--no-recording"])
from legfoot_ros.core.kernels import compiled
print(json.dumps({"status": status, "mode": compiled.mode(),
                  "jit_loaded": sorted(m for m in ("numba", "llvmlite") if m in sys.modules)}))
"""


def _process(out: Path, **env: str) -> dict:
    done = subprocess.run([sys.executable, "-c", _PROCESS, str(BAGS / "synthetic_walk.tsv"),
                           str(BAGS / "synthetic_static.tsv"), str(out)], capture_output=True, text=True,
                          env=_env(**env), timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return {**json.loads(done.stdout.strip().splitlines()[-1]), "stderr": done.stderr}


def test_a_command_on_the_built_module_loads_no_jit_and_equals_the_jit_bit_for_bit(tmp_path):
    """``legfoot process`` of the bundled walk: on the built module no numba nor llvmlite is
    imported; with ``LEGFOOT_KERNELS=jit`` (numba compiles the same sources) every output table
    is the same bytes."""
    built = _process(tmp_path / "built")
    jit = _process(tmp_path / "jit", LEGFOOT_KERNELS="jit")
    assert (built["status"], built["mode"], built["jit_loaded"]) == (0, "aot", [])
    assert (jit["status"], jit["mode"]) == (0, "jit") and "numba" in jit["jit_loaded"]
    tables = sorted(p.relative_to(tmp_path / "built") for p in (tmp_path / "built").rglob("*.csv"))
    assert len(tables) >= 2
    for rel in tables:
        assert (tmp_path / "built" / rel).read_bytes() == (tmp_path / "jit" / rel).read_bytes(), rel


def test_a_wrong_argument_type_is_an_error_naming_the_kernel_and_argument():
    """A built entry would misread a float32 or strided array (or crash): each call's types are
    checked as numba's dispatcher checks them, also for an object other than the one last
    checked at that place, in the checked-once mode the package runs in."""
    from legfoot_ros.core.kernels import geometry

    rot = np.tile(np.eye(3), (2, 1, 1))
    out = np.zeros((2, 4))
    geometry.quaternions_xyzw(rot, out)
    assert out.tolist() == [[0.0, 0.0, 0.0, 1.0]] * 2
    cases = {"2-d float64, got 2-d float32": np.zeros((2, 4), dtype=np.float32),
             "C-contiguous": np.zeros((2, 8))[:, ::2], "expected an array, got list": [[0.0] * 4] * 2,
             "expected 2-d float64, got 1-d": np.zeros(8)}
    for strict in (True, False):
        key = compiled.key_of(geometry.quaternions_xyzw)
        module = compiled._decide()["module"]
        guarded = compiled._guarded(key, [getattr(module, compiled.export_name(key, 0))],
                                    compiled._decide()["exports"][key], strict=strict)
        guarded(rot, out)  # the good pair remembered at each place
        for what, bad in cases.items():
            with pytest.raises(compiled.KernelArgumentError, match=rf"quaternions_xyzw .*argument 1: .*{what}"):
                guarded(rot, bad)
        with pytest.raises(TypeError, match=r"quaternions_xyzw\(\) missing 1 required positional argument"):
            guarded(rot)
    readonly = np.zeros((2, 4))
    readonly.flags.writeable = False
    with pytest.raises(compiled.KernelArgumentError, match="writeable"):
        geometry.quaternions_xyzw(rot, readonly)  # the suite's mode (LEGFOOT_KERNELS_CHECK) checks writeability


@pytest.fixture
def package_copy(tmp_path):
    """The package (sources and the built module) copied to a scratch directory."""
    shutil.copytree(PACKAGE, tmp_path / "legfoot_ros", ignore=shutil.ignore_patterns("__pycache__"))
    return tmp_path


_MODE = ("from legfoot_ros.core.kernels import compiled, geometry\n"
         "import sys; print(compiled.mode(), 'numba' in sys.modules)")


def _mode_in(copy: Path, **env: str) -> tuple[str, str]:
    done = subprocess.run([sys.executable, "-c", _MODE], capture_output=True, text=True, cwd=copy,
                          env=_env(PYTHONPATH=str(copy), **env), timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout.strip(), done.stderr.strip()


def test_a_stale_or_missing_build_is_not_used_and_the_reason_named(package_copy, monkeypatch):
    """The stamp of a build is current for the sources and CPU it was made for; a kernel source
    edited since the build, a build made on another CPU, no build: not current, each reason
    named (the stamp read in this process, pointed at the copy)."""
    kernels = package_copy / "legfoot_ros" / "core" / "kernels"
    monkeypatch.setattr(compiled, "PACKAGE_DIR", package_copy / "legfoot_ros")
    monkeypatch.setattr(compiled, "STAMP_PATH", kernels / "_built.json")
    stamp = json.loads(compiled.STAMP_PATH.read_text())
    assert compiled.read_stamp() == (stamp, "")
    compiled.STAMP_PATH.write_text(json.dumps({**stamp, "cpu": "0" * 16}))
    assert compiled.read_stamp() == (None, "the kernels were built on another CPU")
    compiled.STAMP_PATH.write_text(json.dumps(stamp))
    with open(kernels / "geometry.py", "a", encoding="utf-8") as f:
        f.write("\n# edited\n")
    assert compiled.read_stamp() == (None, "a kernel source changed since the kernels were built")
    for built in kernels.glob("_built*"):
        built.unlink()
    assert compiled.read_stamp() == (None, "the kernels are not built")


def test_a_process_without_a_current_build_falls_back_to_the_jit_and_says_so(package_copy):
    """A process on the copy as built: the built module, no numba. With a build made on another
    CPU: numba's JIT, and one line on stderr saying why and how to build. ``LEGFOOT_KERNELS=jit``
    asks for the JIT: no line."""
    stamp_path = package_copy / "legfoot_ros" / "core" / "kernels" / "_built.json"
    assert _mode_in(package_copy) == ("aot False", "")
    stamp = json.loads(stamp_path.read_text())
    stamp_path.write_text(json.dumps({**stamp, "cpu": "0" * 16}))
    out, err = _mode_in(package_copy)
    assert out == "jit True" and "built on another CPU" in err and "compile-kernels" in err, err
    assert len(err.splitlines()) == 1
    assert _mode_in(package_copy, LEGFOOT_KERNELS="jit") == ("jit True", "")


def test_compile_kernels_check_says_whether_they_are_built(package_copy):
    """``legfoot compile-kernels --check``: exit 0 and the module's path here; exit 1 and why in
    a copy without the built module (the check imports neither numba nor numpy)."""
    def check(where: Path) -> subprocess.CompletedProcess:
        code = ("import sys, runpy; sys.argv = ['b', '--check']\n"
                "try:\n    runpy.run_module('legfoot_ros.cli.build_kernels', run_name='__main__')\n"
                "except SystemExit as e:\n    code = e.code\n"
                "print(sorted(m for m in ('numba', 'numpy', 'llvmlite') if m in sys.modules)); sys.exit(code)")
        return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=where,
                              env=_env(PYTHONPATH=str(where)), timeout=120)
    here = check(ROOT)
    assert here.returncode == 0 and "built (" in here.stdout and here.stdout.strip().endswith("[]"), here
    for built in (package_copy / "legfoot_ros" / "core" / "kernels").glob("_built*"):
        built.unlink()
    copy = check(package_copy)
    assert copy.returncode == 1 and "not built: the kernels are not built" in copy.stdout, copy
    assert copy.stdout.strip().endswith("[]")
