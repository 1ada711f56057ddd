"""setuptools build for the legfoot_ros ament_python package.

Works for `colcon build` (ROS 2 workspace) and `pip install -e .` (the .venv
made by ./dev). Runtime dependencies are not listed in install_requires: in a
ROS workspace they come from rosdep (package.xml), in the venv from the pinned
requirements.txt.
"""
import os
import re
import shutil
import subprocess
import sys
from glob import glob

from setuptools import find_packages, setup
from setuptools.command.build_py import build_py
from setuptools.command.develop import develop

package_name = 'legfoot_ros'
here = os.path.dirname(os.path.abspath(__file__))


def read_version():
    """Single source of truth: legfoot_ros/__init__.py (package.xml is checked against it)."""
    with open(os.path.join(here, package_name, '__init__.py'), encoding='utf-8') as f:
        match = re.search(r'^__version__\s*=\s*[\'"]([^\'"]+)[\'"]', f.read(), re.M)
    if not match:
        raise RuntimeError('no __version__ in legfoot_ros/__init__.py')
    return match.group(1)


def files_in(directory):
    """Regular files directly in `directory` (relative paths, as data_files wants)."""
    return sorted(p for p in glob(os.path.join(directory, '*')) if os.path.isfile(p))


KERNELS = os.path.join(package_name, 'core', 'kernels')


def build_kernels():
    """The kernels built in the source tree (nothing when its build is current); the built files,
    or [] with a warning when they could not be built (legfoot then compiles them with numba)."""
    if os.environ.get('LEGFOOT_SKIP_KERNEL_BUILD') == '1':
        return []
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([here, os.environ.get('PYTHONPATH', '')]).rstrip(os.pathsep))
    done = subprocess.run([sys.executable, '-m', 'legfoot_ros.cli.build_kernels'], cwd=here, env=env)
    built = [p for p in glob(os.path.join(here, KERNELS, '_built*')) if os.path.isfile(p)]
    if done.returncode != 0 or not built:
        print('warning: the numerical kernels were not built ahead of time (see above); legfoot will compile '
              'them with numba at run time', file=sys.stderr)
        return []
    return built


class build_py_with_kernels(build_py):
    """build_py, then the numerical kernels built ahead of time (legfoot_ros.cli.build_kernels,
    numba's AOT compiler: a minute or two the first time; nothing when the source tree's build is
    current) and the built module copied into the build. A failed kernel build is a warning: the
    package then compiles its kernels with numba at run time (and says so)."""

    def run(self):
        super().run()
        built = build_kernels()
        target = os.path.join(self.build_lib, KERNELS)
        if built:
            os.makedirs(target, exist_ok=True)
        for path in built:
            shutil.copy2(path, target)


class develop_with_kernels(develop):
    """develop (colcon build --symlink-install, setup.py develop), then the kernels built in the
    source tree the develop install points at."""

    def run(self):
        super().run()
        build_kernels()


setup(
    name=package_name,
    version=read_version(),
    packages=find_packages(exclude=['test', 'test.*', 'benchmarks', 'benchmarks.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', files_in('launch')),
        ('share/' + package_name + '/config', files_in('config')),
        ('share/' + package_name + '/config/markers', files_in(os.path.join('config', 'markers'))),
        ('share/' + package_name + '/bags', files_in('bags')),
        ('share/' + package_name + '/bags/synthetic_walk', files_in(os.path.join('bags', 'synthetic_walk'))),
    ],
    cmdclass={'build_py': build_py_with_kernels, 'develop': develop_with_kernels},
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='legfoot_ros developers',
    maintainer_email='dev@legfoot-ros.invalid',
    description='Streaming 13-DOF leg-and-foot inverse dynamics for gait analysis on ROS 2 Jazzy.',
    license='Apache-2.0',
    python_requires='>=3.10',
    entry_points={
        'console_scripts': [
            'legfoot = legfoot_ros.cli:run',
            'legfoot_marker_source = legfoot_ros.nodes.marker_source:main',
            'legfoot_qtm_source = legfoot_ros.nodes.qtm_source:main',
            'legfoot_filter = legfoot_ros.nodes.filter:main',
            'legfoot_dynamics = legfoot_ros.nodes.dynamics:main',
            'legfoot_recorder = legfoot_ros.nodes.recorder:main',
            'legfoot_orthosis_controller = legfoot_ros.nodes.orthosis_controller:main',
            'marker_source = legfoot_ros.nodes.marker_source:main',
            'filter = legfoot_ros.nodes.filter:main',
            'dynamics = legfoot_ros.nodes.dynamics:main',
            'recorder = legfoot_ros.nodes.recorder:main',
        ],
    },
)
