"""The nodes' parameters as data: one table per node (name, type, default, range or choices, unit,
description), the one place a parameter's rule is written.

Read by the nodes (``nodes.params`` builds their rclpy ``ParameterDescriptor`` from a table, with
``FloatingPointRange``/``IntegerRange`` so that rclpy itself enforces the ranges, and checks every
value by :meth:`Param.check`), by the CLI (its option types, :func:`option_type`), by
``graph.replay_nodes`` and by ``docs/ros-interface.md`` (its parameter tables are
:func:`markdown`, checked by a test). No rclpy here: the CLI and the graph read it without ROS.

A rule that is not a range or a list of choices (a file that must exist, one parameter against
another) is a small named check next to its node, not here.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Final, Union

from legfoot_ros import wire

__all__ = ["Param", "ParamTable", "ParamValueError", "TABLES", "option_type", "markdown", "DYNAMICS", "FILTER",
           "CONTROLLER", "MARKER_SOURCE", "QTM_SOURCE", "RECORDER"]

Value = Union[bool, int, float, str, tuple[str, ...]]
"""A parameter's value: bool, int, float, str or a list of str (a tuple in the table)."""

FLOAT_MAX: Final = sys.float_info.max
"""The descriptor's bound where the table gives none: a float range up to it refuses inf and NaN."""
INT_MIN: Final = -(2**63)
INT_MAX: Final = 2**63 - 1


class ParamValueError(ValueError):
    """A value a parameter's rule refuses (the message names the parameter, what was expected and
    what came)."""


@dataclass(frozen=True)
class Param:
    """One parameter: ``name``, ``default`` (its type is the parameter's: bool, int, float, str or
    a tuple of str for a string list), ``description`` and ``unit`` (SI or ms, '' for none).

    Rule: ``min``/``max`` (inclusive; ``min_open``/``max_open``: the bound itself excluded),
    ``choices`` (the allowed strings), ``unset`` (a value outside the range that means "not given",
    e.g. -1 for a lag given in the other unit, or "off": ``unset_means``). ``numeric``: an int is accepted for a float (the
    source nodes: ``rate:=2``). ``read_only``: set at start only. ``expected``: what the value is,
    for the messages ("a replay rate factor")."""

    name: str
    default: Value
    description: str
    unit: str = ""
    min: float | None = None
    max: float | None = None
    min_open: bool = False
    max_open: bool = False
    choices: tuple[str, ...] = ()
    unset: float | None = None
    unset_means: str = "unset"
    numeric: bool = False
    read_only: bool = True
    expected: str = ""

    @property
    def kind(self) -> type:
        """The value's Python type: bool, int, float, str or tuple (a list of str)."""
        return type(self.default)

    @property
    def has_range(self) -> bool:
        return self.min is not None or self.max is not None

    def range_text(self) -> str:
        """The rule as text: '0..16', '> 0 N', '>= 1', 'causal, fixed_lag', '' for none."""
        if self.choices:
            return ", ".join(self.choices)
        if not self.has_range:
            return ""
        u = f" {self.unit}" if self.unit else ""
        fmt = _number_text
        if self.min is not None and self.max is not None and not (self.min_open or self.max_open):
            text = f"{fmt(self.min)}..{fmt(self.max)}{u}"
        elif self.min is not None and self.max is not None:
            text = (f"{'>' if self.min_open else '>='} {fmt(self.min)} and {'<' if self.max_open else '<='} "
                    f"{fmt(self.max)}{u}")
        elif self.min is not None:
            text = f"{'>' if self.min_open else '>='} {fmt(self.min)}{u}"
        else:
            assert self.max is not None
            text = f"{'<' if self.max_open else '<='} {fmt(self.max)}{u}"
        return text + (f" (or {fmt(self.unset)}: {self.unset_means})" if self.unset is not None else "")

    def in_range(self, v: float) -> bool:
        """``v`` within ``min``/``max`` (NaN never; the ``unset`` value not: see :meth:`check`)."""
        if self.min is not None and not (v > self.min if self.min_open else v >= self.min):
            return False
        return self.max is None or (v < self.max if self.max_open else v <= self.max)

    def check(self, value: object) -> str:
        """'' when ``value`` follows the rule, else why not ("expected ..., got ...")."""
        kind = self.kind
        if kind is tuple:
            ok = isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value)
            return "" if ok else f"expected a list of strings, got {value!r}"
        if kind is bool or isinstance(value, bool):
            return "" if isinstance(value, bool) and kind is bool else \
                f"expected {'true or false' if kind is bool else self.expected or 'a number'}, got {value!r}"
        if kind is str:
            if not isinstance(value, str):
                return f"expected a string, got {value!r}"
            if self.choices and value not in self.choices:
                return f"expected one of {list(self.choices)}, got {value!r}"
            return ""
        if kind is int and not isinstance(value, int):
            return f"expected {self.expected or 'an integer'}, got {value!r}"
        if kind is float and not (isinstance(value, float) or (self.numeric and isinstance(value, int))):
            return f"expected {self.expected or 'a number'} (a float), got {value!r}"
        x = float(value)  # type: ignore[arg-type]
        if not math.isfinite(x):
            return f"expected a finite number, got {value!r}"
        if self.unset is not None and x == self.unset:
            return ""
        if not self.in_range(x):
            return f"expected {self.expected or 'a value'} {self.range_text()}, got {value!r}"
        return ""

    def validate(self, value: object) -> None:
        """Raise :class:`ParamValueError` ("name: expected ..., got ...") unless ``value`` follows the rule."""
        reason = self.check(value)
        if reason:
            raise ParamValueError(f"{self.name}: {reason}")

    def default_text(self) -> str:
        """The default as ``ros2 param`` would print it ('' as '', lists as [a, b])."""
        d = self.default
        if isinstance(d, bool):
            return "true" if d else "false"
        if isinstance(d, tuple):
            return "[" + ", ".join(repr(v) for v in d) + "]"
        if isinstance(d, str):
            return repr(d)
        return repr(d)  # 1.0 for a double, 1 for an int


