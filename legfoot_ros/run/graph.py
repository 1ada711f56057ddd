"""The node graph of a replay as data: which nodes, their executables and their parameters.

One definition, read by the package's own launcher (``legfoot replay``, ``cli_replay``) and by
``launch/legfoot.launch.py`` for users with a full ROS 2 install, so that both start the same
graph. No rclpy and no ``launch`` here: plain data.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Final

from legfoot_ros.wire import node_params
from legfoot_ros import wire
from legfoot_ros.wire.node_params import Param

__all__ = ["FILTER_MODES", "FILTER_PLACES", "LATE_MS", "NodeSpec", "GraphError", "recorded_outputs", "replay_nodes"]

FILTER_MODES: Final = node_params.FILTER_MODES
FILTER_PLACES: Final = ("node", "dynamics")
"""Where the markers are filtered: the dynamics node alone (the default), or also the filter
node, which publishes the filtered topics for viewers and recordings."""


class GraphError(ValueError):
    """A graph parameter that cannot make a graph (names the parameter, what was expected)."""


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph: ``name`` (its role in the launcher: source, filter, dynamics,
    recorder), ``module`` (``legfoot_ros.nodes.<module>``), ``executable`` (the console script
    a ROS install runs), ``node_name`` (the ROS node name) and ``parameters`` (ROS parameter
    values: str, int, float, bool or lists of str; paths as str). ``respawn``: restarted if it
    dies while the graph runs (the stages, not the source; a restarted recorder writes a new
    segment, ``recording.<n>``, beside the one left unfinished: ``runner.GraphRunner``; ROS launch
    cannot give it one, so ``launch/legfoot.launch.py`` does not respawn it); ``namespace`` the
    node's ROS namespace."""

    name: str
    module: str
    executable: str
    node_name: str
    parameters: dict[str, object] = field(default_factory=dict)
    respawn: bool = False
    namespace: str = wire.NAMESPACE
    """The node's ROS namespace: its topics go under it (``wire.in_namespace``)."""


def recorded_outputs(with_filter: bool, legs: tuple[str, ...] = ()) -> list[str]:
    """The outputs the recorder must hear before the source starts (``wire.RECORDED_OUTPUTS``;
    the filter node's only when it runs; with ``legs``, each leg's dynamics outputs under
    ``/legfoot/<side>``)."""
    outputs = [t for t in wire.RECORDED_OUTPUTS if with_filter or not t.endswith(wire.FILTERED_SUFFIX)]
    if not legs:
        return outputs
    dynamics = set(wire.dynamics_outputs())
    return [t for t in outputs if t not in dynamics] + [wire.leg_topic(t, s) for s in legs for t in outputs
                                                         if t in dynamics]


def _spec(name: str, module: str, parameters: dict[str, object], namespace: str, respawn: bool = False) -> NodeSpec:
    return NodeSpec(name, module, wire.NODE_NAMES[module], wire.NODE_NAMES[module],
                    {k: (str(v) if isinstance(v, Path) else v) for k, v in parameters.items()}, respawn, namespace)


LATE_MS: Final = node_params.LATE_MS_DEFAULT
"""An output published more than this past its stated delay is late, ms (``nodes._age``)."""


def _check(param: Param, value: object, name: str = "") -> None:
    """``value`` for the nodes' parameter ``param`` by its rule (node_params; an int for a float
    accepted; its ``unset`` value not: None is unset here), else GraphError naming ``name``."""
    reason = replace(param, unset=None, numeric=True).check(value)
    if reason:
        raise GraphError(f"{name or param.name}: {reason}")


