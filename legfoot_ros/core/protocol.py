"""The 13-marker protocol (thesis chapter V, tables 5.1-5.2) and marker maps.

A marker map says, per side, where each protocol marker M1..M13 comes from in a lab's data:
a label, a combination of labels (midpoint or weighted sum: a landmark the lab did not place),
a marker fixed in a segment cluster's frame during the static trial, or nothing. Applying a map
gives the protocol trajectories and states which markers were measured and which constructed.

Segment frames follow table 5.2, written so that both legs give a right-handed frame with x
forward, y to the subject's left and z up (for a right leg y points medially, for a left leg
laterally): the cross products of table 5.2 are multiplied by the side sign, because a
mirrored leg flips every cross product.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from collections.abc import Callable, Sequence
from typing import Final, cast

import numpy as np
from numpy.typing import NDArray

from .conventions import side_sign
from .errors import LegfootError
from .kernels import packed, streaming as stream_kernels
from .kernels.streaming import MarkerMapTables
from .trial import MarkerData
from .vectors import cross

Array = NDArray[np.float64]

PROTOCOL_MARKERS: Final[tuple[str, ...]] = tuple(f"M{i}" for i in range(1, 14))
STATIC_ONLY: Final[tuple[str, ...]] = ("M10", "M11")
LANDMARKS: Final[dict[str, str]] = {
    "M1": "medial aspect of the hallux",
    "M2": "top of the head of phalanx II",
    "M3": "medial aspect of the head of metatarsal I",
    "M4": "lateral aspect of the head of metatarsal V",
    "M5": "medial apex of the navicular tuberosity",
    "M6": "lateral apex of the cuboid tuberosity",
    "M7": "apex of the medial malleolus",
    "M8": "apex of the lateral malleolus",
    "M9": "posterior aspect of the calcaneus",
    "M10": "super-medial aspect of the talus (static)",
    "M11": "postero-lateral corner of the heel (static)",
    "M12": "medial apex of the head of the tibia",
    "M13": "lateral apex of the head of the fibula",
}
"""Table 5.1."""


class MarkerMapError(LegfootError, ValueError):
    """A marker map is malformed or does not fit the trial (names the map, side and marker)."""


@dataclass(frozen=True)
class MarkerSource:
    """Where one protocol marker comes from.

    kind: "label" (labels[0]), "combination" (sum of weights[i] * labels[i], weights summing to
    1: e.g. a midpoint), "static_cluster" (``static_label`` of the static trial, carried by the
    rigid cluster ``labels``), or "none".
    """

    kind: str
    labels: tuple[str, ...] = ()
    weights: tuple[float, ...] = ()
    static_label: str | None = None

    def describe(self) -> str:
        if self.kind == "label":
            return f"measured ({self.labels[0]})"
        if self.kind == "combination":
            terms = " + ".join(f"{w:g}*{lab}" for w, lab in zip(self.weights, self.labels))
            return f"constructed: {terms}"
        if self.kind == "static_cluster":
            return f"constructed: {self.static_label} of the static trial carried by {', '.join(self.labels)}"
        return "none"


@dataclass
class MarkerMap:
    """A lab's labels mapped onto M1..M13, per side."""

    name: str
    description: str
    sides: dict[str, dict[str, MarkerSource]]
    source: str = ""
    events: dict[str, tuple[str, ...]] = field(default_factory=dict)
    """The lab's file-event labels: {'IC': (...), 'TO': (...), 'ignore': (...)} (any subset;
    ``file_events.event_labels``); empty: the default labels."""

    def side(self, side: str) -> dict[str, MarkerSource]:
        try:
            return self.sides[side]
        except KeyError:
            raise MarkerMapError(f"marker map {self.name!r}: no '{side}' side; it has {sorted(self.sides)}") from None


