"""Shared fixtures: scaled subjects and an analytic manufactured motion with exact derivatives."""

from __future__ import annotations

import os

# the kernels built ahead of time check their arguments' writeability too, here and in the
# processes the tests start (core.kernels.compiled: a read-only array given to a kernel is an error)
os.environ["LEGFOOT_KERNELS_CHECK"] = "1"

from typing import NamedTuple  # noqa: E402

import numpy as np
import pytest

from legfoot_ros.core import DriverSample, LegFootModel, scale_subject


def rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues rotation matrix about a unit axis."""
    a = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * k @ k


class ManufacturedMotion:
    """Smooth analytic trajectories of all 13 DOF: seven joint angles (sums of sines) and a knee
    frame that translates and rotates about a fixed lab axis, with exact derivatives."""

    amp = np.array([0.35, 0.12, 0.06, 0.09, 0.45, 0.18, 0.12])
    freq = np.array([5.0, 6.0, 7.0, 3.0, 4.0, 5.5, 6.5])
    phase = np.arange(7.0)
    axis = np.array([0.3, 0.9, 0.2]) / np.linalg.norm([0.3, 0.9, 0.2])

    def __call__(self, t: float) -> DriverSample:
        a, w, p = self.amp, self.freq, self.phase
        ang = a * np.sin(w * t + p) + 0.05
        angd = a * w * np.cos(w * t + p)
        angdd = -a * w * w * np.sin(w * t + p)
        kp = np.array([0.4 * t, 0.02 * np.sin(3 * t), 0.5 + 0.03 * np.cos(4 * t)])
        kv = np.array([0.4, 0.06 * np.cos(3 * t), -0.12 * np.sin(4 * t)])
        ka = np.array([0.0, -0.18 * np.sin(3 * t), -0.48 * np.cos(4 * t)])
        th, thd, thdd = 0.5 * np.sin(2 * t), np.cos(2 * t), -2 * np.sin(2 * t)
        r = rotation(self.axis, th) @ rotation([0.0, 0.0, 1.0], 0.3)
        return DriverSample(ang, angd, angdd, kp, kv, ka, r[:, 0].copy(), r[:, 1].copy(),
                            self.axis * thd, self.axis * thdd)


@pytest.fixture(scope="session")
def synthetic_subject(tmp_path_factory):
    """The bundled synthetic subject's right leg calibrated from its static trial (``legfoot
    calibrate bags/synthetic_static.tsv``): its subject.yaml, once per test process."""
    from pathlib import Path

    from legfoot_ros.cli import main

    bags = Path(__file__).resolve().parents[1] / "bags"
    path = tmp_path_factory.mktemp("synthetic_subject") / "subject.yaml"
    assert main(["calibrate", str(bags / "synthetic_static.tsv"), "--markers", "legfoot_synthetic", "--side",
                 "right", "--out", str(path)]) == 0
    return path


@pytest.fixture(scope="session", autouse=True)
def _claims_of_this_worker(tmp_path_factory):
    """The domain claims (``run.claim``) of this test process's runs, and of the runs it starts, in
    a directory of its own: a worker's runs never meet another worker's claims (each worker has
    domains of its own, ``support.DOMAIN_IDS``), nor the claims of a user's runs on this machine."""
    import os

    from legfoot_ros.run.claim import CLAIM_DIR_ENV

    path = tmp_path_factory.getbasetemp() / "claims"
    old = os.environ.get(CLAIM_DIR_ENV)
    os.environ[CLAIM_DIR_ENV] = str(path)
    yield path
    if old is None:
        os.environ.pop(CLAIM_DIR_ENV, None)
    else:
        os.environ[CLAIM_DIR_ENV] = old


GRAPH_GROUPS = (("test_live_graph", "test_multihost", "test_qtm", "test_reliability_faults"), ())
"""The graph tests' two pytest-xdist groups (modules by name; the rest in the second), of about
the same length (60-85 s each on the 2-core VM): the live and multi-host graphs and the run of
faults (a second run refused, the recorder killed, the dynamics node stopped) on one worker, the
replays, the full disk, the launcher and the signals on another."""


LONGEST_FIRST = (
    "test_core_restart", "test_core_forceplates", "test_cli_process", "test_pipeline_memory", "test_outputs_report",
    "test_kernels_built", "test_core_guards", "test_exports", "test_layers", "test_synth", "test_file_events",
    "test_core_filters")
"""The modules that take longest (``--durations=0`` summed per module, 2026-12-25), collected
first after the graph tests: the workers take the groups in collection order, so a long one
taken last is the tail of the run. Only the order changes; a module not listed keeps its place
after these."""


def pytest_collection_modifyitems(config, items):
    """The graph tests run in two groups, each one test after another on one pytest-xdist worker
    (``--dist loadgroup``): each starts node processes that keep time, and more graphs at once on
    two cores would starve each other. The other tests fill the workers around them a module at a
    time: a module's fixtures (a calibrated subject, a processed trial, a node) are made once, and
    its tests run in their order."""
    first = {m: k for k, m in enumerate(LONGEST_FIRST)}
    # the graph groups first (each a chain of tests on one worker: the longest), then the longest modules;
    # a stable sort: the tests of a module keep their order
    items.sort(key=lambda item: -1 if item.get_closest_marker("graph") else first.get(item.module.__name__, len(first)))
    for item in items:
        if item.get_closest_marker("graph"):
            live = any(item.module.__name__.startswith(m) for m in GRAPH_GROUPS[0])
            item.add_marker(pytest.mark.xdist_group("graph-live" if live else "graph"))
        elif not item.get_closest_marker("xdist_group"):
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))


class CliRun(NamedTuple):
    """What one ``legfoot`` command gave: its exit status and what it printed."""

    code: int
    out: str
    err: str


@pytest.fixture
def legfoot(capsys):
    """Run ``legfoot ARGS...`` in this process (``cli.main``) and return its :class:`CliRun`
    (exit status, stdout, stderr), the test's captured output cleared for the next run."""
    from legfoot_ros.cli import main

    def run(*args: object) -> CliRun:
        capsys.readouterr()
        code = main([str(a) for a in args])
        captured = capsys.readouterr()
        return CliRun(code, captured.out, captured.err)

    return run


@pytest.fixture(scope="session")
def motion() -> ManufacturedMotion:
    return ManufacturedMotion()


@pytest.fixture(scope="session", params=["right", "left"])
def model(request) -> LegFootModel:
    return LegFootModel(scale_subject(87.0, 1.87, 0.27, request.param))


@pytest.fixture(scope="session")
def right_model() -> LegFootModel:
    return LegFootModel(scale_subject(87.0, 1.87, 0.27, "right"))


def configuration(model: LegFootModel, d: DriverSample) -> np.ndarray:
    """Consistent q of a driver sample (closed-form forward kinematics)."""
    return model.forward_kinematics(d.angles, d.knee_point, d.knee_x, d.knee_y)


def svg_texts(path) -> list[str]:
    """The lines of text of an SVG report page, in document order; the file must parse as XML
    and be an <svg> of the report's 1200 × 800 px viewBox."""
    import xml.etree.ElementTree as ET

    root = ET.fromstring(open(path, "rb").read())
    assert root.tag == "{http://www.w3.org/2000/svg}svg" and root.get("viewBox") == "0 0 1200 800", path
    return [t.text or "" for t in root.iter("{http://www.w3.org/2000/svg}text")]
