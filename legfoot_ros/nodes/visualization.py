"""What ROS viewers (rviz2, Foxglove) draw of one frame: the ``visualization_msgs/Marker`` list
of :data:`legfoot_ros.wire.VISUALIZATION_TOPIC`, as plain data (no rclpy here;
``messages.marker_array_msg`` makes the MarkerArray of it).

Every marker is in :data:`legfoot_ros.wire.LAB_FRAME` (``lab``, Z up), positions and scales in
m, colours RGBA 0..1, action ADD, one namespace per kind with stable ids:

* ``markers`` id 0: SPHERE_LIST of the leg's 13 protocol markers (NaN markers left out);
* ``segments`` id 0: LINE_LIST of :data:`SEGMENT_LINES` between the model's points in the solved
  configuration (toes, midfoot, rear foot, talus, leg);
* ``grf`` id 0: ARROW from the COP, points [cop, cop + :data:`GRF_ARROW_M_PER_N` · force];
* ``reaction`` id i (i in ``wire.REACTION_JOINTS`` order: mtp, midtarsal, talocalcaneal,
  talocrural, knee): ARROW from the joint centre (:data:`JOINT_POINT_SLOTS`), points
  [p, p + :data:`REACTION_ARROW_M_PER_N` · force of the proximal on the distal body].

A frame without kinetics (or without markers, or the foot off the plates for the GRF) sends a
DELETE of each marker it cannot draw, so the viewer does not keep a stale one; the ``lifetime``
(:func:`lifetime_s`, a few publish periods) removes what a lost message would leave.
:class:`RateLimiter` decimates the frames to at most ``rate_hz`` on the frames' stamps.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np

from legfoot_ros.core.model import SLOTS
from legfoot_ros.wire import LAB_FRAME, REACTION_JOINTS

__all__ = ["VisualizationError", "MarkerSpec", "ARROW", "LINE_LIST", "SPHERE_LIST", "ADD", "DELETE",
           "GRF_ARROW_M_PER_N", "REACTION_ARROW_M_PER_N", "SEGMENT_LINES", "JOINT_POINT_SLOTS",
           "NS_MARKERS", "NS_SEGMENTS", "NS_GRF", "NS_REACTION", "LIFETIME_PERIODS", "lifetime_s",
           "frame_markers", "points_of", "joint_centres", "RateLimiter"]


class VisualizationError(ValueError):
    """Arrays of the wrong shape for a frame's markers, or a bad rate."""


ARROW: Final = 0        # visualization_msgs/msg/Marker.ARROW
LINE_LIST: Final = 5    # Marker.LINE_LIST
SPHERE_LIST: Final = 7  # Marker.SPHERE_LIST
ADD: Final = 0          # Marker.ADD
DELETE: Final = 2       # Marker.DELETE

GRF_ARROW_M_PER_N: Final = 1e-3
"""Length of the GRF arrow per newton: 1 mm/N (as ``outputs.rerun_log``)."""
REACTION_ARROW_M_PER_N: Final = 1e-3
"""Length of a joint reaction arrow per newton: 1 mm/N (as ``outputs.rerun_log``)."""

NS_MARKERS: Final = "markers"
NS_SEGMENTS: Final = "segments"
NS_GRF: Final = "grf"
NS_REACTION: Final = "reaction"

SEGMENT_LINES: Final[tuple[tuple[str, str], ...]] = (
    ("P1", "P2"), ("P3", "P4"), ("P5", "P6"), ("P6", "P7"), ("P7", "P8"), ("P8", "P9"))
"""Model points joined by the segments' lines: toes, midfoot, rear foot (P5-P6-P7), talus, leg."""
JOINT_POINT_SLOTS: Final[dict[str, str]] = {"mtp": "P2", "midtarsal": "P4", "talocalcaneal": "P7",
                                            "talocrural": "P8", "knee": "P9"}
"""The model point at each reaction joint's centre (= ``outputs.process_recording.JOINT_POINTS``)."""

LIFETIME_PERIODS: Final = 3
"""A marker's lifetime in publish periods (:func:`lifetime_s`)."""

_MARKER_DIAMETER_M = 0.014
_LINE_WIDTH_M = 0.01
_ARROW_SCALE_M = (0.008, 0.016, 0.02)  # shaft diameter, head diameter, head length
_COLORS = {NS_MARKERS: (1.0, 0.85, 0.1, 1.0), NS_SEGMENTS: (0.55, 0.65, 0.8, 1.0),
           NS_GRF: (0.1, 0.8, 0.2, 1.0), NS_REACTION: (0.9, 0.2, 0.2, 1.0)}
_SCALES = {NS_MARKERS: (_MARKER_DIAMETER_M,) * 3, NS_SEGMENTS: (_LINE_WIDTH_M, 0.0, 0.0),
           NS_GRF: _ARROW_SCALE_M, NS_REACTION: _ARROW_SCALE_M}
_TYPES = {NS_MARKERS: SPHERE_LIST, NS_SEGMENTS: LINE_LIST, NS_GRF: ARROW, NS_REACTION: ARROW}
_LINE_SLOTS = np.array([SLOTS.index(p) for line in SEGMENT_LINES for p in line])
_JOINT_SLOTS = np.array([SLOTS.index(JOINT_POINT_SLOTS[j]) for j in REACTION_JOINTS])


