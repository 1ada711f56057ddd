"""What a graph run (``legfoot replay``, ``legfoot live``) lost, by cause, from the nodes'
summaries: one rule for both launchers' last console lines and exit status.

A loss is something the graph failed to deliver that the input had: a frame without a joint
state, a frame whose plate messages came too late for it (it went without them: no kinetics),
a message the recorder did not write, a frame a node failed on. Faults of the input itself
(values beyond measurement, unreadable messages) are counted too, but as the input's
(``input_faults``): they say what came, not what the graph dropped.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

__all__ = ["graph_losses", "input_faults_of", "loss_lines"]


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


def input_faults_of(summary: Mapping) -> dict[str, int]:
    """The input's faults the nodes counted (unreadable messages, screened values), by kind."""
    out: dict[str, int] = {}
    for label, d in _nodes(summary):
        for topic, n in (d.get("messages_malformed_by_topic") or {}).items():
            out[f"{label}: unreadable {topic} messages"] = _count(n)
        for kind, n in (d.get("frames_screened") or {}).items():
            out[f"{label}: frames with {kind.replace('_', ' ')}"] = _count(n)
        out[f"{label}: frames out of order"] = _count(d.get("frames_dropped_out_of_order"))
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
