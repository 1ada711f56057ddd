"""The contract's QoS data (:class:`legfoot_ros.wire.Qos`) as rclpy profiles."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from legfoot_ros import wire

_RELIABILITY = {"reliable": ReliabilityPolicy.RELIABLE, "best_effort": ReliabilityPolicy.BEST_EFFORT}
_DURABILITY = {"volatile": DurabilityPolicy.VOLATILE, "transient_local": DurabilityPolicy.TRANSIENT_LOCAL}
_HISTORY = {"keep_last": HistoryPolicy.KEEP_LAST, "keep_all": HistoryPolicy.KEEP_ALL}


def profile(qos: wire.Qos) -> QoSProfile:
    """A new ``QoSProfile`` of the contract's ``qos`` (a fresh object: the caller may change it)."""
    return QoSProfile(reliability=_RELIABILITY[qos.reliability], durability=_DURABILITY[qos.durability],
                      history=_HISTORY[qos.history], depth=qos.depth)


def stream(depth: int = wire.STREAM_DEPTH) -> QoSProfile:
    """Reliable, volatile, keep last ``depth`` (:data:`wire.STREAM_QOS`)."""
    return profile(wire.stream_qos(depth))


def latched() -> QoSProfile:
    """Reliable, transient local, keep last 1 (:data:`wire.LATCHED_QOS`)."""
    return profile(wire.LATCHED_QOS)


def control() -> QoSProfile:
    """Best effort, keep last 1 (:data:`wire.CONTROL_QOS`)."""
    return profile(wire.CONTROL_QOS)


def wire_name(node, topic: str, namespace: str | None = None) -> str:
    """The name on the wire of the canonical ``topic`` (``wire.in_namespace``) for ``node``: under
    its ROS namespace (``/legfoot`` when it was started without one), or under ``namespace``."""
    return wire.in_namespace(topic, node.get_namespace() if namespace is None else namespace)