def _number_text(v: float) -> str:
    """10000.0 as 10000, 0.05 as 0.05, 2**31 as 2147483648."""
    if isinstance(v, float) and v.is_integer() and abs(v) < 1e16:
        return str(int(v))
    return f"{v:g}" if isinstance(v, float) else str(v)


@dataclass(frozen=True)
class ParamTable:
    """The parameters of one node (``node``: its role, a key of ``wire.NODE_NAMES``), in the
    order they are declared."""

    node: str
    params: tuple[Param, ...]

    def __post_init__(self) -> None:
        names = [p.name for p in self.params]
        if len(set(names)) != len(names):
            raise ValueError(f"{self.node}: a parameter named twice in {names}")

    def __getitem__(self, name: str) -> Param:
        for p in self.params:
            if p.name == name:
                return p
        raise KeyError(f"{self.node} has no parameter {name!r}")

    def __iter__(self) -> Iterator[Param]:
        return iter(self.params)

    def __contains__(self, name: object) -> bool:
        return any(p.name == name for p in self.params)

    def defaults(self) -> dict[str, Value]:
        return {p.name: p.default for p in self.params}

    def check(self, values: Mapping[str, object]) -> None:
        """Raise :class:`ParamValueError` for the first value of ``values`` the table refuses
        (names unknown to the table are refused too)."""
        for name, value in values.items():
            if name not in self:
                raise ParamValueError(f"{name}: not a parameter of {self.node} (expected one of "
                                      f"{[p.name for p in self.params]})")
            self[name].validate(value)


def option_type(param: Param, *, allow_unset: bool = False, what: str = "") -> Callable[[str], int | float]:
    """An argparse ``type=`` for a command-line option that sets ``param``: the text parsed as
    the parameter's type and checked by its rule (``allow_unset``: its ``unset`` value too);
    a refusal is an ``argparse.ArgumentTypeError`` with the rule's message."""
    import argparse

    kind = int if param.kind is int else float
    noun = what or ("a whole number" if kind is int else "a number")

    def parse(text: str) -> int | float:
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {noun}, got {text!r}") from None
        rule = param if allow_unset else replace(param, unset=None)
        reason = rule.check(float(v) if kind is float else v)
        if reason:
            raise argparse.ArgumentTypeError(reason.replace(f", got {v!r}", f", got {text!r}"))
        return v

    parse.__name__ = param.name  # argparse names the type in its messages
    return parse


