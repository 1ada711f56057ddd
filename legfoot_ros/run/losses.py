"""What a graph run (``legfoot replay``, ``legfoot live``) lost, by cause, from the nodes'
summaries: one rule for both launchers' last console lines and exit status.

Lateness has its own rule (``graph_late``, ``late_line``): a frame a stage published more than
``late_ms`` past its stated delay (``nodes._age``); a run with late frames ends with exit status 1
too: it did not keep real time.

A loss is something the graph failed to deliver that the input had: a frame without a joint
state, a frame whose plate messages came too late for it (it went without them: no kinetics),
a message the recorder did not write, a frame a node failed on. Faults of the input itself
(values beyond measurement, unreadable messages) are counted too, but as the input's
(``input_faults``): they say what came, not what the graph dropped.

Every stage that ran here (the summary's ``nodes``) must have left its summary: one that is
missing or unreadable is itself a loss naming the stage (its counts are unknown), and so are frames
without a joint state that could not be counted (``frames_missing`` null: a recording that cannot
be read, no source timing marks) and a recording left unfinished (a recorder killed or a full
disk: the loss names ``legfoot recording recover``). Every counter a stage reports is in one of the
tables below: a loss (:data:`SOURCE_LOSSES`, ...), an input fault, or neither (counts of what was
done, stated in :data:`NOT_LOSSES`); ``test_reliability_loss_counters`` checks the nodes' summaries against them.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

__all__ = ["DYNAMICS_FAULTS", "DYNAMICS_LOSSES", "FILTER_LOSSES", "SOURCE_LOSSES", "STAGE_SUMMARY_FILES", "graph_losses", "graph_late",
           "input_faults_of", "late_line", "loss_lines", "stage_summary_problems"]

STAGE_SUMMARY_FILES = {"source": "source_summary.json", "filter": "filter_summary.json",
                       "recorder": "recorder_summary.json"}
"""The summary file of each stage but the dynamics nodes (``dynamics_summary.json``, or
``dynamics_<side>_summary.json`` per leg)."""

SUMMARY_ERROR = "summary_error"
"""The key a launcher puts in a stage's summary it could not read (``runner.node_summaries``):
the file and why."""

SOURCE_LOSSES = {
    "frames_dropped": "source: frames it failed to publish",
    "frames_failed": "source: frames it could not publish",
    "queue_dropped": "source: frames dropped from its full queue",
    "internal_errors": "source: frames lost to its internal errors",
}
"""A source's counters (marker source, QTM source) of frames it had and did not publish."""

_IN_NOT_PUBLISHED = frozenset({"frames_failed", "queue_dropped"})
"""The counters a source that states ``frames_not_published`` by cause (the QTM source) counts
there too (as ``failed`` and ``queue_full``): read once."""

FILTER_LOSSES = {
    "incomplete_frames": "filter: frames that went without their late plate messages",
    "frames_failed": "filter: frames that failed",
    "messages_late": "filter: plate messages after their frame had gone",
    "frames_late": "filter: marker frames stamped at or before one already filtered",
    "frames_dropped": "filter: frames it dropped",
    "frames_after_done": "filter: frames that came after the end of the stream",
}

DYNAMICS_LOSSES = {
    "incomplete_frames": "frames that went without their late plate messages (no kinetics)",
    "messages_late": "plate messages after their frame had gone",
    "frames_late": "marker frames stamped at or before one already processed",
    "frames_dropped_without_labels": "frames dropped before the labels came",
    "frames_failed": "frames that failed",
    "frames_missing": "frames its source announced that never came",
}
"""A dynamics node's counters of loss (each prefixed with the node's label)."""

DYNAMICS_FAULTS = {
    "frames_dropped_out_of_order": "frames out of order",
    "marker_jumps": "restarts at a marker jump",
}
"""A dynamics node's counters of what its input did wrong (each prefixed with the node's label;
besides its ``frames_screened`` and ``messages_malformed_by_topic``, by kind)."""

