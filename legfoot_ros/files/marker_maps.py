"""Marker maps on disk: ``config/markers/<name>.yaml`` (shipped) or any YAML file.

Format::

    name: my_lab
    description: ...
    sides:
      right:
        M1: RHLX                                   # a label
        M5: {combination: {R_FCC: 0.42, R_FM1: 0.58}}   # weights summing to 1 (a midpoint: 0.5, 0.5), each a
                                                         # finite number within +-MAX_COMBINATION_WEIGHT
        M7: {static_cluster: [R.Shank.Upper, R.Shank.Front, R.Shank.Rear], static_label: R.Ankle.Med}
      left: ...
    events:                                        # optional: the lab's file-event labels
      IC: [mFS]                                    # a label or a list; replaces the defaults
      TO: [mFO]
      ignore: [eFS, eFO]                           # left out with a note (not flagged)

Protocol markers not listed are absent (the output says which were measured and which
constructed). A label is measured for one protocol marker only: two markers given the same label
(``M3: RTOE`` and ``M4: RTOE``, on one side or across the sides) are refused, as is a key given
twice (YAML would keep the last silently); a marker deliberately taken from another's label is a
combination (``M2: {combination: {RTOE: 1.0}}``), which the output reports as constructed.
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path
from typing import Final

from legfoot_ros.core.file_events import EventLabelError, label_lists
from legfoot_ros.core.protocol import PROTOCOL_MARKERS, MarkerMap, MarkerMapError, MarkerSource
from legfoot_ros.files.yaml_files import read_yaml


MAX_COMBINATION_WEIGHT: Final = 10.0
"""Largest magnitude of a combination weight: a point up to nine times the markers' distance
beyond them (the shipped maps use 2 and -1). Weights like 1001 and -1000 (sum 1) put the point
metres away and multiply every marker's noise a thousandfold."""


def marker_map_dirs() -> list[Path]:
    """Where shipped maps live: the source tree, then installed share/ folders."""
    dirs = [Path(__file__).resolve().parents[2] / "config" / "markers",
            Path(sys.prefix) / "share" / "legfoot_ros" / "config" / "markers"]
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / "share" / "legfoot_ros" / "config" / "markers")
    return [d for d in dirs if d.is_dir()]


def shipped_marker_maps() -> list[str]:
    """Names of the maps shipped with the package."""
    names: set[str] = set()
    for d in marker_map_dirs():
        names.update(p.stem for p in d.glob("*.yaml"))
    return sorted(names)


def _source(path: str, side: str, marker: str, value: object) -> MarkerSource:
    where = f"{path}: sides.{side}.{marker}"
    if isinstance(value, str):
        return MarkerSource("label", (value,))
    if isinstance(value, dict) and "combination" in value:
        comb = value["combination"]
        if not isinstance(comb, dict) or not comb:
            raise MarkerMapError(f"{where}: combination must map labels to weights, got {comb!r}")
        for label, w in comb.items():
            # YAML's true/false are ints to Python (float(True) == 1.0) and a quoted '0.5' a string: neither
            # is a weight. NaN compares false with everything: without the finite test a NaN weight passed the
            # sum test below. Negative weights stay allowed: an affine combination (2*A - B, the shipped
            # opensim map's M5) is a legitimate point beyond A.
            if isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w) \
                    or abs(w) > MAX_COMBINATION_WEIGHT:
                raise MarkerMapError(f"{where}: combination weight of {str(label)!r}: expected a finite number "
                                     f"from {-MAX_COMBINATION_WEIGHT:g} to {MAX_COMBINATION_WEIGHT:g}, got {w!r}")
        weights = tuple(float(w) for w in comb.values())
        if not abs(sum(weights) - 1.0) <= 1e-9:
            raise MarkerMapError(f"{where}: combination weights must sum to 1 (a point), got {sum(weights):g}")
        return MarkerSource("combination", tuple(str(k) for k in comb), weights)
    if isinstance(value, dict) and "static_cluster" in value:
        cluster = value["static_cluster"]
        label = value.get("static_label")
        if not isinstance(cluster, list) or len(cluster) != 3 or not isinstance(label, str):
            raise MarkerMapError(f"{where}: static_cluster needs 3 cluster labels and a static_label, got {value!r}")
        return MarkerSource("static_cluster", tuple(str(c) for c in cluster), (), label)
    raise MarkerMapError(f"{where}: expected a label, {{combination: ...}} or {{static_cluster: ...}}, got {value!r}")


def load_marker_map(name_or_path: str | os.PathLike) -> MarkerMap:
    """A marker map by shipped name (e.g. ``chiba_msfoot``) or by path to a YAML file."""
    path = Path(name_or_path)
    if not path.suffix:
        for d in marker_map_dirs():
            if (d / f"{path.name}.yaml").is_file():
                path = d / f"{path.name}.yaml"
                break
        else:
            raise MarkerMapError(f"marker map {str(name_or_path)!r}: not a file and not a shipped map; "
                                 f"shipped maps are {shipped_marker_maps()}")
    if not path.is_file():
        raise MarkerMapError(f"marker map {str(path)!r}: no such file")
    doc = read_yaml(path, "marker map", MarkerMapError)
    if not isinstance(doc, dict) or not isinstance(doc.get("sides"), dict):
        raise MarkerMapError(f"marker map {str(path)!r}: expected a mapping with 'sides: {{right: ..., left: ...}}'")
    sides: dict[str, dict[str, MarkerSource]] = {}
    measured: dict[str, str] = {}  # label -> 'sides.<side>.<marker>' that measures it
    for side, entries in doc["sides"].items():
        if side not in ("right", "left"):
            raise MarkerMapError(f"{path}: sides.{side}: expected 'right' or 'left'")
        if not isinstance(entries, dict):
            raise MarkerMapError(f"{path}: sides.{side}: expected protocol markers M1..M13, got {entries!r}")
        sides[side] = {}
        for marker, value in entries.items():
            if marker not in PROTOCOL_MARKERS:
                raise MarkerMapError(f"{path}: sides.{side}.{marker}: not a protocol marker (M1..M13)")
            source = _source(str(path), side, marker, value)
            if source.kind == "label":
                label, where = source.labels[0], f"sides.{side}.{marker}"
                if label in measured:
                    raise MarkerMapError(f"{path}: {where}: label {label!r} is given to {measured[label]} too; expected "
                                         f"one protocol marker per label (a marker constructed from another's "
                                         f"label is {{combination: {{{label}: 1.0}}}})")
                measured[label] = where
            sides[side][marker] = source
    events = doc.get("events") or {}
    if not isinstance(events, dict):
        raise MarkerMapError(f"{path}: events: expected {{IC: [labels], TO: [labels], ignore: [labels]}}, "
                             f"got {events!r}")
    try:
        event_lists = label_lists(events, f"{path}: events")
    except EventLabelError as exc:
        raise MarkerMapError(str(exc)) from None
    return MarkerMap(str(doc.get("name", path.stem)), str(doc.get("description", "")), sides, str(path), event_lists)
