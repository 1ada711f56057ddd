"""The compiled kernels' cache step (``legfoot compile-kernels``, ``kernel_cache``): which modules
hold kernels, where numba puts their cache, and the stamp that makes a second run do nothing.
No kernel is compiled here: the workload is replaced by a stand-in."""

from __future__ import annotations

import ast
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from legfoot_ros.cli import kernel_cache
from legfoot_ros.core.kernels import cache
from legfoot_ros.cli import main

PACKAGE = Path(cache.PACKAGE_DIR).resolve()


def _imports_numba(path: Path) -> bool:
    text = path.read_text(encoding="utf-8")
    if "numba" not in text:
        return False
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "numba":
            return True
        if isinstance(node, ast.Import) and any(a.name.split(".")[0] == "numba" for a in node.names):
            return True
    return False


def test_the_kernel_modules_are_every_module_that_imports_numba():
    """KERNEL_MODULES (whose sources the stamp hashes and whose cache files a stale stamp deletes)
    are exactly the package's modules that import numba, apart from the cache module and the
    compile step, which count the kernels."""
    found = {".".join(p.relative_to(PACKAGE).with_suffix("").parts) for p in PACKAGE.rglob("*.py")
             if _imports_numba(p)}
    counters = {".".join(Path(m.__file__).resolve().relative_to(PACKAGE).with_suffix("").parts) for m in (cache, kernel_cache)}
    assert found - counters == set(cache.KERNEL_MODULES)
    assert all(p.is_file() for p in cache.kernel_sources())


def test_the_cache_directory_is_the_one_numba_uses(tmp_path):
    """``cache_dir_of`` follows numba's locators: __pycache__ beside the source here, and
    $NUMBA_CACHE_DIR/<folder>_<sha1 of the folder> when that is set (numba reads it at import, so
    the second case runs in a fresh interpreter)."""
    from legfoot_ros.core.kernels import rows
    from legfoot_ros.core import leg

    for kernel, module in ((rows.position, rows), (leg._plate_input, leg)):
        assert Path(kernel._cache._cache_path) == cache.cache_dir_of(Path(module.__file__))
    code = ("from pathlib import Path; from legfoot_ros.core.kernels import cache, rows; "
            "print(rows.position._cache._cache_path); print(cache.cache_dir())")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "nc")}
    numba_says, ours = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                      check=True).stdout.split()
    assert numba_says == ours and Path(ours).parent == tmp_path / "nc"


def test_the_check_imports_neither_numba_nor_numpy():
    """The cheap check that ./dev runs before every command (``python -m legfoot_ros.core.kernels.cache``):
    it hashes a few source files and reads the stamp, without importing numba or numpy."""
    code = ("import sys, runpy; sys.argv = ['cache']\n"
            "try:\n    runpy.run_module('legfoot_ros.core.kernels.cache', run_name='__main__')\n"
            "except SystemExit:\n    pass\n"
            "print(sorted(m for m in ('numba', 'numpy', 'llvmlite') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


@pytest.fixture
def package_copy(tmp_path, monkeypatch):
    """The kernel and workload sources copied to a scratch package directory that kernel_cache
    looks at (its cache in the copy's __pycache__), and a stand-in workload that counts its runs."""
    for rel in [*(str(p.relative_to(PACKAGE)) for p in cache.kernel_sources()), *cache.WORKLOAD_FILES]:
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(PACKAGE / rel, tmp_path / rel)
    monkeypatch.setattr(cache, "PACKAGE_DIR", tmp_path)
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    runs: list[Path] = []
    monkeypatch.setattr(kernel_cache, "COMPILE_STAGES", (("stand-in", runs.append),))
    return tmp_path, runs


def test_a_second_compile_does_nothing_and_a_change_is_noticed(package_copy, monkeypatch):
    """No stamp: the workload runs and the stamp is written; then the check says compiled and a
    second compile runs nothing. A changed workload file runs the workload again and keeps the
    cache; an edited kernel source or another numba version makes the stamp stale and deletes
    the package's cache files (the callers of an edited kernel would be stale), not others."""
    root, runs = package_copy
    where = root / "core" / "kernels" / "__pycache__"
    assert cache.cache_dir() == where and cache.state() == "missing"
    report = kernel_cache.compile_kernels()
    assert not report.already and len(runs) == 1 and cache.state() == "compiled" and cache.compiled()
    stamp = json.loads((where / cache.STAMP_NAME).read_text())
    assert stamp["fingerprint"] == cache.fingerprint()
    assert kernel_cache.compile_kernels().already and len(runs) == 1

    cached = [where / "rows.position-190.py312.nbi", where / "rows.position-190.py312.1.nbc"]
    other = where / "rows.cpython-312.pyc"
    for p in (*cached, other):
        p.write_bytes(b"x")
    (root / "core/warm_up.py").write_text((root / "core/warm_up.py").read_text() + "\n# changed\n")
    assert cache.state() == "workload"
    report = kernel_cache.compile_kernels()
    assert len(runs) == 2 and report.removed == 0 and all(p.exists() for p in cached)
    assert cache.compiled()

    geometry = root / "core" / "kernels" / "geometry.py"
    geometry.write_text(geometry.read_text() + "\n# edited\n")
    assert cache.state() == "stale"
    report = kernel_cache.compile_kernels()
    assert len(runs) == 3 and not any(p.exists() for p in cached) and other.exists() and cache.compiled()

    real = cache._version
    monkeypatch.setattr(cache, "_version", lambda dist: "0.0" if dist == "numba" else real(dist))
    assert cache.state() == "stale"


def test_compile_kernels_command(package_copy, capsys):
    """``legfoot compile-kernels --check`` exits 1 before and 0 after a compile, which prints its
    progress on stderr; a second run with --quiet prints nothing."""
    _, runs = package_copy
    assert main(["compile-kernels", "--check"]) == 1
    assert "not compiled" in capsys.readouterr().out
    assert main(["compile-kernels"]) == 0
    err = capsys.readouterr().err
    assert "compiling the numerical kernels" in err and "[1/1] stand-in" in err and len(runs) == 1
    assert main(["compile-kernels", "--quiet"]) == 0 and len(runs) == 1
    assert capsys.readouterr() == ("", "")
    assert main(["compile-kernels", "--check"]) == 0