@dataclass
class ProtocolMarkers:
    """Protocol marker trajectories of one leg: ``positions[M]`` (frames, 3) m, lab frame."""

    side: str
    time_s: Array
    rate_hz: float
    positions: dict[str, Array]
    provenance: dict[str, str] = field(default_factory=dict)
    """M -> 'measured (label)' or 'constructed: ...'; missing markers are absent."""
    raw: dict[str, Array] = field(default_factory=dict)
    """The trajectories before gap filling and filtering, when ``positions`` were processed."""

    @property
    def measured(self) -> list[str]:
        return [m for m in PROTOCOL_MARKERS if self.provenance.get(m, "").startswith("measured")]

    @property
    def constructed(self) -> list[str]:
        return [m for m in PROTOCOL_MARKERS if self.provenance.get(m, "").startswith("constructed")]

    @property
    def missing(self) -> list[str]:
        return [m for m in PROTOCOL_MARKERS if m not in self.positions]

    def has(self, *names: str) -> bool:
        return all(n in self.positions for n in names)


def _cluster_frame(points: list[Array]) -> tuple[Array, Array]:
    """Origin (frames, 3) and orthonormal frame (frames, 3, 3) of three cluster markers."""
    a, b, c = points
    x = b - a
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    n = cross(x, c - a)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    y = cross(n, x)
    return a, np.stack([x, y, n], axis=-1)


def _label_getter(mmap: MarkerMap, side: str, source: str) -> Callable[[str, MarkerData, str], Array]:
    """``get(label, data, what)``: the trajectory of ``label`` in ``data``, or a MarkerMapError
    naming the map, side, protocol marker (``what``), label and where it was looked for."""
    where = f" in {source}" if source else ""

    def get(label: str, data: MarkerData, what: str) -> Array:
        if label not in data.labels:
            raise MarkerMapError(
                f"marker map {mmap.name!r}, {side} {what}: label {label!r} not found{where}; "
                f"the trial has {len(data.labels)} labels, e.g. {data.labels[:12]}")
        columns = [i for i, lab in enumerate(data.labels) if lab == label]
        if len(columns) > 1:  # which one is the marker cannot be told: neither is taken
            raise MarkerMapError(
                f"marker map {mmap.name!r}, {side} {what}: label {label!r} appears {len(columns)} times{where} "
                f"(marker columns {columns}); expected each mapped label once: rename or remove the duplicates")
        return data.trajectory(label)
    return get


def _static_offset(mmap: MarkerMap, side: str, m: str, src: MarkerSource, static: MarkerData | None,
                   get: Callable[[str, MarkerData, str], Array]) -> Array | None:
    """The static-cluster marker's position (3,) in its cluster's frame, m: the mean over the
    static trial's frames where it and its cluster are visible. Without a static trial: None
    for M10/M11 (they exist only there), else a MarkerMapError."""
    if static is None:
        if m in STATIC_ONLY:
            return None
        raise MarkerMapError(f"marker map {mmap.name!r}, {side} {m}: built from the static trial "
                             f"({src.static_label}), but no static trial was given")
    o_s, f_s = _cluster_frame([get(lab, static, f"{m} (static)") for lab in src.labels])
    target = get(src.static_label or "", static, f"{m} (static)")
    local = np.nanmean(np.einsum("nji,nj->ni", f_s, target - o_s), axis=0)
    if not np.all(np.isfinite(local)):
        raise MarkerMapError(f"marker map {mmap.name!r}, {side} {m}: {src.static_label} or its cluster "
                             f"never visible in the static trial")
    return local


