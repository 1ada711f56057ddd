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
from typing import Final

import numpy as np
from numpy.typing import NDArray

from .conventions import side_sign
from .errors import LegfootError
from .trial import MarkerData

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
    n = np.cross(x, c - a)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    y = np.cross(n, x)
    return a, np.stack([x, y, n], axis=-1)


def apply_marker_map(markers: MarkerData, mmap: MarkerMap, side: str, *,
                     static: MarkerData | None = None, source: str = "") -> ProtocolMarkers:
    """Protocol trajectories of one leg from a trial's markers.

    Raises ``MarkerMapError`` naming the map, side, protocol marker and label when a label the
    map needs is not in the trial (or in the static trial for static-cluster markers)."""
    where = f" in {source}" if source else ""
    spec = mmap.side(side)
    positions: dict[str, Array] = {}
    provenance: dict[str, str] = {}

    def get(label: str, data: MarkerData, what: str) -> Array:
        if label not in data.labels:
            raise MarkerMapError(
                f"marker map {mmap.name!r}, {side} {what}: label {label!r} not found{where}; "
                f"the trial has {len(data.labels)} labels, e.g. {data.labels[:12]}")
        return data.trajectory(label)

    for m in PROTOCOL_MARKERS:
        src = spec.get(m, MarkerSource("none"))
        if src.kind == "none":
            continue
        if src.kind == "label":
            positions[m] = get(src.labels[0], markers, m).copy()
        elif src.kind == "combination":
            positions[m] = sum(w * get(lab, markers, m) for w, lab in zip(src.weights, src.labels))
        elif src.kind == "static_cluster":
            if static is None:
                if m in STATIC_ONLY:
                    continue
                raise MarkerMapError(f"marker map {mmap.name!r}, {side} {m}: built from the static trial "
                                     f"({src.static_label}), but no static trial was given")
            o_s, f_s = _cluster_frame([get(lab, static, f"{m} (static)") for lab in src.labels])
            target = get(src.static_label or "", static, f"{m} (static)")
            local = np.einsum("nji,nj->ni", f_s, target - o_s)
            local = np.nanmean(local, axis=0)
            if not np.all(np.isfinite(local)):
                raise MarkerMapError(f"marker map {mmap.name!r}, {side} {m}: {src.static_label} or its cluster "
                                     f"never visible in the static trial")
            o_d, f_d = _cluster_frame([get(lab, markers, m) for lab in src.labels])
            positions[m] = o_d + np.einsum("nij,j->ni", f_d, local)
        else:
            raise MarkerMapError(f"marker map {mmap.name!r}, {side} {m}: unknown source kind {src.kind!r}")
        provenance[m] = src.describe()
    return ProtocolMarkers(side, markers.time_s, markers.rate_hz, positions, provenance)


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
