"""The package's layers import one way, and no module imports itself round a circle.

docs/architecture.md draws the layers: ``core`` (numpy, scipy, numba: the model, filters,
kinematics, dynamics, a whole trial) at the bottom; ``wire`` (the topic contract and the CDR
codec); ``files`` and ``recordings`` (what is read and written to disk); ``qtm`` (the capture
system's protocol) and ``outputs`` (what ``process`` writes); ``nodes`` (the only rclpy code
besides the runner's watch); ``run`` (a graph started, watched, stopped); ``cli`` on top. Each
layer may import only the layers this test lists for it, and only the third-party libraries its
concern needs. Checked statically with ``ast`` over every import statement (``TYPE_CHECKING``
blocks aside: they do not run), ``importlib.import_module('...')`` included, and, for the core,
by importing it in a fresh interpreter.
"""
from __future__ import annotations

import ast
import functools
import json
import subprocess
import sys
from pathlib import Path


REPO = Path(__file__).resolve().parents[1]
PACKAGE = "legfoot_ros"

LAYERS: dict[str, set[str]] = {
    "core": set(),
    "wire": {"core"},
    "files": {"core", "wire", "recordings"},
    "recordings": {"core", "wire", "files"},
    "qtm": {"core", "wire", "files", "recordings"},
    "outputs": {"core", "wire", "files", "recordings"},
    "nodes": {"core", "wire", "files", "recordings", "qtm", "outputs"},
    "run": {"core", "wire", "files", "recordings", "qtm", "outputs", "nodes"},
    "cli": {"core", "wire", "files", "recordings", "qtm", "outputs", "nodes", "run"},
}
"""The package's own layers each layer may import (the package's ``__init__``, its version, any)."""

ROS_AND_IO = {"rclpy", "rosbags", "rerun", "mcap", "ezc3d", "qtm_rt", "rosidl_runtime_py", "builtin_interfaces",
              "std_msgs", "sensor_msgs", "geometry_msgs", "diagnostic_msgs", "visualization_msgs", "rcl_interfaces"}
FORBIDDEN_LIBS: dict[str, set[str]] = {
    "core": ROS_AND_IO | {"yaml", "matplotlib"},
    "wire": ROS_AND_IO,
    "files": ROS_AND_IO - {"ezc3d", "rosbags", "mcap"},
    "recordings": ROS_AND_IO - {"rosbags", "mcap"},
    "qtm": ROS_AND_IO - {"qtm_rt"},
    "outputs": ROS_AND_IO - {"rerun", "rosbags", "mcap", "ezc3d"},
}
"""Third-party libraries a layer must not import: rclpy and the message packages only in
``nodes`` (and ``run``/``cli`` above them)."""