SOURCE_FAULTS = {
    "frames_skipped": "source: frames the input skipped (QTM frame numbers)",
    "frames_unmapped": "source: frames whose markers the map could not label",
    "duplicates": "source: repeated frames dropped",
    "stepped_back": "source: frames numbered back dropped",
    "packets_malformed": "source: unreadable QTM packets",
    "protocol_errors": "source: connections dropped for a bad packet",
    "silent_streams": "source: streams that went silent (the connection reopened)",
}
"""A source's counters of what its input sent wrong (input faults, not losses)."""

NOT_LOSSES = {
    "source": {"marker_frames", "published", "passes", "frames_received", "connections", "reconnects",
               "connection_losses", "measurement_restarts", "connect_failures", "label_changes",
               "adapter_frames_skipped", "timestamps_back", "stamp_rebases", "last_frame_number", "frames_late",
               "frames_total", "packets_refused"},
    "filter": {"lag_frames", "delay_frames", "frames_in", "frames_out", "messages_malformed",
               "messages_malformed_by_topic", "frames_screened", "stream_restarts", "marker_jumps"},
    "dynamics": {"frames_in", "frames_out", "frames_without_kinetics", "frames_shared_plate",
                 "messages_malformed", "frames_implausible", "frames_settling", "frames_not_solved", "stream_restarts",
                 "stamp_gaps", "joint_states_published", "frames_with_kinetics", "visualizations_published",
                 "frames_late_published", "lag_frames", "frames_expected"},
    "recorder": {"written", "messages", "received", "joint_states_announced", "source_announced", "rerun_rows"},
}
"""The counts each stage reports that are neither a loss nor an input fault: what it did (frames
in and out, messages written), the input's faults counted by their kinds elsewhere
(``messages_malformed`` is the sum of ``messages_malformed_by_topic``), the lateness rule's
(``frames_late`` of a source, ``frames_late_published``: ``graph_late``), the quality of
results (frames without kinetics: flagged in the joint states), the restarts of the estimates,
announced totals, the parts of a sum stated elsewhere (a source's ``packets_refused`` are among its
``protocol_errors``; a filter node's ``marker_jumps`` among its ``stream_restarts``, and the dynamics
node behind it counts the same seams as input faults)."""

STAGE_COUNTERS = {
    "source": {**SOURCE_LOSSES, **SOURCE_FAULTS, "frames_not_published": ""},
    "filter": FILTER_LOSSES,
    "dynamics": {**DYNAMICS_LOSSES, **DYNAMICS_FAULTS, "frames_screened": "", "messages_malformed_by_topic": ""},
    "recorder": {"missed": "", "skipped": "", "not_written": ""},
}
"""The counters each stage's summary has that the loss rule (or ``input_faults_of``) reads."""


def unclassified_counters(stage: str, doc: Mapping) -> list[str]:
    """The keys of a stage's summary ``doc`` that hold a count (an int, or a mapping of them) and
    that the loss rule neither reads nor states as :data:`NOT_LOSSES`: each one a counter that
    would not reach the rule (``test_losses`` checks that there are none)."""
    known = set(STAGE_COUNTERS[stage]) | NOT_LOSSES[stage]
    return sorted(k for k, v in doc.items() if k not in known and _is_count(v))


def _is_count(value: object) -> bool:
    if isinstance(value, bool):
        return False
    if isinstance(value, int):
        return True
    return isinstance(value, Mapping) and bool(value) and all(_is_count(v) for v in value.values())


def _nodes(summary: Mapping) -> Iterable[tuple[str, Mapping]]:
    """(label, dynamics node summary) per dynamics node of the run."""
    if summary.get("legs"):
        for side, leg in summary["legs"].items():
            yield f"dynamics {side}", leg.get("dynamics_node") or {}
    else:
        yield "dynamics", summary.get("dynamics_node") or {}


def _count(value: object) -> int:
    if isinstance(value, bool):
        return 0
    if isinstance(value, int):
        return value
    if isinstance(value, Mapping):
        return sum(_count(v) for v in value.values())
    return 0