def lag_given_once(lag_frames: int | None, lag_ms: float | None) -> str:
    """The rule of the lag that is not a range: in frames or in ms, not both ('' when so; None or
    the parameters' -1: not given). The filter and dynamics nodes and ``graph.replay_nodes``."""
    if lag_frames is not None and int(lag_frames) >= 0 and lag_ms is not None and float(lag_ms) >= 0:
        return (f"lag_frames, lag_ms: give the lag in frames or in ms, not both (got {lag_frames} frames and "
                f"{lag_ms} ms)")
    return ""


# ---------------------------------------------------------------------------------------------------------------
# the shared parameters (one definition where several nodes have the same parameter)

DYNAMICS_MODES: Final = ("fixed_lag", "causal", "prefiltered")
"""The dynamics node's ``mode``; ``prefiltered``: the markers and plates come filtered upstream."""
FILTER_MODES: Final = ("causal", "fixed_lag")
PLATE_MODES: Final = ("frame", "all")
HANDOFFS: Final = ("inline", "queue")
EXECUTORS: Final = ("events", "single_threaded")
LATE_MS_DEFAULT: Final = 100.0
"""An output published more than this past its stage's stated delay is late, ms (``nodes._age``)."""
CONTROLLER_MAX_AGE_MS_DEFAULT: Final = 50.0
"""A controller estimate older than this at publish is withheld, ms (``controller_max_age_ms``)."""
MAX_PLATES: Final = 16
RECORDER_TOPICS: Final = (wire.NAMESPACE + "/*", wire.DIAGNOSTICS_TOPIC)
RECORDER_EXCLUDE: Final = (wire.JOINT_STATES_BEST_EFFORT_TOPIC,
                           wire.leg_topic(wire.JOINT_STATES_BEST_EFFORT_TOPIC, "right"),
                           wire.leg_topic(wire.JOINT_STATES_BEST_EFFORT_TOPIC, "left"), wire.READY_PATTERN)
CHUNK_PERIOD_S: Final = 1.0
"""The recorder's default MCAP chunk period, s (``recordings.rosbag2_mcap.CHUNK_PERIOD_S``; a test
checks they agree)."""
DEFAULT_LAG_MS_TEXT: Final = "300"
"""``core.leg.DEFAULT_LAG_MS`` as the descriptions state it (this module loads no numba; a test
checks they agree)."""

PLATES = Param("plates", 2, "number of force plates (topics forceplate1..N; the plate cloud's plates)", "",
               min=0, max=MAX_PLATES, expected="a whole number of force plates")
LAG_FRAMES = Param("lag_frames", -1, "fixed_lag: lag (output delay) in frames (-1: unset; give this or lag_ms)",
                   min=0, unset=-1, expected="a whole number of frames")
LAG_MS = Param("lag_ms", -1.0, "fixed_lag: lag in ms, as whole frames at the stream's rate (-1: unset; neither "
               f"set: core.leg.DEFAULT_LAG_MS, {DEFAULT_LAG_MS_TEXT} ms)", "ms", min=0.0, max=10_000.0, unset=-1.0,
               expected="a lag of")
LATE_MS = Param("late_ms", LATE_MS_DEFAULT, "an output published more than this past its stated delay is counted "
                "late", "ms", min=1.0, max=600_000.0, expected="a bound of")
RATE_HZ = Param("rate_hz", 0.0, "frame rate (0: the source's, from its ready document, else the first frames' "
                "stamps)", "Hz", min=0.0,
                expected="a frame rate")
THRESHOLD_N = Param("threshold_n", 20.0, "contact threshold on the vertical force", "N", min=0.0, min_open=True,
                    expected="a force")
SUMMARY_PATH = Param("summary_path", "", "JSON summary written when done and at shutdown ('' none)",
                     read_only=False)
TIMING_PATH = Param("timing_path", "", "per-frame publish times (.npy, nodes._timing) written at shutdown ('' none)",
                    read_only=False)
WAIT_FOR_SUBSCRIBERS = Param("wait_for_subscribers", 0, f"hold the stream until this many subscribers are matched "
                             f"on {wire.MARKERS_TOPIC}", min=0, expected="a count")
QOS_DEPTH = Param("qos_depth", wire.STREAM_DEPTH, "keep-last depth of the reliable stream topics (the writer "
                  "history that lost samples are resent from)", min=1, expected="a depth")
