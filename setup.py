"""setuptools build for the legfoot_ros ament_python package.

Works for `colcon build` (ROS 2 workspace) and `pip install -e .` (the .venv
made by ./dev). Runtime dependencies are not listed in install_requires: in a
ROS workspace they come from rosdep (package.xml), in the venv from the pinned
requirements.txt.
"""
import os
import re
from glob import glob

from setuptools import find_packages, setup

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
