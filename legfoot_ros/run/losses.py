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
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

__all__ = ["graph_losses", "graph_late", "input_faults_of", "late_line", "loss_lines"]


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


def graph_losses(summary: Mapping) -> dict[str, int]:
    """Losses by cause (non-zero only), e.g. ``{"frames without a joint state": 3, "dynamics:
    frames that went without late plate messages": 12}``."""
    out: dict[str, int] = {}
    missing = (summary.get("frames_missing") or {}).get("frames")
    out["frames without a joint state"] = _count(missing)
    for label, d in _nodes(summary):
        out[f"{label}: frames that went without their late plate messages (no kinetics)"] = _count(
            d.get("incomplete_frames"))
        out[f"{label}: plate messages after their frame had gone"] = _count(d.get("messages_late"))
        out[f"{label}: marker frames stamped at or before one already processed"] = _count(d.get("frames_late"))
        out[f"{label}: frames dropped before the labels came"] = _count(d.get("frames_dropped_without_labels"))
        out[f"{label}: frames that failed"] = _count(d.get("frames_failed"))
    f = summary.get("filter_node") or {}
    out["filter: frames that went without their late plate messages"] = _count(f.get("incomplete_frames"))
    out["filter: frames that failed"] = _count(f.get("frames_failed"))
    out["filter: marker frames stamped at or before one already filtered"] = _count(f.get("frames_late"))
    r = summary.get("recorder_node") or {}
    out["recorder: messages not recorded"] = _count(r.get("missed"))
    out["recorder: messages it could not write"] = _count(
        {k: v for k, v in (r.get("skipped") or {}).items() if v and k in (r.get("received") or {})})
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
        out[f"{label}: frames out of order"] = _count(d.get("frames_dropped_out_of_order"))
        out[f"{label}: restarts at a marker jump"] = _count(d.get("marker_jumps"))
    return {k: v for k, v in out.items() if v}


def loss_lines(summary: Mapping) -> list[str]:
    """The console's last lines: what was lost (or that nothing was), then the input's faults."""
    losses = graph_losses(summary)
    lines = ["  lost      nothing" if not losses else
             "  lost      " + "; ".join(f"{k} {v}" for k, v in losses.items())]
    faults = input_faults_of(summary)
    if faults:
        lines.append("  input     " + "; ".join(f"{k} {v}" for k, v in faults.items()))
    return lines