def apply_marker_map(markers: MarkerData, mmap: MarkerMap, side: str, *,
                     static: MarkerData | None = None, source: str = "") -> ProtocolMarkers:
    """Protocol trajectories of one leg from a trial's markers.

    Raises ``MarkerMapError`` naming the map, side, protocol marker and label when a label the
    map needs is not in the trial (or in the static trial for static-cluster markers)."""
    spec = mmap.side(side)
    positions: dict[str, Array] = {}
    provenance: dict[str, str] = {}
    get = _label_getter(mmap, side, source)

    for m in PROTOCOL_MARKERS:
        src = spec.get(m, MarkerSource("none"))
        if src.kind == "none":
            continue
        if src.kind == "label":
            positions[m] = get(src.labels[0], markers, m).copy()
        elif src.kind == "combination":
            # a weighted sum of marker arrays (weights and labels are never empty)
            positions[m] = cast(Array, sum(w * get(lab, markers, m) for w, lab in zip(src.weights, src.labels)))
        elif src.kind == "static_cluster":
            local = _static_offset(mmap, side, m, src, static, get)
            if local is None:
                continue
            o_d, f_d = _cluster_frame([get(lab, markers, m) for lab in src.labels])
            positions[m] = o_d + np.einsum("nij,j->ni", f_d, local)
        else:
            raise MarkerMapError(f"marker map {mmap.name!r}, {side} {m}: unknown source kind {src.kind!r}")
        provenance[m] = src.describe()
    return ProtocolMarkers(side, markers.time_s, markers.rate_hz, positions, provenance)


class FrameMarkerMap:
    """:func:`apply_marker_map` of one side for single frames of a fixed label list (a live
    stream): the labels are looked up and the static trial's cluster offsets computed once, so a
    frame costs a gather and a few cluster frames. Same results as ``apply_marker_map`` on a
    one-frame trial (test); raises ``MarkerMapError`` as it does when the labels do not fit."""

    def __init__(self, labels: Sequence[str], mmap: MarkerMap, side: str, *, static: MarkerData | None = None,
                 source: str = "") -> None:
        index = {lab: i for i, lab in enumerate(labels)}
        probe = MarkerData(list(labels), np.full((1, len(labels), 3), np.nan), 1.0, np.zeros(1))
        get = _label_getter(mmap, side, source)
        spec = mmap.side(side)
        gather = np.full(len(PROTOCOL_MARKERS), -1)
        combos: list[tuple[int, Array, Array]] = []   # (row, label indices, weights)
        clusters: list[tuple[int, list[int], Array]] = []   # (row, 3 label indices, offset)
        for k, m in enumerate(PROTOCOL_MARKERS):
            src = spec.get(m, MarkerSource("none"))
            for lab in src.labels:
                get(lab, probe, m)
            if src.kind == "label":
                gather[k] = index[src.labels[0]]
            elif src.kind == "combination":
                combos.append((k, np.array([index[lab] for lab in src.labels]), np.asarray(src.weights)))
            elif src.kind == "static_cluster":
                local = _static_offset(mmap, side, m, src, static, get)
                if local is not None:
                    clusters.append((k, [index[lab] for lab in src.labels], local))
            elif src.kind != "none":
                raise MarkerMapError(f"marker map {mmap.name!r}, {side} {m}: unknown source kind {src.kind!r}")
        width = max([len(idx) for _, idx, _ in combos], default=0)
        combo_idx = np.full((len(combos), width), -1, dtype=np.int64)
        combo_w = np.zeros((len(combos), width))
        for r, (_, idx, w) in enumerate(combos):
            combo_idx[r, :len(idx)], combo_w[r, :len(w)] = idx, w
        self._tables = packed(MarkerMapTables(
            gather=gather, combo_rows=np.array([k for k, _, _ in combos], dtype=np.int64), combo_idx=combo_idx,
            combo_w=combo_w, cluster_rows=np.array([c[0] for c in clusters], dtype=np.int64),
            cluster_labels=np.array([c[1] for c in clusters], dtype=np.int64).reshape(-1, 3),
            cluster_offsets=np.array([c[2] for c in clusters], dtype=float).reshape(-1, 3)))
        self._n_labels = len(labels)

    def positions(self, frame_m: Array) -> Array:
        """Protocol positions (13, 3) (NaN: absent) from one frame's (labels, 3) positions, m
        (compiled: ``kernels.streaming.protocol_frame``)."""
        frame = np.ascontiguousarray(frame_m, dtype=float)
        if frame.shape != (self._n_labels, 3):
            raise MarkerMapError(f"frame: expected ({self._n_labels}, 3) positions, one per label, got {frame.shape}")
        out = np.empty((len(PROTOCOL_MARKERS), 3))
        stream_kernels.protocol_frame(frame, self._tables, out)
        return out


