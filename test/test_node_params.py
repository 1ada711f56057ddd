"""The nodes' parameter tables (``node_params``): each node declares exactly its table, with the
table's ranges as rclpy ranges; the rules refuse and accept what they state; the CLI options and
``graph.replay_nodes`` apply the same rules; docs/ros-interface.md lists every table as it is."""

from __future__ import annotations

import argparse
import math
import re
from pathlib import Path

import pytest

from inprocess import Nodes
from legfoot_ros.wire import node_params as np_
from legfoot_ros.wire.node_params import Param

ROOT = Path(__file__).resolve().parents[1]
BAGS = ROOT / "bags"


def test_a_rule_refuses_what_it_states_and_accepts_the_rest():
    """Closed and open bounds, the unset value outside the range, an int for a numeric float
    only, NaN and inf never, a bool never for a number, choices, string lists."""
    lag = np_.LAG_MS  # 0..10000 ms, -1 unset
    assert lag.check(0.0) == lag.check(10_000.0) == lag.check(-1.0) == ""
    assert lag.check(-0.5) == "expected a lag of 0..10000 ms (or -1: unset), got -0.5"
    assert "got 10000.5" in lag.check(10_000.5) and "finite" in lag.check(math.nan) and "finite" in lag.check(math.inf)
    assert "(a float)" in lag.check(5)  # a static double parameter: rclpy refuses an int too
    threshold = np_.THRESHOLD_N  # > 0 N
    assert threshold.check(1e-9) == "" and threshold.check(0.0) == "expected a force > 0 N, got 0.0"
    rate = np_.MARKER_SOURCE["rate"]  # >= 0, numeric: 2 as well as 2.0
    assert rate.check(2) == rate.check(0.0) == "" and "expected a replay rate factor >= 0" in rate.check(-1)
    origin = np_.STAMP_ORIGIN  # < 2**31 s
    assert origin.check(-1.0) == origin.check(2.0**31 - 1) == "" and origin.check(2.0**31) != ""
    plates = np_.PLATES
    assert plates.check(16) == "" and plates.check(17) != "" and plates.check(True) != "" and plates.check(2.0) != ""
    mode = np_.FILTER["mode"]
    assert mode.check("causal") == "" and mode.check("fast") == "expected one of ['causal', 'fixed_lag'], got 'fast'"
    topics = np_.RECORDER["topics"]
    assert topics.check(["/a", "/b/*"]) == "" and topics.check("/a") != ""
    with pytest.raises(np_.ParamValueError, match=r"^gain: expected a fraction 0..1, got 1.5$"):
        np_.CONTROLLER["gain"].validate(1.5)


def test_the_lag_is_given_once():
    assert np_.lag_given_once(-1, -1.0) == np_.lag_given_once(10, -1.0) == np_.lag_given_once(None, 300.0) == ""
    assert np_.lag_given_once(10, 300.0).startswith("lag_frames, lag_ms: give the lag in frames or in ms, not both")


def test_the_descriptor_carries_the_range_for_rclpy():
    """Inclusive bounds as given; an open bound the next float inside it (0 itself refused by
    rclpy's own check); the unset value inside the rclpy range (the table's rule refuses what lies
    between); no bound: the largest float (inf and NaN refused); integer ranges for ints."""
    from rclpy.parameter import Parameter

    from legfoot_ros.nodes.params import descriptor

    d = descriptor(np_.LAG_MS)
    r = d.floating_point_range[0]
    assert (r.from_value, r.to_value, r.step) == (-1.0, 10_000.0, 0.0) and d.read_only
    assert d.additional_constraints == "0..10000 ms (or -1: unset)"
    r = descriptor(np_.THRESHOLD_N).floating_point_range[0]
    assert r.from_value == math.nextafter(0.0, 1.0) and r.to_value == np_.FLOAT_MAX
    i = descriptor(np_.PLATES).integer_range[0]
    assert (i.from_value, i.to_value) == (0, 16)
    i = descriptor(np_.LAG_FRAMES).integer_range[0]
    assert (i.from_value, i.to_value) == (-1, np_.INT_MAX)
    assert descriptor(np_.MARKER_SOURCE["rate"]).dynamic_typing
    assert not descriptor(np_.DYNAMICS["threshold_n"]).read_only and descriptor(np_.FILTER["threshold_n"]).read_only
    with Nodes() as nodes:  # a plain rclpy node with the descriptor: rclpy's own check, no table rule
        plain = nodes.plain("plain")
        p = np_.DYNAMICS["threshold_n"]
        plain.declare_parameter(p.name, p.default, descriptor(p))
        for value, ok in ((0.0, False), (1e-300, True), (math.inf, False), (math.nan, False), (5.0, True)):
            assert plain.set_parameters([Parameter(p.name, value=value)])[0].successful is ok, value