def _unreadable(d: Mapping) -> str | None:
    """The reason a stage's summary could not be read (None: it was)."""
    why = d.get(SUMMARY_ERROR)
    return str(why) if why else None


def stage_summary_problems(summary: Mapping) -> dict[str, str]:
    """The stages that ran here (``summary["nodes"]``) whose summary is missing or unreadable:
    loss text -> 'no summary' / 'summary unreadable'. A summary without ``nodes`` (an older
    document) is not checked."""
    ran = summary.get("nodes")
    if not isinstance(ran, (list, tuple)):
        return {}
    out: dict[str, str] = {}
    stages: list[tuple[str, Mapping | None, str]] = [
        (role, summary.get(f"{role}_node"), STAGE_SUMMARY_FILES[role]) for role in ("source", "filter", "recorder")
        if role in ran]
    if "dynamics" in ran:
        if summary.get("legs"):
            stages += [(f"dynamics {side}", leg.get("dynamics_node"), f"dynamics_{side}_summary.json")
                       for side, leg in summary["legs"].items()]
        else:
            stages.append(("dynamics", summary.get("dynamics_node"), "dynamics_summary.json"))
    for label, d, name in stages:
        if not d:
            out[f"{label}: no summary ({name} not written; its counts are unknown)"] = "no summary"
        elif _unreadable(d):
            out[f"{label}: summary unreadable ({_unreadable(d)}; its counts are unknown)"] = "summary unreadable"
    return out


def _frames_missing_loss(summary: Mapping) -> tuple[str, int | str] | None:
    """Frames without a joint state: their count, or why they could not be counted (a loss
    too) when the source ran here or the recording could not be read; None when measured on
    another host."""
    fm = summary.get("frames_missing") or {}
    n = fm.get("frames")
    if isinstance(n, int) and not isinstance(n, bool):
        return ("frames without a joint state", n) if n else None
    if fm.get("error"):
        return "frames without a joint state", f"not counted ({fm['error']})"
    ran = summary.get("nodes")
    if isinstance(ran, (list, tuple)) and "source" in ran and "not measured on this host" not in str(fm.get("from")):
        return "frames without a joint state", f"not counted ({fm.get('why') or 'no measurement of them'})"
    return None


def graph_losses(summary: Mapping) -> dict[str, int | str]:
    """Losses by cause (non-zero only), e.g. ``{"frames without a joint state": 3, "dynamics:
    frames that went without late plate messages": 12}``; a loss that could not be counted (a
    stage without its summary, frames without a joint state in a recording that cannot be
    read, a recording left unfinished) has a text for its value in place of a count."""
    out: dict[str, int | str] = {}
    missing = _frames_missing_loss(summary)
    if missing is not None:
        out[missing[0]] = missing[1]
    out.update(stage_summary_problems(summary))
    src = summary.get("source_node") or {}
    by_cause = src.get("frames_not_published")
    for key, text in SOURCE_LOSSES.items():
        if isinstance(by_cause, Mapping) and key in _IN_NOT_PUBLISHED:
            continue  # the QTM source states these among its causes below
        out[text] = _count(src.get(key))
    for cause, n in (by_cause.items() if isinstance(by_cause, Mapping) else ()):
        out[f"source: frames not published ({str(cause).replace('_', ' ')})"] = _count(n)
    for label, d in _nodes(summary):
        for key, text in DYNAMICS_LOSSES.items():
            out[f"{label}: {text}"] = _count(d.get(key))
        c = d.get("controller") or {}
        out[f"{label}: controller estimates that failed"] = _count(c.get("failed"))
    f = summary.get("filter_node") or {}
    for key, text in FILTER_LOSSES.items():
        out[text] = _count(f.get(key))
    r = summary.get("recorder_node") or {}
    segs = summary.get("recorder_segments") or {}
    if isinstance(segs.get("missed"), Mapping):
        # the recorder was restarted: what its recordings together lack of what was announced
        out["recorder: messages not recorded"] = _count(segs["missed"])
    else:
        out["recorder: messages not recorded"] = _count(r.get("missed"))
    out["recorder: messages it could not write"] = _count(
        {k: v for k, v in (r.get("skipped") or {}).items() if v and k in (r.get("received") or {})})
    if r.get("write_error"):  # what it did not write is in the segments' count (or below)
        out[f"recorder: writing stopped ({r['write_error']})"] = "stopped"
        if not isinstance(segs.get("missed"), Mapping):
            out["recorder: messages not written after it stopped"] = _count(r.get("not_written"))
    for path in segs.get("unfinished") or []:
        out[f"recorder: {path} left unfinished (run `legfoot recording recover {path}`)"] = "unfinished"
    return {k: v for k, v in out.items() if v}