@dataclass(frozen=True)
class MarkerSpec:
    """One ``visualization_msgs/Marker``: ``points`` (N, 3) m in ``frame_id``; ``scale`` m (the
    type's meaning: sphere diameters, line width, arrow shaft/head diameter and head length);
    ``color`` RGBA 0..1; ``lifetime_s`` 0 = forever. A DELETE has no points."""

    ns: str
    id: int
    type: int
    action: int
    points: np.ndarray
    scale: tuple[float, float, float]
    color: tuple[float, float, float, float]
    lifetime_s: float
    frame_id: str = LAB_FRAME


def lifetime_s(rate_hz: float) -> float:
    """Lifetime of the markers published at ``rate_hz``: :data:`LIFETIME_PERIODS` periods, s."""
    if not rate_hz > 0.0:
        raise VisualizationError(f"rate_hz: expected > 0 Hz, got {rate_hz!r}")
    return LIFETIME_PERIODS / float(rate_hz)


def _spec(ns: str, i: int, points: np.ndarray | None, life: float) -> MarkerSpec:
    if points is None:
        return MarkerSpec(ns, i, _TYPES[ns], DELETE, np.zeros((0, 3)), _SCALES[ns], _COLORS[ns], life)
    return MarkerSpec(ns, i, _TYPES[ns], ADD, points, _SCALES[ns], _COLORS[ns], life)


def _shape(name: str, value: object, shape: tuple[int, ...]) -> np.ndarray | None:
    if value is None:
        return None
    a = np.asarray(value, dtype=float)
    if a.shape != shape:
        raise VisualizationError(f"{name}: expected shape {shape}, got {a.shape}")
    return a


def points_of(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(segment line end points (2L, 3), joint centres (5, 3)) of a solved configuration ``q``
    (63,), m, lab frame."""
    p = _shape("q", q, (3 * len(SLOTS),)).reshape(-1, 3)
    return p[_LINE_SLOTS], p[_JOINT_SLOTS]


def joint_centres(q: np.ndarray) -> np.ndarray:
    """The joint centres (5, 3) of :data:`JOINT_POINT_SLOTS` in ``wire.REACTION_JOINTS`` order of a
    solved configuration ``q`` (63,), m, lab frame: where the reaction arrows start, and the
    points of the reactions cloud."""
    return _shape("q", q, (3 * len(SLOTS),)).reshape(-1, 3)[_JOINT_SLOTS]


def frame_markers(markers_m: np.ndarray, *, q: np.ndarray | None = None, cop_m: np.ndarray | None = None,
                  grf_n: np.ndarray | None = None, reaction_forces_n: np.ndarray | None = None,
                  lifetime: float = 0.1) -> list[MarkerSpec]:
    """The markers of one frame (module docstring): ``markers_m`` (13, 3) m with NaN rows left
    out; ``q`` (63,) the solved configuration, None without kinetics; ``cop_m`` (3,) and
    ``grf_n`` (3,) the foot's COP and ground reaction force, None (or NaN) off the plates;
    ``reaction_forces_n`` (5, 3) N in ``wire.REACTION_JOINTS`` order, None without kinetics.
    Always the same (ns, id) set, what cannot be drawn as DELETE; lifetime s."""
    m = np.asarray(markers_m, dtype=float)
    if m.ndim != 2 or m.shape[1] != 3:
        raise VisualizationError(f"markers_m: expected shape (M, 3), got {m.shape}")
    seen = m[np.all(np.isfinite(m), axis=1)]
    out = [_spec(NS_MARKERS, 0, seen if len(seen) else None, lifetime)]
    lines = joints = None
    if q is not None and np.all(np.isfinite(q)):
        lines, joints = points_of(q)
    out.append(_spec(NS_SEGMENTS, 0, lines, lifetime))
    cop, f = _shape("cop_m", cop_m, (3,)), _shape("grf_n", grf_n, (3,))
    grf = None
    if cop is not None and f is not None and np.all(np.isfinite(cop)) and np.all(np.isfinite(f)):
        grf = np.stack([cop, cop + GRF_ARROW_M_PER_N * f])
    out.append(_spec(NS_GRF, 0, grf, lifetime))
    rf = _shape("reaction_forces_n", reaction_forces_n, (len(REACTION_JOINTS), 3))
    for i in range(len(REACTION_JOINTS)):
        arrow = None
        if joints is not None and rf is not None and np.all(np.isfinite(rf[i])):
            arrow = np.stack([joints[i], joints[i] + REACTION_ARROW_M_PER_N * rf[i]])
        out.append(_spec(NS_REACTION, i, arrow, lifetime))
    return out


class RateLimiter:
    """At most ``rate_hz`` frames per second of the frames' stamps: a frame is due when its
    stamp falls in a later 1/rate_hz slot (floor(stamp · rate)) than the last one let through;
    0 Hz lets none through."""

    def __init__(self, rate_hz: float) -> None:
        if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float)) or not rate_hz >= 0.0:
            raise VisualizationError(f"rate_hz: expected >= 0 Hz, got {rate_hz!r}")
        self.rate_hz = float(rate_hz)
        self._slot: int | None = None

    def due(self, stamp_ns: int) -> bool:
        if self.rate_hz <= 0.0:
            return False
        slot = int(stamp_ns) * self.rate_hz // 1e9
        if self._slot is not None and slot <= self._slot:
            return False
        self._slot = int(slot)
        return True