def _declared(node) -> dict:
    own = {"use_sim_time", "start_type_description_service"}  # rclpy's own
    return {name: node.describe_parameter(name) for name in node._parameters if name not in own}


@pytest.fixture(scope="module")
def subject(tmp_path_factory):
    from legfoot_ros.cli import main

    path = tmp_path_factory.mktemp("params") / "subject.yaml"
    assert main(["calibrate", str(BAGS / "synthetic_static.tsv"), "--markers", "legfoot_synthetic", "--side",
                 "right", "--out", str(path)]) == 0
    return path


def test_every_node_declares_its_table_with_its_defaults_and_ranges(tmp_path, subject):
    """Each node made in this process (its defaults, the required values given) declares exactly
    its table's parameters, in that order, with its defaults, read-only flags and ranges."""
    from legfoot_ros.nodes.dynamics import DynamicsNode
    from legfoot_ros.nodes.filter import FilterNode
    from legfoot_ros.nodes.marker_source import MarkerSourceNode
    from legfoot_ros.nodes.orthosis_controller import OrthosisControllerNode
    from legfoot_ros.nodes.qtm_source import QtmSourceNode
    from legfoot_ros.nodes.recorder import RecorderNode

    given = {"dynamics": {"subject": str(subject)}, "marker_source": {"input": str(BAGS / "synthetic_walk.tsv"),
                                                                      "markers": "legfoot_synthetic",
                                                                      "wait_for_subscribers": 1},
             "qtm_source": {"markers": "legfoot_synthetic", "wait_for_subscribers": 1},
             "recorder": {"out": str(tmp_path / "rec")}}
    classes = {"dynamics": DynamicsNode, "filter": FilterNode, "marker_source": MarkerSourceNode,
               "orthosis_controller": OrthosisControllerNode, "qtm_source": QtmSourceNode, "recorder": RecorderNode}
    assert set(classes) == set(np_.TABLES)
    with Nodes() as nodes:
        for role, cls in classes.items():
            table = np_.TABLES[role]
            node = nodes.add(cls, **given.get(role, {}))
            declared = _declared(node)
            assert list(declared) == [p.name for p in table], role
            for p in table:
                value = node.get_parameter(p.name).value
                want = given.get(role, {}).get(p.name, p.default)
                assert (list(value) if isinstance(value, (list, tuple)) else value) == \
                    (list(want) if isinstance(want, tuple) else want), (role, p.name)
                d = declared[p.name]
                assert d.read_only == p.read_only and d.dynamic_typing == p.numeric, (role, p.name)
                rng = d.floating_point_range or d.integer_range
                assert bool(rng) == p.has_range, (role, p.name)
                if p.min is not None and not p.min_open:
                    assert rng[0].from_value == (p.min if p.unset is None else min(p.min, p.unset)), (role, p.name)
                if p.max is not None and not p.max_open:
                    assert rng[0].to_value == p.max, (role, p.name)
            nodes.finish(node)


def test_a_value_the_table_refuses_ends_the_node_at_start_with_its_reason(subject):
    from legfoot_ros.nodes.dynamics import DynamicsNode
    from legfoot_ros.nodes.filter import FilterNode
    from legfoot_ros.nodes.params import ParameterError

    with Nodes() as nodes:
        for cls, params, reason in [
                (DynamicsNode, {"subject": str(subject), "plates": 17}, "plates: expected a whole number of force "
                                                                        "plates 0..16, got 17"),
                (DynamicsNode, {"subject": "/nowhere.yaml"}, "subject: expected a subject.yaml file"),
                (DynamicsNode, {"subject": str(subject), "mode": "fast"}, "mode: expected one of"),
                (DynamicsNode, {"subject": str(subject), "lag_frames": 10, "lag_ms": 100.0},
                 "lag_frames, lag_ms: give the lag in frames or in ms, not both"),
                (FilterNode, {"marker_cutoff_hz": 0.0}, "marker_cutoff_hz: expected a cutoff > 0 Hz, got 0.0"),
                (FilterNode, {"lag_ms": -0.5}, "lag_ms: expected a lag of 0..10000 ms (or -1: unset), got -0.5")]:
            with pytest.raises(ValueError) as refused:
                nodes.add(cls, **params)
            assert reason in str(refused.value), (params, str(refused.value))
            assert isinstance(refused.value, ParameterError) or "not both" in reason


