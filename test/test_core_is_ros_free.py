"""legfoot_ros.core stays free of ROS, I/O libraries and the package's outer layers.

The numerical core is numpy/scipy only (see ARCHITECTURE): the nodes, the CLI and
the adapters import it, never the other way round."""
import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CORE = REPO / 'legfoot_ros' / 'core'

# Third-party modules the core must not import (top-level names).
FORBIDDEN_LIBS = {'rclpy', 'rosbags', 'rerun', 'mcap', 'ezc3d', 'qtm_rt'}
# Parts of this package that sit above the core.
FORBIDDEN_PKGS = ('legfoot_ros.adapters', 'legfoot_ros.nodes',
                  'legfoot_ros.pipeline', 'legfoot_ros.cli')


def _forbidden(name):
    if name.split('.')[0] in FORBIDDEN_LIBS:
        return True
    return any(name == p or name.startswith(p + '.') for p in FORBIDDEN_PKGS)


def _module_name(path):
    rel = path.relative_to(REPO).with_suffix('')
    parts = list(rel.parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


def _imported_names(path):
    """Absolute names of every module `path` imports: import/from-import statements
    (relative ones resolved) and importlib.import_module('...')/__import__('...')."""
    tree = ast.parse(path.read_text(encoding='utf-8'), filename=str(path))
    module = _module_name(path)
    is_pkg = path.name == '__init__.py'
    package_parts = module.split('.') if is_pkg else module.split('.')[:-1]
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package_parts[:len(package_parts) - (node.level - 1)]
                prefix = '.'.join(base + ([node.module] if node.module else []))
            else:
                prefix = node.module or ''
            names.append((node.lineno, prefix))
            # `from legfoot_ros import nodes` imports a forbidden subpackage too
            names += [(node.lineno, f'{prefix}.{a.name}') for a in node.names if a.name != '*']
        elif isinstance(node, ast.Call):
            func = node.func
            fname = func.attr if isinstance(func, ast.Attribute) else getattr(func, 'id', None)
            if fname in ('import_module', '__import__') and node.args \
                    and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str):
                names.append((node.lineno, node.args[0].value))
    return names


def _core_files():
    return sorted(CORE.rglob('*.py')) if CORE.is_dir() else []


def test_core_sources_import_nothing_forbidden():
    """No module under legfoot_ros/core/ imports rclpy, rosbags, rerun, mcap, ezc3d,
    qtm_rt, or legfoot_ros.adapters/nodes/pipeline/cli (checked statically with ast)."""
    files = _core_files()
    if not files:
        pytest.skip('legfoot_ros/core/ has no modules yet')
    offences = [f'{f.relative_to(REPO)}:{line}: imports {name}'
                for f in files for line, name in _imported_names(f) if _forbidden(name)]
    assert not offences, 'the core must stay ROS/IO-free:\n' + '\n'.join(offences)


def test_importing_core_loads_no_ros_or_io_modules():
    """Importing legfoot_ros.core and all its submodules in a fresh interpreter leaves
    none of rclpy/rosbags/rerun/mcap/ezc3d/qtm_rt, nor the package's adapters/nodes,
    in sys.modules (catches indirect imports the static check cannot see)."""
    if not _core_files():
        pytest.skip('legfoot_ros/core/ has no modules yet')
    probe = r'''
import importlib, json, pkgutil, sys
import legfoot_ros.core as core
for info in pkgutil.walk_packages(core.__path__, core.__name__ + '.'):
    importlib.import_module(info.name)
print(json.dumps(sorted(sys.modules)))
'''
    proc = subprocess.run([sys.executable, '-c', probe], cwd=REPO, stdin=subprocess.DEVNULL,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    loaded = json.loads(proc.stdout.strip().splitlines()[-1])
    bad = [m for m in loaded if _forbidden(m)]
    assert not bad, f'importing legfoot_ros.core pulled in: {bad}'


def test_import_checker_catches_forbidden_imports(tmp_path, monkeypatch):
    """The static checker itself flags absolute, relative, from-package and importlib
    imports of forbidden modules, and passes numpy/scipy/sibling-core imports."""
    pkg = tmp_path / 'legfoot_ros' / 'core'
    pkg.mkdir(parents=True)
    bad = pkg / 'bad.py'
    bad.write_text('import rclpy.node\nfrom ..adapters import c3d\nfrom legfoot_ros import nodes\n'
                   'from rerun import log\nimport importlib\nimportlib.import_module("mcap.reader")\n'
                   'from .. import cli\n')
    good = pkg / 'good.py'
    good.write_text('import numpy as np\nfrom scipy import signal\nfrom . import model\n'
                    'from .kinematics import solve\nfrom legfoot_ros.core.errors import X\n')
    monkeypatch.setattr(sys.modules[__name__], 'REPO', tmp_path)
    flagged = sorted({n for _, n in _imported_names(bad) if _forbidden(n)})
    assert flagged == ['legfoot_ros.adapters', 'legfoot_ros.adapters.c3d', 'legfoot_ros.cli',
                       'legfoot_ros.nodes', 'mcap.reader', 'rclpy.node', 'rerun', 'rerun.log']
    assert not [n for _, n in _imported_names(good) if _forbidden(n)]