def _age(d: Mapping) -> Mapping:
    a = d.get("age_at_publish")
    return a if isinstance(a, Mapping) else {}


def graph_late(summary: Mapping) -> dict[str, int]:
    """Frames published late, by stage (non-zero only): more than the stage's ``late_ms`` past
    its stated delay (``nodes._age``): the source playing behind its schedule, the filter's
    and each dynamics node's recorded outputs."""
    out: dict[str, int] = {}
    out["source: frames played late"] = _count(_age(summary.get("source_node") or {}).get("frames_late"))
    out["filter: frames published late"] = _count(_age(summary.get("filter_node") or {}).get("frames_late"))
    for label, d in _nodes(summary):
        out[f"{label}: frames published late"] = _count(_age(d).get("frames_late"))
    return {k: v for k, v in out.items() if v}


def late_line(summary: Mapping) -> str:
    """The console's line on real time: '  late      nothing (...)', the late frames by stage
    with their worst age, or why ages were not measured."""
    late = graph_late(summary)
    bound = summary.get("late_ms") or "the bound"
    worst = [f"{label} max {_age(d).get('max_ms')} ms past capture"
             for label, d in [("source", summary.get("source_node") or {}), ("filter", summary.get("filter_node") or {}),
                              *_nodes(summary)] if _age(d).get("frames_late")]
    if late:
        return "  late      " + "; ".join(f"{k} {v}" for k, v in late.items()) + f" (over {bound} ms past the stated " \
            f"delays: {', '.join(worst)})"
    unmeasured = sorted({d.get("age_not_measured_why") for _, d in _nodes(summary) if d.get("age_not_measured_why")})
    if unmeasured:
        return "  late      not measured: " + "; ".join(unmeasured)
    return f"  late      nothing (every frame within {bound} ms of its stated delay)"


def input_faults_of(summary: Mapping) -> dict[str, int]:
    """The input's faults the nodes counted (unreadable messages, screened values), by kind."""
    out: dict[str, int] = {}
    for label, d in _nodes(summary):
        for topic, n in (d.get("messages_malformed_by_topic") or {}).items():
            out[f"{label}: unreadable {topic} messages"] = _count(n)
        for kind, n in (d.get("frames_screened") or {}).items():
            out[f"{label}: frames with {kind.replace('_', ' ')}"] = _count(n)
        for key, text in DYNAMICS_FAULTS.items():
            out[f"{label}: {text}"] = _count(d.get(key))
    src = summary.get("source_node") or {}
    for key, text in SOURCE_FAULTS.items():
        out[text] = _count(src.get(key))
    return {k: v for k, v in out.items() if v}


def loss_lines(summary: Mapping) -> list[str]:
    """The console's last lines: what was lost (or that nothing was), then the input's faults."""
    losses = graph_losses(summary)
    lines = ["  lost      nothing" if not losses else
             "  lost      " + "; ".join(k if isinstance(v, str) and not v.startswith("not counted") else f"{k} {v}"
                                       for k, v in losses.items())]
    faults = input_faults_of(summary)
    if faults:
        lines.append("  input     " + "; ".join(f"{k} {v}" for k, v in faults.items()))
    return lines