def test_the_cli_options_and_the_graph_apply_the_tables_rules():
    """--lag-ms, --late-ms, --lag, --plates and live's --stamp-origin and --qtm port refuse what the
    nodes' parameters refuse, with the same words; ``replay_nodes`` too."""
    from legfoot_ros.cli.live import parse_qtm
    from legfoot_ros.cli.replay import _count, _lag_frames, _late_ms, _milliseconds
    from legfoot_ros.run.graph import GraphError, replay_nodes

    assert _milliseconds("0") == 0.0 and _milliseconds("10000") == 10_000.0 and _late_ms("1") == 1.0
    for parse, text, why in [(_milliseconds, "-1", "expected a lag of 0..10000 ms, got '-1'"),
                             (_milliseconds, "x", "expected milliseconds, got 'x'"),
                             (_late_ms, "0.5", "expected a bound of 1..600000 ms, got '0.5'"),
                             (_lag_frames, "-1", "expected a whole number of frames >= 0, got '-1'"),
                             (_count, "17", "expected a whole number of force plates 0..16, got '17'"),
                             (lambda t: parse_qtm(f"host:{t}"), "70000", "expected a TCP port 1..65535, got 70000")]:
        with pytest.raises(argparse.ArgumentTypeError, match=re.escape(why)):
            parse(text)
    kw = dict(input_path="t.c3d", markers="m", subject="s.yaml", out="out")
    for params, why in [({"plates": 17}, "plates: expected a whole number of force plates 0..16, got 17"),
                        ({"plates": 2, "lag_ms": 10_001}, "lag_ms: expected a lag of 0..10000 ms, got 10001"),
                        ({"plates": 2, "late_ms": 0.0}, "late_ms: expected a bound of 1..600000 ms, got 0.0"),
                        ({"plates": 2, "filter_mode": "fast"}, "filter_mode: expected one of ['causal', 'fixed_lag']"),
                        ({"plates": 2, "lag_frames": 3, "lag_ms": 30.0}, "give the lag in frames or in ms")]:
        with pytest.raises(GraphError, match=re.escape(why)):
            replay_nodes(**kw, **params)
    (dyn,) = [n for n in replay_nodes(**kw, plates=2, lag_ms=250) if n.name == "dynamics"]
    np_.DYNAMICS.check(dyn.parameters)  # what the graph gives a node, its table takes


def test_the_constants_the_tables_state_agree_with_their_sources():
    """The default lag the descriptions state is core.leg's; the chunk period the recorder's
    table states is the MCAP writer's (the table module loads neither numba nor the writer)."""
    from legfoot_ros.recordings.rosbag2_mcap import CHUNK_PERIOD_S
    from legfoot_ros.core.leg import DEFAULT_LAG_MS

    assert float(np_.DEFAULT_LAG_MS_TEXT) == DEFAULT_LAG_MS
    assert np_.CHUNK_PERIOD_S == CHUNK_PERIOD_S


def _doc_rows() -> dict[str, dict[str, list[str]]]:
    """docs/ros-interface.md's parameter tables as {node: {parameter: [type, default, range, unit,
    set at run time]}}, read from the markdown (not made by node_params)."""
    text = (ROOT / "docs" / "ros-interface.md").read_text()
    out: dict[str, dict[str, list[str]]] = {}
    node = None
    for line in text.splitlines():
        m = re.match(r"^### `(\w+)`$", line)
        if m:
            node = m.group(1)
            out[node] = {}
            continue
        m = re.match(r"^\| `(\w+)` \| (.*) \|$", line)
        if node is not None and m and node in np_.TABLES:
            cells = [c.strip() for c in re.split(r"(?<!\\)\|", m.group(2))]
            out[node][m.group(1)] = [cells[0], cells[1].strip("`"), cells[2].replace("\\|", "|"), cells[3], cells[4]]
    return out


def test_the_ros_interface_page_lists_every_table_as_it_is():
    """Every node's parameters in docs/ros-interface.md with the table's type, default, range,
    unit and run-time flag (the page's tables are ``python -m legfoot_ros.wire.node_params``)."""
    rows = _doc_rows()
    assert set(rows) == set(np_.TABLES)
    for role, table in np_.TABLES.items():
        assert list(rows[role]) == [p.name for p in table], role
        for p in table:
            kind, default, rng, unit, runtime = rows[role][p.name]
            assert kind.split()[0] == {bool: "bool", int: "int", float: "double", str: "string",
                                       tuple: "string[]"}[p.kind], (role, p.name)
            assert default == p.default_text() and rng == p.range_text() and unit == p.unit, (role, p.name)
            assert runtime == ("no" if p.read_only else "yes"), (role, p.name)
    assert np_.markdown() in (ROOT / "docs" / "ros-interface.md").read_text()


def test_a_parameter_of_no_table_is_refused():
    with pytest.raises(np_.ParamValueError, match="not a parameter of filter"):
        np_.FILTER.check({"cutoff": 6.0})
    with pytest.raises(ValueError, match="named twice"):
        np_.ParamTable("x", (Param("a", 1, ""), Param("a", 2, "")))
