"""Packaging tests: the package builds as a ROS 2 ament_python package with colcon,
its package.xml is valid, and the pip editable install puts `legfoot` on PATH."""
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import legfoot_ros

REPO = Path(__file__).resolve().parents[1]
PKG = 'legfoot_ros'
VENV_BIN = Path(sys.executable).parent

# What a ROS 2 workspace needs of the source tree (everything else, e.g. .venv,
# tests and benchmarks, stays out of the copy).
PACKAGE_ITEMS = ['package.xml', 'setup.py', 'setup.cfg', 'resource', PKG, 'config', 'bags', 'launch']

EXEC_DEPENDS = {'rclpy', 'sensor_msgs', 'geometry_msgs', 'std_msgs', 'diagnostic_msgs',
                'python3-numpy', 'python3-scipy', 'launch', 'launch_ros'}


def _clean_env(**extra):
    """This process's environment without ROS/colcon workspace variables and PYTHONPATH."""
    env = {k: v for k, v in os.environ.items()
           if k not in ('PYTHONPATH', 'AMENT_PREFIX_PATH', 'COLCON_PREFIX_PATH',
                        'CMAKE_PREFIX_PATH', 'COLCON_DEFAULTS_FILE')}
    env.update(extra)
    return env


def test_colcon_build_installs_an_importable_ament_package(tmp_path):
    """`colcon build` of a copy of the package in a fresh workspace succeeds; the install
    has every source module, the ament index marker, `lib/legfoot_ros/legfoot` (for `ros2 run`), the launch
    file in `share/legfoot_ros/launch` (for `ros2 launch`), and
    `import legfoot_ros` from a foreign cwd with only the install's site-packages on
    PYTHONPATH loads the installed copy, not the source tree, with its kernels built ahead of
    time (setup.py's build_py: the source tree's build is current, so it is copied)."""
    colcon = shutil.which('colcon', path=str(VENV_BIN)) or shutil.which('colcon')
    assert colcon, 'colcon not found: requirements-dev.txt must install colcon-core + colcon-ros'

    ws = tmp_path / 'ws'
    src = ws / 'src' / PKG
    src.mkdir(parents=True)
    ignore = shutil.ignore_patterns('__pycache__', '*.pyc', '*.egg-info')
    for item in PACKAGE_ITEMS:
        s = REPO / item
        assert s.exists(), f'{item} missing from the repository'
        if s.is_dir():
            shutil.copytree(s, src / item, ignore=ignore)
        else:
            shutil.copy2(s, src / item)

    env = _clean_env(COLCON_HOME=str(tmp_path / 'colcon_home'), CI='true')
    proc = subprocess.run(
        [colcon, '--log-base', 'log', 'build', '--base-paths', 'src',
         '--event-handlers', 'console_direct-'],
        cwd=ws, env=env, stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=120)
    if proc.returncode != 0:
        # console_direct- keeps the build's own output in the log; show it on failure
        logs = sorted((ws / 'log').glob(f'latest_build/{PKG}/stdout_stderr.log'))
        detail = logs[0].read_text() if logs else ''
        raise AssertionError(f'colcon build failed:\n{proc.stdout}\n{proc.stderr}\n{detail}')

    install = ws / 'install' / PKG
    marker = install / 'share/ament_index/resource_index/packages' / PKG
    assert marker.is_file(), f'ament index marker missing:\n{proc.stdout}'
    assert (install / 'share' / PKG / 'package.xml').is_file()
    assert (install / 'share' / PKG / 'launch' / 'legfoot.launch.py').is_file(), 'launch file not installed'
    script = install / 'lib' / PKG / 'legfoot'
    assert script.is_file(), 'console script not in lib/legfoot_ros (setup.cfg [install])'

    inits = list((install / 'lib').glob(f'python3*/site-packages/{PKG}/__init__.py'))
    assert len(inits) == 1, f'expected one installed {PKG}/__init__.py, found {inits}'
    site = inits[0].parent.parent

    # every source module must reach the install (a subpackage without __init__.py
    # is silently left out by find_packages)
    source_modules = {p.relative_to(REPO).as_posix() for p in (REPO / PKG).rglob('*.py')
                      if '__pycache__' not in p.parts}
    installed_modules = {p.relative_to(site).as_posix() for p in (site / PKG).rglob('*.py')}
    missing = sorted(source_modules - installed_modules)
    assert not missing, (f'not installed by colcon (does every package folder have an '
                         f'__init__.py?): {missing}')

    elsewhere = tmp_path / 'elsewhere'
    elsewhere.mkdir()
    code = ('import sys, legfoot_ros; from legfoot_ros.core.kernels import compiled; import legfoot_ros.core.leg; '
            'print(compiled.mode(), "numba" in sys.modules, compiled.jit_reason() or "-"); print(legfoot_ros.__file__)')
    probe = subprocess.run(
        [sys.executable, '-c', code],
        cwd=elsewhere, env=_clean_env(PYTHONPATH=str(site)),
        stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=60)
    assert probe.returncode == 0, probe.stderr
    loaded = Path(probe.stdout.strip().splitlines()[-1]).resolve()
    assert loaded.is_relative_to(site.resolve()), f'imported {loaded}, not from {site}'
    # the build installed the kernels built ahead of time (setup.py build_py): no numba when they load
    assert probe.stdout.strip().splitlines()[-2] == 'aot False -', probe.stdout + probe.stderr


def test_package_xml_is_valid_format3_with_dependencies():
    """package.xml parses (ElementTree and catkin_pkg, which colcon/rosdep use), is format 3,
    is named legfoot_ros, builds as ament_python, names the runtime/test dependencies,
    and its version equals legfoot_ros.__version__."""
    path = REPO / 'package.xml'
    root = ET.parse(path).getroot()
    assert root.tag == 'package' and root.get('format') == '3'
    assert root.findtext('name') == PKG
    assert root.findtext('version') == legfoot_ros.__version__
    assert root.findtext('license') == 'Apache-2.0'
    assert root.find('maintainer').get('email')
    assert root.findtext('export/build_type') == 'ament_python'
    exec_deps = {e.text for e in root.findall('exec_depend')}
    assert EXEC_DEPENDS <= exec_deps, f'missing exec_depend: {EXEC_DEPENDS - exec_deps}'
    assert 'python3-pytest' in {e.text for e in root.findall('test_depend')}

    from catkin_pkg.package import parse_package
    pkg = parse_package(str(path))
    pkg.validate()
    assert pkg.package_format == 3
    assert pkg.version == legfoot_ros.__version__


def test_pip_editable_install_puts_legfoot_on_venv_path():
    """`pip install -e .` (done by ./dev) places the `legfoot` console script in the
    venv's bin/ despite setup.cfg sending setup.py-install scripts to lib/legfoot_ros."""
    script = VENV_BIN / 'legfoot'
    assert script.is_file(), f'{script} missing: run ./dev (pip install -e .)'
    text = script.read_text()
    assert 'legfoot_ros.cli' in text