STAMP_ORIGIN = Param("stamp_origin", -1.0, "epoch added to the capture's times to stamp frames (< 0: wall time at "
                     "the first frame)", "s", max=2.0**31, max_open=True, numeric=True, expected="an epoch")
PLATE_SAMPLES = Param("plate_samples", "frame", "'frame': plates box-averaged per camera frame; 'all': every plate "
                      "sample", choices=PLATE_MODES)
PLATE_TOPICS = Param("plate_topics", False, f"also publish each plate on topics of its own "
                     f"({wire.FORCEPLATE_PREFIX}<n>/wrench and /cop) besides {wire.FORCEPLATES_TOPIC}")
PORT = Param("port", 1, "TCP port", min=1, max=65535, expected="a TCP port")

_ro = lambda p: replace(p, read_only=True)  # noqa: E731

DYNAMICS = ParamTable("dynamics", (
    Param("subject", "", "subject.yaml from 'legfoot calibrate' (required; gives the side)"),
    PLATES,
    Param("filtered", False, "subscribe the filter node's outputs (mode prefiltered)"),
    Param("markers_topic", "", "marker cloud topic ('' = by 'filtered')"),
    Param("inputs_namespace", "", "namespace of the input topics ('' = the node's own; a leg's node of a both-legs "
          "graph runs in <ns>/<side> and reads <ns>)"),
    Param("mode", "fixed_lag", "the leg processor's filter stage (prefiltered: filtered upstream)",
          choices=DYNAMICS_MODES),
    LAG_FRAMES,
    LAG_MS,
    LATE_MS,
    Param("controller", True, f"the controller estimate on {wire.JOINT_STATES_BEST_EFFORT_TOPIC} (false: a copy of "
          f"{wire.JOINT_STATES_TOPIC})"),
    Param("controller_max_age_ms", CONTROLLER_MAX_AGE_MS_DEFAULT, "a controller estimate older than this at publish "
          "is not sent (counted)", "ms", min=1.0, max=10_000.0, expected="an age of"),
    RATE_HZ,
    replace(THRESHOLD_N, read_only=False),
    SUMMARY_PATH,
    TIMING_PATH,
    Param("upstream_settle_frames", -1, "mode prefiltered: frames the upstream filter takes to settle after a "
          "restart (its core.leg.settle_frames; -1 = as a causal filter at the stream's rate)", min=0,
          unset=-1, expected="a whole number of frames"),
    Param("reaction_topics", False, f"also publish each joint's reaction as a WrenchStamped of its own "
          f"({wire.reaction_topic('knee')}, ...: 5 messages per frame more; the cloud {wire.REACTIONS_TOPIC} always)"),
    Param("visualization_rate_hz", 30.0, f"at most this many MarkerArrays per second of capture time on "
          f"{wire.VISUALIZATION_TOPIC} (0 = off)", "Hz", min=0.0, max=1000.0, expected="a rate"),
))

FILTER = ParamTable("filter", (
    Param("mode", "fixed_lag", "fixed_lag: zero phase over a sliding window; causal: one pass, its delay "
          "compensated", choices=FILTER_MODES),
    LAG_FRAMES,
    LAG_MS,
    LATE_MS,
    RATE_HZ,
    Param("marker_cutoff_hz", 6.0, "marker cutoff", "Hz", min=0.0, min_open=True, expected="a cutoff"),
    Param("force_cutoff_hz", 16.0, "force-plate cutoff", "Hz", min=0.0, min_open=True, expected="a cutoff"),
    THRESHOLD_N,
    PLATES,
    replace(SUMMARY_PATH, description="JSON summary written at shutdown ('' none)"),
    TIMING_PATH,
))

CONTROLLER = ParamTable("orthosis_controller", (
    Param("gain", 0.3, "fraction of the plantarflexion moment to assist", min=0.0, max=1.0, read_only=False,
          expected="a fraction"),
    Param("max_torque_nm", 30.0, "torque limit", "N·m", min=0.0, min_open=True, read_only=False,
          expected="a torque"),
    Param("max_rate_nm_s", 500.0, "torque rate limit", "N·m/s", min=0.0, min_open=True, read_only=False,
          expected="a rate"),
))