def module_name(path: Path, repo: Path = REPO) -> str:
    parts = list(path.relative_to(repo).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for sub in node.body:
                skip.update(id(n) for n in ast.walk(sub))
    return skip


def imported_names(path: Path, repo: Path = REPO) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import ``path`` runs: import/from-import statements
    (relative ones resolved, ``from pkg import sub`` as ``pkg.sub`` too) and
    ``importlib.import_module('...')``/``__import__('...')`` with a literal name. Parsed once per
    version of the file (the layering and the circle checks read every module)."""
    return list(_imported_names(path, repo, path.stat().st_mtime_ns))


@functools.lru_cache(maxsize=None)
def _imported_names(path: Path, repo: Path, _version: int) -> tuple[tuple[int, str], ...]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    module = module_name(path, repo)
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    skip = _type_checking_nodes(tree)
    names: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            names += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.module == "__future__":
                continue
            if node.level:
                base = package[: len(package) - (node.level - 1)]
                prefix = ".".join(base + ([node.module] if node.module else []))
            else:
                prefix = node.module or ""
            names.append((node.lineno, prefix))
            names += [(node.lineno, f"{prefix}.{a.name}") for a in node.names if a.name != "*"]
        elif isinstance(node, ast.Call):
            func = node.func
            fname = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
            if fname in ("import_module", "__import__") and node.args \
                    and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str):
                names.append((node.lineno, node.args[0].value))
    return tuple(names)


def modules(repo: Path = REPO) -> dict[str, Path]:
    return {module_name(p, repo): p for p in sorted((repo / PACKAGE).rglob("*.py"))}


def layer_of(name: str) -> str | None:
    parts = name.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == PACKAGE else None


def _own(name: str, known: dict[str, Path]) -> str | None:
    """The package module an imported name refers to (``pkg.mod.attr`` -> ``pkg.mod``)."""
    while name and name not in known:
        name = name.rpartition(".")[0]
    return name or None


def layering_offences(repo: Path = REPO) -> list[str]:
    known = modules(repo)
    out = []
    for name, path in known.items():
        layer = layer_of(name)
        if layer is None:
            continue
        for line, imported in imported_names(path, repo):
            top = imported.split(".")[0]
            where = f"{path.relative_to(repo)}:{line}"
            if top in FORBIDDEN_LIBS.get(layer, set()):
                out.append(f"{where}: {layer} imports {imported}")
            if top != PACKAGE:
                continue
            target = layer_of(_own(imported, known) or PACKAGE)
            if target is None or target == layer:
                continue
            if target in LAYERS and target not in LAYERS[layer]:
                out.append(f"{where}: {layer} imports {imported} (layer {target})")
            elif target not in LAYERS:
                out.append(f"{where}: {imported} is in no layer")
    return out


def import_cycles(repo: Path = REPO) -> list[list[str]]:
    """Strongly connected groups (more than one module) of the module import graph."""
    known = modules(repo)
    # a module's own packages are imported before it in any case (their __init__ runs first): an
    # edge to one of them (`from legfoot_ros.cli import replay` in cli.commands) is not a dependency
    graph = {n: {m for _, i in imported_names(p, repo) if (m := _own(i, known)) and m != n
                 and not n.startswith(m + ".")}
             for n, p in known.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    groups: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                groups.append(sorted(group))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10 * len(graph) + 100))
    for v in graph:
        if v not in index:
            visit(v)
    return groups


def test_every_module_is_in_a_layer():
    """The package is its layers' subpackages plus its ``__init__`` (the version)."""
    stray = [n for n in modules() if n != PACKAGE and layer_of(n) not in LAYERS]
    assert not stray, f"modules outside the layers of docs/architecture.md: {stray}"


def test_layers_import_one_way():
    offences = layering_offences()
    assert not offences, "imports against the layers:\n" + "\n".join(offences)


def test_no_import_circles():
    cycles = import_cycles()
    assert not cycles, "modules that import each other round a circle:\n" + "\n".join(" <-> ".join(c) for c in cycles)


def test_importing_the_core_loads_no_ros_io_or_outer_layer():
    """Importing legfoot_ros.core and all its submodules in a fresh interpreter leaves none of
    the ROS and I/O libraries nor any outer layer in sys.modules (indirect imports included)."""
    probe = r'''
import importlib, json, pkgutil, sys
import legfoot_ros.core as core
for info in pkgutil.walk_packages(core.__path__, core.__name__ + '.'):
    importlib.import_module(info.name)
print(json.dumps(sorted(sys.modules)))
'''
    proc = subprocess.run([sys.executable, "-c", probe], cwd=REPO, stdin=subprocess.DEVNULL,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    loaded = json.loads(proc.stdout.strip().splitlines()[-1])
    bad = [m for m in loaded if m.split(".")[0] in ROS_AND_IO  # (numba itself imports yaml)
           or (layer_of(m) not in (None, "core"))]
    assert not bad, f"importing legfoot_ros.core pulled in: {bad}"


def test_the_checks_catch_what_they_are_for(tmp_path):
    """On a made-up package: an upward import, a forbidden library (plain, relative, from-package,
    importlib) and a two-module circle are each found; a TYPE_CHECKING import and a downward
    import are not."""
    root = tmp_path / PACKAGE
    for sub in ("core", "files", "nodes"):
        (root / sub).mkdir(parents=True)
        (root / sub / "__init__.py").write_text("")
    (root / "__init__.py").write_text("")
    (root / "core" / "bad.py").write_text(
        "import rclpy.node\nfrom ..files import c3d\nfrom legfoot_ros import nodes\nimport importlib\n"
        "importlib.import_module('mcap.reader')\nfrom typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from legfoot_ros.nodes import x\n")
    (root / "files" / "c3d.py").write_text("from legfoot_ros.core import model\nfrom . import readers\n")
    (root / "files" / "readers.py").write_text("from legfoot_ros.files import c3d\n")
    (root / "core" / "model.py").write_text("import numpy\n")
    offences = layering_offences(tmp_path)
    assert sorted(o.split(": ", 1)[1] for o in offences) == [
        "core imports legfoot_ros.files (layer files)", "core imports legfoot_ros.files.c3d (layer files)",
        "core imports legfoot_ros.nodes (layer nodes)", "core imports mcap.reader", "core imports rclpy.node"]
    cycles = import_cycles(tmp_path)
    assert ["legfoot_ros.files.c3d", "legfoot_ros.files.readers"] in cycles