def replay_nodes(*, input_path: str | Path, markers: str, subject: str | Path, plates: int, out: str | Path,
                 filter_mode: str = "fixed_lag", lag_frames: int | None = None, lag_ms: float | None = None,
                 late_ms: float = LATE_MS, rate: float = 1.0,
                 static: str | Path | None = None, filter_in: str = "dynamics", recorder: bool = True,
                 rrd: bool = True, loop_for_s: float | None = None, namespace: str = wire.NAMESPACE,
                 legs: Mapping[str, str | Path] | None = None, marker_units: str | None = None,
                 overwrite: bool = False) -> list[NodeSpec]:
    """The nodes of a replay of ``input_path`` (a recording, C3D, TSV or TRC) with the marker map
    ``markers``, the subject file ``subject`` (``legfoot calibrate``), force plates 1..``plates``
    and outputs in ``out`` (summaries, ``recording/``, ``legfoot.rrd``): the filter node (unless
    ``filter_in`` is 'dynamics'), the dynamics node, the recorder (unless ``recorder`` is False)
    and the marker source, which plays once the others listen (``wait_for_subscribers``) at
    ``rate`` x real time, and ends the stream (``exit_when_done``). Every node runs in
    ``namespace`` (default ``/legfoot``), so its topics are ``<namespace>/markers``, ...; a
    recording keeps the canonical ``/legfoot/...`` names. ``legs`` ({side: subject file}, both
    legs at once): one dynamics node per leg, ``dynamics_<side>`` in ``<namespace>/<side>``, reading
    the graph's inputs from ``namespace`` (``subject`` is then not used); the recorder records
    both legs' outputs. ``overwrite``: the recorder replaces an existing ``out/recording``; without
    it the recorder refuses to start over one (``legfoot replay``/``live`` check before)."""
    try:
        namespace = wire.check_namespace(namespace)
    except wire.WireError as exc:
        raise GraphError(str(exc)) from None
    _check(node_params.FILTER["mode"], filter_mode, "filter_mode")
    if filter_in not in FILTER_PLACES:
        raise GraphError(f"filter_in: expected one of {FILTER_PLACES}, got {filter_in!r}")
    _check(node_params.PLATES, plates)
    if lag_frames is not None:
        _check(node_params.LAG_FRAMES, lag_frames)
    if lag_ms is not None:
        _check(node_params.LAG_MS, lag_ms)
    both = node_params.lag_given_once(lag_frames, lag_ms)
    if both:
        raise GraphError(both)
    _check(node_params.LATE_MS, late_ms)
    # no lag given: the nodes' own default (core.leg.DEFAULT_LAG_MS)
    lag = {"lag_frames": int(lag_frames)} if lag_frames is not None else \
        ({"lag_ms": float(lag_ms)} if lag_ms is not None else {})
    if not (isinstance(rate, (int, float)) and rate > 0):
        raise GraphError(f"rate: expected a positive rate factor, got {rate!r}")
    out = Path(out)
    with_filter = filter_in == "node"
    # the dynamics node filters its own inputs (the leg processor's filter stage), so its answer does
    # not depend on whether the filter node runs beside it for the filtered topics
    dynamics = {"plates": plates, "filtered": False, "mode": filter_mode, **lag, "late_ms": float(late_ms)}
    if legs:
        unknown = [s for s in legs if s not in ("right", "left")]
        if unknown:
            raise GraphError(f"legs: expected the sides right and left, got {sorted(legs)}")
        nodes = [_spec(f"dynamics_{side}", "dynamics", {"subject": legs[side], **dynamics, "inputs_namespace": namespace,
                                                        "summary_path": out / f"dynamics_{side}_summary.json"},
                       f"{namespace}/{side}", respawn=True) for side in ("right", "left") if side in legs]
    else:
        nodes = [_spec("dynamics", "dynamics", {"subject": subject, **dynamics,
                                                "summary_path": out / "dynamics_summary.json"}, namespace, respawn=True)]
    if with_filter:
        nodes.append(_spec("filter", "filter", {"plates": plates, "mode": filter_mode, **lag, "late_ms": float(late_ms),
                                                "summary_path": out / "filter_summary.json"}, namespace, respawn=True))
    if recorder:
        sides = tuple(s for s in ("right", "left") if s in (legs or {}))
        nodes.append(_spec("recorder", "recorder", {"out": out, "overwrite": bool(overwrite),
                                                    "ready_when_matched": recorded_outputs(with_filter, sides),
                                                    **({"legs": list(sides)} if sides else {}),
                                                    **({"rrd": out / "legfoot.rrd"} if rrd else {})}, namespace,
                           respawn=True))
    listeners = len(nodes)
    source = {"input": input_path, "markers": markers, "rate": float(rate),
              **({"static": static} if static is not None else {}),
              **({"marker_units": marker_units} if marker_units else {}),
              "wait_for_subscribers": listeners, "exit_when_done": True, "late_ms": float(late_ms),
              **({"loop": True, "loop_for_s": float(loop_for_s)} if loop_for_s else {}),
              "summary_path": out / "source_summary.json"}
    nodes.append(_spec("source", "marker_source", source, namespace))
    return nodes