def _unit(v: Array) -> Array:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / n


def _frame(x: Array, z_hint: Array) -> Array:
    """Right-handed frame (frames, 3, 3), columns x, y, z, from an x axis and a vector in the
    x-z plane on the +z side (z = x × (z_hint × x) normalized, y = z × x)."""
    x = _unit(x)
    y = _unit(np.cross(z_hint, x))
    z = np.cross(x, y)
    return np.stack([x, y, z], axis=-1)


SEGMENT_FRAMES: Final[tuple[str, ...]] = ("leg", "leg_malleoli", "rearfoot", "midfoot_1", "midfoot_2", "toes")


def segment_frames(pm: ProtocolMarkers) -> dict[str, Array]:
    """Table 5.2 frames (frames, 3, 3), columns x (forward), y (subject's left), z (up), lab
    frame; only the frames whose markers exist. Also the origins: key ``<frame>_origin``.

    leg: z from the ankle centre to the knee centre, x = z × v_knee (side-signed);
    leg_malleoli: same z, x from the malleolar axis v_talocrural; rearfoot: x from M9 to the
    midtarsal centre, z = v_midtarsal × x; midfoot_1/2: x from the midtarsal to the MTP centre,
    z from v_MTP resp. v_midtarsal; toes: x from the MTP centre to M2 (M1 without M2), z from
    v_MTP. Table 5.2's M2* (x, y of M2 with the height of M1, MODEL-NOTES 6) mixes a toe marker
    with a lab height, so it is not fixed in the toes once they rotate; since angles are measured
    from the reference pose, M2 itself gives the same zero and a frame that moves with the toes."""
    s = side_sign(pm.side)
    p = pm.positions
    out: dict[str, Array] = {}
    if pm.has("M7", "M8", "M12", "M13"):
        ankle = 0.5 * (p["M7"] + p["M8"])
        knee = 0.5 * (p["M12"] + p["M13"])
        z = _unit(knee - ankle)
        lat_knee = p["M13"] - p["M12"]
        lat_ankle = p["M8"] - p["M7"]
        # z × lateral points forward for a right leg; for a left leg lateral is +y: sign s
        out["leg"] = _frame(s * np.cross(z, lat_knee), z)
        out["leg_malleoli"] = _frame(s * np.cross(z, lat_ankle), z)
        out["leg_origin"] = knee
        out["leg_malleoli_origin"] = ankle
    if pm.has("M5", "M6", "M9"):
        mid = 0.5 * (p["M5"] + p["M6"])
        x = mid - p["M9"]
        lat = p["M6"] - p["M5"]
        out["rearfoot"] = _frame(x, s * np.cross(lat, x))
        out["rearfoot_origin"] = p["M9"]
        if pm.has("M3", "M4"):
            mtp = 0.5 * (p["M3"] + p["M4"])
            xm = mtp - mid
            out["midfoot_1"] = _frame(xm, s * np.cross(p["M4"] - p["M3"], xm))
            out["midfoot_2"] = _frame(xm, s * np.cross(lat, xm))
            out["midfoot_1_origin"] = out["midfoot_2_origin"] = mid
    toe = "M2" if pm.has("M2") else "M1"
    if pm.has(toe, "M3", "M4"):
        mtp = 0.5 * (p["M3"] + p["M4"])
        xt = p[toe] - mtp
        out["toes"] = _frame(xt, s * np.cross(p["M4"] - p["M3"], xt))
        out["toes_origin"] = mtp
    return out


THESIS_ANGLE_NAMES: Final[tuple[str, ...]] = (
    "mtp_flexion", "midtarsal_flexion", "midtarsal_abduction", "talocrural_flexion",
    "talocalcaneal_inversion", "midfoot_rotation", "leg_rotation")
