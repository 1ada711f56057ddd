"""``launch/legfoot.launch.py`` starts the graph of ``legfoot replay``: its nodes and parameters
come from ``legfoot_ros.run.graph.replay_nodes``, which the package's launcher uses too. ``launch``
and ``launch_ros`` are not on PyPI, so the test stands in for them with small recording classes
and checks what the file asks ``launch_ros`` to start."""

from __future__ import annotations

import argparse
import importlib.util
import re
import sys
import types
from pathlib import Path

import pytest

from legfoot_ros.cli.replay import _replay_nodes, graph_specs

REPO = Path(__file__).resolve().parents[1]
LAUNCH_FILE = REPO / "launch" / "legfoot.launch.py"


class _Action:
    def __init__(self, *args, **kwargs) -> None:
        self.args, self.kwargs = args, kwargs


class _Configuration:
    def __init__(self, name: str) -> None:
        self.name = name

    def perform(self, context: dict) -> str:
        return context[self.name]


@pytest.fixture
def launch_file(monkeypatch):
    """The launch file imported with stand-ins for launch, launch.actions, launch.substitutions,
    launch_ros and launch_ros.actions."""
    kinds = {}
    for name in ("LaunchDescription", "DeclareLaunchArgument", "OpaqueFunction", "Node"):
        kinds[name] = type(name, (_Action,), {})
    stubs = {"launch": {"LaunchDescription": kinds["LaunchDescription"]},
             "launch.actions": {"DeclareLaunchArgument": kinds["DeclareLaunchArgument"],
                                "OpaqueFunction": kinds["OpaqueFunction"]},
             "launch.substitutions": {"LaunchConfiguration": _Configuration},
             "launch_ros": {}, "launch_ros.actions": {"Node": kinds["Node"]}}
    for module, names in stubs.items():
        mod = types.ModuleType(module)
        mod.__dict__.update(names)
        monkeypatch.setitem(sys.modules, module, mod)
    spec = importlib.util.spec_from_file_location("legfoot_launch_under_test", LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module, kinds


def _launched(launch_file, values: dict[str, str]):
    module, kinds = launch_file
    description = module.generate_launch_description()
    (actions,) = description.args
    declared = {a.args[0]: a.kwargs["default_value"] for a in actions if isinstance(a, kinds["DeclareLaunchArgument"])}
    (opaque,) = [a for a in actions if isinstance(a, kinds["OpaqueFunction"])]
    context = {**declared, **values}
    return declared, opaque.kwargs["function"](context)


def test_the_launch_file_starts_the_launchers_graph(launch_file, tmp_path):
    """With the same inputs, the launch file asks for the launcher's nodes (the console scripts
    setup.py installs, the ROS node names, respawn for the filter and dynamics stages) with the
    launcher's parameters, typed as ROS parameters (booleans as booleans)."""
    values = {"input": "trial.c3d", "subject": str(tmp_path / "subject.yaml"), "markers": "chiba_msfoot",
              "plates": "3", "out": str(tmp_path / "out"), "lag_frames": "20"}
    declared, nodes = _launched(launch_file, values)
    assert {"input", "subject", "markers", "plates", "out", "rate", "filter_mode", "lag_frames", "filter_in",
            "recorder", "rrd", "namespace"} <= set(declared)
    args = argparse.Namespace(input="trial.c3d", markers="chiba_msfoot", out=Path(values["out"]), filter="fixed_lag",
                              lag=20, lag_ms=None, late_ms=100.0, rate=1.0, static=None, no_rrd=False, loop_for=None,
                              namespace="/legfoot")
    launcher = _replay_nodes(args, Path(values["subject"]), 3, False, True)
    assert [n.kwargs["executable"] for n in nodes] == [n.executable for n in launcher]
    assert [n.kwargs["name"] for n in nodes] == [n.node_name for n in launcher]
    assert [n.kwargs["parameters"] for n in nodes] == [[n.parameters] for n in launcher]
    assert [n.kwargs["respawn"] for n in nodes] == [n.name in ("filter", "dynamics") for n in launcher]
    assert "legfoot_filter" not in [n.kwargs["name"] for n in nodes]  # the dynamics node filters (the default)
    assert all(n.kwargs["package"] == "legfoot_ros" for n in nodes)
    assert [n.kwargs["namespace"] for n in nodes] == [n.namespace for n in launcher] == ["/legfoot"] * 3
    specs = graph_specs(args, Path(values["subject"]), 3, with_filter=False)
    by_name = {n.kwargs["name"]: n.kwargs["parameters"][0] for n in nodes}
    assert by_name["legfoot_dynamics"] == specs["dynamics"][1] and by_name["legfoot_recorder"] == specs["recorder"][1]
    assert by_name["legfoot_dynamics"]["filtered"] is False and by_name["legfoot_marker_source"]["exit_when_done"] is True
    scripts = set(re.findall(r"'(\w+) = legfoot_ros\.nodes\.", (REPO / "setup.py").read_text()))
    assert {n.kwargs["executable"] for n in nodes} <= scripts
    for params in by_name.values():
        for key, v in params.items():
            assert isinstance(v, (str, int, float, bool)) or (isinstance(v, list) and all(isinstance(x, str) for x in v)), \
                (key, v)


def test_the_launch_file_adds_the_filter_and_leaves_out_the_recorder_when_asked(launch_file, tmp_path):
    """recorder:=false drops the recorder, and the source then waits for the one listener left
    (the dynamics node); filter_in:=node adds the filter node, with the lag given in ms."""
    _, nodes = _launched(launch_file, {"input": "t.c3d", "subject": "s.yaml", "markers": "chiba_msfoot",
                                       "recorder": "false"})
    assert [n.kwargs["name"] for n in nodes] == ["legfoot_dynamics", "legfoot_marker_source"]
    assert nodes[1].kwargs["parameters"][0]["wait_for_subscribers"] == 1
    _, nodes = _launched(launch_file, {"input": "t.c3d", "subject": "s.yaml", "markers": "chiba_msfoot",
                                       "filter_in": "node", "lag_ms": "150"})
    params = {n.kwargs["name"]: n.kwargs["parameters"][0] for n in nodes}
    assert params["legfoot_filter"]["lag_ms"] == params["legfoot_dynamics"]["lag_ms"] == 150.0


def test_the_recorder_replaces_an_earlier_recording_only_with_overwrite(launch_file):
    """As the launcher's --overwrite: without it the recorder is told to refuse an existing
    out/recording (nothing the run did not write is deleted)."""
    base = {"input": "t.c3d", "subject": "s.yaml", "markers": "chiba_msfoot"}
    for value, expected in (("false", False), ("true", True)):
        _, nodes = _launched(launch_file, {**base, "overwrite": value})
        (recorder,) = [n for n in nodes if n.kwargs["name"] == "legfoot_recorder"]
        assert recorder.kwargs["parameters"][0]["overwrite"] is expected


def test_a_bad_argument_is_named(launch_file):
    from legfoot_ros.run.graph import GraphError

    with pytest.raises(GraphError, match="filter_mode"):
        _launched(launch_file, {"input": "t.c3d", "subject": "s.yaml", "markers": "m", "filter_mode": "fast"})