MARKER_SOURCE = ParamTable("marker_source", (
    Param("input", "", "capture file (.c3d/.tsv/.trc) or rosbag2 directory (required)"),
    Param("markers", "", "marker map: shipped name (e.g. chiba_msfoot) or YAML path; needed for capture files"),
    Param("static", "", "static trial file for static-cluster markers ('' none)"),
    Param("marker_units", "", "mm, cm or m: the capture files' marker unit in place of theirs ('' : theirs, checked "
          "against the data)"),
    Param("rate", 1.0, "replay rate factor: 1.0 real time, 2.0 twice as fast, 0 as fast as possible", min=0.0,
          numeric=True, read_only=False, expected="a replay rate factor"),
    Param("loop", False, "repeat the trial forever", read_only=False),
    Param("loop_for_s", 0.0, "with loop: stop repeating after this much wall time (the pass under way is "
          "completed; 0: never)", "s", min=0.0, numeric=True, expected="a wall time"),
    Param("start_s", 0.0, "start of the replayed window, trial time from the first frame", "s", min=0.0,
          numeric=True, expected="a trial time"),
    Param("stop_s", -1.0, "end of the replayed window, trial time (< 0: to the end)", "s", numeric=True),
    replace(WAIT_FOR_SUBSCRIBERS, description=f"hold playback until this many subscribers are matched on "
            f"{wire.MARKERS_TOPIC}"),
    replace(STAMP_ORIGIN, description="epoch added to trial time to stamp frames (< 0: wall time at playback "
            "start)"),
    PLATE_SAMPLES,
    PLATE_TOPICS,
    QOS_DEPTH,
    replace(LATE_MS, description="a frame published more than this after it was due is counted late",
            numeric=True),
    Param("exit_when_done", False, "end the process once the done message is acknowledged"),
    _ro(replace(SUMMARY_PATH, description="the done summary (JSON) is also written to this file ('' none)")),
    _ro(replace(TIMING_PATH, description="per-frame publish times (.npy, nodes._timing) written at exit ('' none)")),
))

QTM_SOURCE = ParamTable("qtm_source", (
    Param("qtm_host", "127.0.0.1", "QTM RT server host name or address"),
    replace(PORT, name="qtm_port", default=22223, description="QTM RT server TCP port (22223: little endian)"),
    Param("markers", "", "marker map: shipped name or YAML path (required)"),
    Param("static", "", "static trial for static-cluster markers ('' none)"),
    replace(PLATE_SAMPLES, description="'frame': plates box-averaged per camera frame; 'all': every force sample"),
    replace(PLATES, description="plates the graph reads (their topics are created before connecting, for "
            "discovery)"),
    PLATE_TOPICS,
    replace(STAMP_ORIGIN, description="epoch added to QTM's timestamps (< 0: wall time at the first frame)"),
    replace(WAIT_FOR_SUBSCRIBERS, description=f"connect to QTM only once this many subscribers are matched on "
            f"{wire.MARKERS_TOPIC}"),
    replace(QOS_DEPTH, description="keep-last depth of the reliable stream topics"),
    Param("queue_size", 4096, "frames buffered between the QTM thread and ROS (handoff 'queue')", min=1,
          expected="a queue size"),
    Param("handoff", "inline", "'inline': each frame is mapped and published in the QTM client's thread as it "
          "arrives (no thread hand-over: 0.3-0.5 ms less); 'queue': through the bounded queue to a thread of its "
          "own", choices=HANDOFFS),
    _ro(replace(TIMING_PATH, description="per-frame publish times (.npy, nodes._timing)")),
    _ro(replace(SUMMARY_PATH, description="the done summary (JSON) also written here")),
))