"""Table 5.3's phi_1..phi_7, named after the joint motion they measure (thesis order)."""


def _unsigned(a: Array, b: Array) -> Array:
    """atan2(|a × b|, a · b): the unsigned angle between two vectors (frames, 3), rad."""
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.einsum("ni,ni->n", a, b))


def thesis_angles(pm: ProtocolMarkers) -> dict[str, Array]:
    """The thesis's own marker angles, rad, for comparison with the model's joint angles:
    ``table_5_3.<name>`` (kinematic angles, table 5.3: atan2 of the cross and dot products of
    the table 5.2 vectors, minus pi/2, times the table's sign) and ``table_5_5.<name>`` (the
    driver angles of table 5.5; the talocrural one with both vectors projected on the plane
    normal to the malleolar axis). A left leg is mirrored (y -> -y) into a right leg first, so
    the table's right-foot signs mean the same anatomical motion on both sides. Angles whose
    markers are missing are absent."""
    m = {k: v * np.array([1.0, -1.0, 1.0]) if pm.side == "left" else v for k, v in pm.positions.items()}
    right = ProtocolMarkers("right", pm.time_s, pm.rate_hz, m, pm.provenance)
    f = segment_frames(right)
    out: dict[str, Array] = {}
    half = np.pi / 2
    if "leg" in f:
        x_leg, z_leg = f["leg"][:, :, 0], f["leg"][:, :, 2]
        v_tc = _unit(m["M8"] - m["M7"])
        out["table_5_3.leg_rotation"] = _unsigned(x_leg, v_tc) - half
        out["table_5_5.leg_rotation"] = _unsigned(z_leg, v_tc)
    if "rearfoot" in f and "leg" in f:
        x_rf, y_rf, z_rf = (f["rearfoot"][:, :, i] for i in range(3))
        out["table_5_3.talocrural_flexion"] = -(_unsigned(x_rf, z_leg) - half)
        out["table_5_3.talocalcaneal_inversion"] = -(_unsigned(y_rf, z_leg) - half)
        out["table_5_5.talocalcaneal_inversion"] = _unsigned(z_leg, y_rf)
        if pm.has("M5", "M6", "M9"):
            # v_RFT: from the talus (M10/M11 midpoint, else the ankle centre) to the midtarsal centre
            top = 0.5 * (m["M10"] + m["M11"]) if pm.has("M10", "M11") else 0.5 * (m["M7"] + m["M8"])
            v_rft = _unit(0.5 * (m["M5"] + m["M6"]) - top)

            def proj(v: Array) -> Array:
                return v - np.einsum("ni,ni->n", v, v_tc)[:, None] * v_tc

            out["table_5_5.talocrural_flexion"] = _unsigned(proj(z_leg), proj(v_rft))
    if "midfoot_1" in f and "rearfoot" in f:
        x1 = f["midfoot_1"][:, :, 0]
        x2, z2 = f["midfoot_2"][:, :, 0], f["midfoot_2"][:, :, 2]
        out["table_5_3.midtarsal_flexion"] = -(_unsigned(z_rf, x1) - half)
        out["table_5_3.midtarsal_abduction"] = _unsigned(y_rf, x1) - half
        v_mtp = _unit(m["M4"] - m["M3"])
        out["table_5_3.midfoot_rotation"] = _unsigned(z2, v_mtp) - half
        out["table_5_5.midtarsal_flexion"] = _unsigned(z2, -x_rf)
        out["table_5_5.midtarsal_abduction"] = _unsigned(x2, y_rf)
        out["table_5_5.midfoot_rotation"] = _unsigned(z2, v_mtp)
        if "toes" in f:
            z_t = f["toes"][:, :, 2]
            out["table_5_3.mtp_flexion"] = -(_unsigned(-x1, z_t) - half)
            out["table_5_5.mtp_flexion"] = _unsigned(-x1, z_t)
    return out