RECORDER = ParamTable("recorder", (
    Param("out", "", "output directory: <out>/recording (rosbag2 MCAP), <out>/recorder_summary.json (required)"),
    Param("rrd", "", "rerun .rrd file to write ('' none)"),
    Param("legs", ("",), "sides with a dynamics node of their own in <ns>/<side> (both legs at once: right, left; "
          "[''] none): their outputs are subscribed at once and their done documents awaited"),
    Param("topics", RECORDER_TOPICS, "topic names or fnmatch patterns to record"),
    Param("exclude", RECORDER_EXCLUDE, "topic names or fnmatch patterns not to record ([''] none)"),
    Param("spawn_viewer", False, "also stream to a rerun viewer started on 127.0.0.1"),
    replace(PORT, name="viewer_port", default=9876, description="port of the spawned rerun viewer"),
    replace(QOS_DEPTH, description="keep-last depth of the reliable subscriptions"),
    Param("poll_period_ms", 10.0, "take the stream topics in batches this often (0: a callback per message)", "ms",
          min=1.0, max=1000.0, unset=0.0, unset_means="a callback per message", expected="a period of"),
    Param("rerun_period_ms", 100.0, "send the rerun rows kept (rr.send_columns per entity) this often, wall time "
          "(0: after every message or poll)", "ms", min=1.0, max=10_000.0, unset=0.0,
          unset_means="after every message", expected="a period of"),
    Param("announced_wait_s", 15.0, "at the end, wait at most this long for joint states the dynamics node's done "
          "document announced and the recorder has not yet received", "s", min=0.0, max=600.0, expected="a wait of"),
    Param("chunk_period_s", CHUNK_PERIOD_S, "write (and flush) the open MCAP chunk at least this often: a recorder "
          "killed loses at most about this much (legfoot recording recover DIR)", "s", min=0.05, max=60.0,
          expected="a period of"),
    Param("overwrite", False, "replace an existing <out>/recording"),
    Param("segment", 0, "0: write <out>/recording; n > 0 (a recorder restarted by its launcher): write "
          "<out>/recording.<n> (replacing an earlier run's) and the rrd as <name>.<n>.rrd, the first left as it was "
          "cut", min=0, max=1000, expected="a segment number"),
    Param("executor", "events", "'events' (rclpy.experimental.EventsExecutor, the faster) or 'single_threaded' "
          "(rclpy.executors.SingleThreadedExecutor)", choices=EXECUTORS),
    Param("ready_when_matched", ("",), f"topics whose publishers must be matched before "
          f"{wire.ready_topic('recorder')} says ready ([''] none)"),
))

TABLES: Final = {t.node: t for t in (MARKER_SOURCE, QTM_SOURCE, FILTER, DYNAMICS, RECORDER, CONTROLLER)}
"""Every node's table by its role (``wire.NODE_NAMES`` keys; the controller ``orthosis_controller``)."""


def markdown(tables: Sequence[ParamTable] | None = None) -> str:
    """The parameter tables of ``docs/ros-interface.md`` (one per node: name, type, default,
    range or choices, unit, read-only, description)."""
    out: list[str] = []
    for t in tables or list(TABLES.values()):
        out += [f"### `{t.node}`", "", "| parameter | type | default | range / choices | unit | set at run time | "
                "description |", "|---|---|---|---|---|---|---|"]
        for p in t:
            kind = {bool: "bool", int: "int", float: "double", str: "string", tuple: "string[]"}[p.kind]
            if p.numeric:
                kind += " (or int)"
            rng = p.range_text().replace("|", "\\|")
            out.append(f"| `{p.name}` | {kind} | `{p.default_text()}` | {rng} | {p.unit} | "
                       f"{'no' if p.read_only else 'yes'} | {p.description.replace('|', chr(92) + '|')} |")
        out.append("")
    return "\n".join(out).rstrip() + "\n"


DOC_BEGIN: Final = "<!-- parameters: generated by `python -m legfoot_ros.wire.node_params`, do not edit by hand -->\n"
DOC_END: Final = "<!-- end of the generated parameters -->\n"


def update_page(text: str) -> str:
    """``text`` (docs/ros-interface.md) with the part between :data:`DOC_BEGIN` and :data:`DOC_END`
    replaced by :func:`markdown`."""
    head, begin, rest = text.partition(DOC_BEGIN)
    _, end, tail = rest.partition(DOC_END)
    if not begin or not end:
        raise ValueError(f"expected the markers {DOC_BEGIN.strip()!r} and {DOC_END.strip()!r} in the page")
    return head + DOC_BEGIN + markdown() + DOC_END + tail


if __name__ == "__main__":  # python -m legfoot_ros.wire.node_params [--update docs/ros-interface.md]
    if sys.argv[1:2] == ["--update"] and len(sys.argv) == 3:
        from pathlib import Path

        page = Path(sys.argv[2])
        page.write_text(update_page(page.read_text()))
    else:
        print(markdown(), end="")
