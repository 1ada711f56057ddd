"""The one writer (and reader) of legfoot rosbag2 recordings.

A recording is a rosbag2 directory holding one MCAP file (zstd-compressed chunks) and a
``metadata.yaml`` of rosbag2 metadata version 9 (the version ROS 2 Jazzy's ``ros2 bag`` writes,
rosbag2 0.26), written by :mod:`legfoot_ros.recordings.rosbag2_mcap` without a ROS installation
and read with `rosbags <https://gitlab.com/ternaris/rosbags>`_. Messages are CDR-serialized
**standard** ROS 2 Jazzy types only (``rosbags.typesys`` store ``Stores.ROS2_JAZZY``); the MCAP
schemas carry their full ``ros2msg`` definitions, so ``ros2 bag play``, ``ros2 bag info`` and
Foxglove read a recording as it is. Every time is an integer count of nanoseconds
(``stamp_ns``): it is both the header stamp and the bag's log time.

Each typed writer has a batched form that writes N messages of one topic in one call, for a
recording made from arrays (``legfoot process``): :meth:`RecordingWriter.write_wrenches`,
:meth:`~RecordingWriter.write_points`, :meth:`~RecordingWriter.write_joint_states`,
:meth:`~RecordingWriter.write_markers_batch`, :meth:`~RecordingWriter.write_plates_batch`,
:meth:`~RecordingWriter.write_reactions_batch`, :meth:`~RecordingWriter.write_poses_batch` and
:meth:`~RecordingWriter.write_diagnostics_batch`. They serialize with numpy
(:mod:`legfoot_ros.wire.cdr`, the codec of the nodes' messages too: byte for byte rosbags'
``serialize_cdr``) and hand the N records to the MCAP chunk at once; a single-message writer is
a batch of one. No writer needs rosbags' type store (the schemas of the wire types are in
:mod:`legfoot_ros.recordings.definitions`), so it is built only for the readers and for
:meth:`RecordingWriter.write_serialized` of another type.

Topics (the constants of the wire contract, :mod:`legfoot_ros.wire`, re-exported here; QoS
offered is ``wire.RECORDED_STREAM_QOS``: reliable, keep-last 10, volatile, unless marked
*latched*, ``wire.LATCHED_QOS``: reliable, keep-last 1, transient local):

=========================================  =====================================
topic                                      type
=========================================  =====================================
``/legfoot/markers`` (MARKERS_TOPIC)       sensor_msgs/msg/PointCloud2
``/legfoot/markers/filtered``              sensor_msgs/msg/PointCloud2
``/legfoot/markers/labels`` *latched*      std_msgs/msg/String (JSON)
``/legfoot/forceplates``                   sensor_msgs/msg/PointCloud2 (every plate)
``/legfoot/forceplates/filtered``          sensor_msgs/msg/PointCloud2 (every plate)
``/legfoot/forceplate<n>/wrench``          geometry_msgs/msg/WrenchStamped
``/legfoot/forceplate<n>/wrench/filtered`` geometry_msgs/msg/WrenchStamped
``/legfoot/forceplate<n>/cop``             geometry_msgs/msg/PointStamped
``/legfoot/forceplate<n>/cop/filtered``    geometry_msgs/msg/PointStamped
``/legfoot/joint_states``                  sensor_msgs/msg/JointState
``/legfoot/reactions``                     sensor_msgs/msg/PointCloud2 (every joint)
``/legfoot/reaction/<joint>``              geometry_msgs/msg/WrenchStamped
``/legfoot/segments``                      geometry_msgs/msg/PoseArray
``/diagnostics``                           diagnostic_msgs/msg/DiagnosticArray
``/legfoot/summary`` *latched*             std_msgs/msg/String (JSON)
=========================================  =====================================

* ``/legfoot/forceplates`` carries every force plate of one camera frame (or plate sample) in
  one cloud, one point per plate (:meth:`RecordingWriter.write_plates`: force N, COP m, free
  moment N·m, the plate's number), as the graph publishes it; ``legfoot process`` and
  ``legfoot synth`` write it at the plate rate. The per-plate topics below are what recordings
  made before the cloud hold (and what a source asked for them publishes); the readers
  (:func:`read_recording_plates`, :func:`read_recording_trial`) read either.
* Force plates are numbered n = 1, 2, ... (:func:`forceplate_topic`), e.g.
  ``/legfoot/forceplate1/wrench``. The number is part of the ``forceplate<n>`` token because
  ROS 2 rejects a topic whose name token starts with a digit (``/legfoot/forceplate/1/wrench``
  cannot be published, nor played back by ``ros2 bag play``). The plate wrench is the
  ground's force on the foot and the free moment, expressed at the centre of pressure, whose
  position the ``cop`` topic carries.
* ``/legfoot/reactions`` carries the joint reactions of one frame in one cloud, one point per
  joint of :data:`REACTION_JOINTS` (mtp, midtarsal, talocalcaneal, talocrural, knee;
  :meth:`RecordingWriter.write_reactions`: the joint centre m, the force of the proximal on the
  distal body N, the moment N·m, the joint's index), as the dynamics node publishes it;
  ``legfoot process`` writes it per frame with kinetics. The per-joint
  ``/legfoot/reaction/<joint>`` wrenches (:func:`reaction_topic`: force and moment) are what
  recordings made before the cloud hold (and what a dynamics node asked for them publishes);
  :func:`read_recording_reactions` reads either. A both-legs graph's are under
  ``/legfoot/<side>/``.
* Joint states carry the seven DOF of ``legfoot_ros.core.DOF_NAMES``: position in rad, velocity
  in rad/s, effort (the joint moment) in N·m.
* ``/legfoot/segments`` holds the poses of the six bodies in :data:`SEGMENT_BODIES` order.
* ``/legfoot/markers/labels`` holds ``{"labels": [...], "frame_id": "lab"}``, the protocol's
  marker labels in the order of the points of every marker cloud. It is written once, and again
  whenever the labels change, on a transient-local, reliable, keep-last-1 connection, so that a
  player latches it: a node started after playback began still receives the labels. In
  ``metadata.yaml`` (and in the MCAP channel's ``offered_qos_profiles`` metadata) the profile
  is written as rosbag2 Jazzy writes it, with policy names::

      - history: keep_last
        depth: 1
        reliability: reliable
        durability: transient_local
        deadline: {sec: 9223372036, nsec: 854775807}
        ...

Use::

    with RecordingWriter("out/walk1") as rec:
        rec.write_marker_labels(labels, stamp_ns=t0)
        for t, xyz in frames:
            rec.write_markers(xyz, stamp_ns=t)
        rec.write_plates_batch(plates, stamps_ns=plate_ns)   # (N, P, 9): force, COP, free moment
        rec.write_reactions_batch(reactions, stamps_ns=ns)   # (N, 5, 9): centre, force, moment
        rec.write_string(SUMMARY_TOPIC, stamp_ns=t_end, text=json.dumps(summary))
    messages = read_recording("out/walk1")      # {topic: [(stamp_ns, msg), ...]}
"""

from __future__ import annotations

import operator
import re
import shutil
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from os import PathLike
from pathlib import Path
from types import TracebackType
from typing import Any, Final, Literal

import numpy as np

from legfoot_ros import __version__
from legfoot_ros.wire import cdr
from legfoot_ros import wire
from legfoot_ros.recordings.definitions import DEFINITIONS
from legfoot_ros.files.errors import MissingFileError, RecordingCutShortError, RecordingFileError
from legfoot_ros.recordings.rosbag2_mcap import (BAG_VERSION, CHUNK_PERIOD_S, MAGIC, McapDamageError, Recovery,
                                               Rosbag2McapStorage, recover_mcap, scan_mcap)
from legfoot_ros.core.errors import LegfootError
from legfoot_ros.core.trial import ForcePlateData, MarkerData, Trial
from legfoot_ros.wire import (CLOUD_POINT_DTYPE, DIAGNOSTICS_TOPIC, FORCEPLATE_KINDS,
                              FORCEPLATES_FILTERED_TOPIC, FORCEPLATES_TOPIC, JOINT_STATES_TOPIC, LAB_FRAME,
                              LATCHED_TOPICS, MARKER_LABELS_TOPIC, MARKERS_FILTERED_TOPIC, MARKERS_TOPIC,
                              PLATE_CLOUD, PLATE_POINT_DTYPE, REACTION_CLOUD_FIELDS,
                              REACTION_JOINTS, REACTION_POINT_DTYPE, REACTIONS_CLOUD, REACTIONS_TOPIC, SEGMENT_BODIES,
                              SEGMENTS_TOPIC, SUMMARY_TOPIC, forceplate_topic, leg_topic, reaction_topic)

__all__ = [
    "MARKERS_TOPIC", "MARKERS_FILTERED_TOPIC", "MARKER_LABELS_TOPIC", "JOINT_STATES_TOPIC",
    "SEGMENTS_TOPIC", "DIAGNOSTICS_TOPIC", "SUMMARY_TOPIC", "REACTION_JOINTS", "FORCEPLATE_KINDS",
    "SEGMENT_BODIES", "LAB_FRAME", "BAG_VERSION", "CLOUD_POINT_DTYPE", "LATCHED_TOPICS", "RecordingError",
    "RecordingExistsError", "RecordingWriter", "forceplate_topic", "reaction_topic",
    "rotation_to_quaternion", "read_recording", "recording_summary", "typestore", "check_recording",
    "recover_recording", "RecordingFileError", "RecordingCutShortError", "WRITER_LIBRARY",
    "written_by_legfoot", "check_recording_path", "FORCEPLATES_TOPIC", "FORCEPLATES_FILTERED_TOPIC",
    "PLATE_POINT_DTYPE", "RecordedPlate", "read_recording_plates", "plate_rows", "REACTIONS_TOPIC",
    "REACTION_CLOUD_FIELDS", "REACTION_POINT_DTYPE", "RecordedReactions", "read_recording_reactions",
]

_QOS_LATCHED: Final = wire.LATCHED_QOS
_QOS_STREAM: Final = wire.RECORDED_STREAM_QOS

_TOPIC_RE = re.compile(r"^(/[A-Za-z_][A-Za-z0-9_]*)+$")
_STRING = wire.STRING
_CLOUD = wire.POINT_CLOUD2
_WRENCH = wire.WRENCH_STAMPED
_POINT = wire.POINT_STAMPED
_JOINTS = wire.JOINT_STATE
_POSES = wire.POSE_ARRAY
_DIAG = wire.DIAGNOSTIC_ARRAY


class RecordingError(LegfootError, ValueError):
    """A recording cannot be written as asked (bad argument, closed writer, wrong type)."""


class RecordingExistsError(RecordingError, FileExistsError):
    """The recording's path exists already and ``overwrite`` was not given."""


@cache
def typestore():
    """The ROS 2 Jazzy type store of ``rosbags`` used to (de)serialize messages (built on first use)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


@cache
def _type_info(msgtype: str) -> tuple[str, str]:
    """(ros2msg definition, RIHS01 hash) of a Jazzy type: the wire types from
    :mod:`ros2_definitions` (no type store needed), others from the type store."""
    known = DEFINITIONS.get(msgtype)
    if known is not None:
        return known
    store = typestore()
    return store.generate_msgdef(msgtype, ros_version=2)[0], store.hash_rihs01(msgtype)


# -------------------------------------------------------------------------------------- quaternions

def rotation_to_quaternion(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w) of rotation matrices ``(..., 3, 3)``, shape ``(..., 4)``.

    Shepperd's method: the largest of 4w², 4x², 4y², 4z² (from the trace and the diagonal) is
    taken from a square root and the other three components from off-diagonal sums/differences
    divided by it, so no division by a small number occurs, near 180° included. The result is
    normalised and has w >= 0 (q and -q are the same rotation).
    """
    r = np.asarray(rotation, dtype=float)
    if r.ndim < 2 or r.shape[-2:] != (3, 3):
        raise RecordingError(f"rotation: expected shape (..., 3, 3), got {r.shape}")
    r00, r01, r02 = r[..., 0, 0], r[..., 0, 1], r[..., 0, 2]
    r10, r11, r12 = r[..., 1, 0], r[..., 1, 1], r[..., 1, 2]
    r20, r21, r22 = r[..., 2, 0], r[..., 2, 1], r[..., 2, 2]
    # 4·(w², x², y², z²) - 1 up to a common term: pick the largest of these.
    cand = np.stack([r00 + r11 + r22, r00 - r11 - r22, -r00 + r11 - r22, -r00 - r11 + r22], axis=-1)
    k = np.argmax(cand, axis=-1)
    s = 2.0 * np.sqrt(np.maximum(1.0 + np.take_along_axis(cand, k[..., None], axis=-1)[..., 0], 0.0))
    safe = np.where(s > 0.0, s, 1.0)                       # s >= 1 for a rotation; guards garbage input
    q = np.zeros(r.shape[:-2] + (4,))
    cases = [  # (x, y, z, w) for k = 0 (w largest), 1 (x), 2 (y), 3 (z); s = 4·(largest component)
        (r21 - r12, r02 - r20, r10 - r01, s * s / 4.0),
        (s * s / 4.0, r01 + r10, r02 + r20, r21 - r12),
        (r01 + r10, s * s / 4.0, r12 + r21, r02 - r20),
        (r02 + r20, r12 + r21, s * s / 4.0, r10 - r01),
    ]
    for i, comps in enumerate(cases):
        sel = k == i
        for j, c in enumerate(comps):
            q[..., j] = np.where(sel, c / safe, q[..., j])
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., 3:4] < 0.0, -q, q)


# ------------------------------------------------------------------------------------------ helpers

def _stamp(stamp_ns: object) -> int:
    if isinstance(stamp_ns, bool):
        raise RecordingError(f"stamp_ns: expected integer nanoseconds, got {stamp_ns!r}")
    try:
        value = operator.index(stamp_ns)
    except TypeError:
        raise RecordingError(f"stamp_ns: expected integer nanoseconds, got {stamp_ns!r}") from None
    if not 0 <= value < 2**31 * 10**9:
        raise RecordingError(f"stamp_ns: expected 0 <= stamp_ns < 2**31 s (int32 seconds), got {value}")
    return value


def _vector(name: str, value: object, shape: tuple[int, ...]) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise RecordingError(f"{name}: expected numbers of shape {shape}, got {value!r}") from None
    if arr.shape != shape:
        raise RecordingError(f"{name}: expected shape {shape}, got {arr.shape}")
    return arr


def _one(stamp_ns: int) -> np.ndarray:
    """The stamps of a batch of one message."""
    return np.array([stamp_ns], dtype=np.int64)


def _stamps(value: object) -> np.ndarray:
    """(N,) int64 of integer nanoseconds, each a valid header stamp (0 <= stamp < 2**31 s)."""
    arr = np.asarray(value)
    if arr.ndim != 1 or (arr.size and (arr.dtype == bool or arr.dtype.kind not in "iu")):
        raise RecordingError(f"stamps_ns: expected (N,) integer nanoseconds, got dtype {arr.dtype} shape {arr.shape}")
    if arr.size and (int(arr.min()) < 0 or int(arr.max()) >= 2**31 * 10**9):
        raise RecordingError("stamps_ns: expected 0 <= stamp < 2**31 s (int32 seconds), got "
                             f"{int(arr.min())} .. {int(arr.max())}")
    return arr.astype(np.int64)


def _vectors(name: str, value: object, shape: tuple[int, ...]) -> np.ndarray:
    """float64 array of exactly ``shape`` (one row per stamp)."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise RecordingError(f"{name}: expected numbers of shape {shape}, got {type(value).__name__}") from None
    if arr.shape != shape:
        raise RecordingError(f"{name}: expected shape {shape} (one row per stamp), got {arr.shape}")
    return arr


def _plates(name: str, value: object, n: int | None) -> np.ndarray:
    """float64 ``(P, 9)`` (``n`` None) or ``(n, P, 9)`` plate rows (force, COP, free moment), P >= 1."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise RecordingError(f"{name}: expected numbers, got {type(value).__name__}") from None
    want = "(P, 9)" if n is None else f"({n}, P, 9)"
    if arr.ndim != (2 if n is None else 3) or arr.shape[-1] != 9 or arr.shape[-2] < 1 or (n is not None
                                                                                          and arr.shape[0] != n):
        raise RecordingError(f"{name}: expected shape {want} (per plate force N, COP m, free moment N·m; P >= 1"
                             + ("" if n is None else ", one row per stamp") + f"), got {arr.shape}")
    return arr


def _reactions(name: str, value: object, n: int | None) -> np.ndarray:
    """float64 ``(5, 9)`` (``n`` None) or ``(n, 5, 9)`` reaction rows (joint centre, force, moment)."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise RecordingError(f"{name}: expected numbers, got {type(value).__name__}") from None
    shape = (len(REACTION_JOINTS), 9) if n is None else (n, len(REACTION_JOINTS), 9)
    if arr.shape != shape:
        raise RecordingError(f"{name}: expected shape {shape} (per joint of {list(REACTION_JOINTS)}: centre m, "
                             "force N, moment N·m; wire.reaction_rows" + ("" if n is None else "; one per stamp")
                             + f"), got {arr.shape}")
    return arr


def _text(name: str, value: object) -> str:
    if not isinstance(value, str):
        raise RecordingError(f"{name}: expected a string, got {type(value).__name__} {value!r}")
    return value


def _statuses(name: str, statuses: object) -> list[cdr.Status]:
    """Checked diagnostic statuses (dicts, see ``write_diagnostics``) as
    (level, name, message, hardware_id, [(key, value), ...]) tuples."""
    if isinstance(statuses, (str, Mapping)) or not isinstance(statuses, Iterable):
        raise RecordingError(f"{name}: expected a list of status dicts, got {statuses!r}")
    out = []
    for i, st in enumerate(statuses):
        if not isinstance(st, Mapping):
            raise RecordingError(f"{name}[{i}]: expected a dict, got {st!r}")
        unknown = set(st) - {"name", "level", "message", "hardware_id", "values"}
        if unknown or "name" not in st or "level" not in st:
            raise RecordingError(f"{name}[{i}]: expected keys name, level, message, hardware_id, values; "
                                 f"got {sorted(st)}")
        level = st["level"]
        if isinstance(level, bool) or not isinstance(level, (int, np.integer)) or not 0 <= level <= 3:
            raise RecordingError(f"{name}[{i}].level: expected 0 (OK), 1 (WARN), 2 (ERROR) or 3 (STALE), "
                                 f"got {level!r}")
        values = st.get("values") or {}
        if not isinstance(values, Mapping):
            raise RecordingError(f"{name}[{i}].values: expected a dict[str, str], got {values!r}")
        pairs = [(_text(f"{name}[{i}].values key", k), _text(f"{name}[{i}].values[{k!r}]", v))
                 for k, v in values.items()]
        out.append((int(level), _text(f"{name}[{i}].name", st["name"]),
                    _text(f"{name}[{i}].message", st.get("message", "")),
                    _text(f"{name}[{i}].hardware_id", st.get("hardware_id", "")), pairs))
    return out


def _check_topic(topic: object) -> str:
    if not isinstance(topic, str) or not _TOPIC_RE.match(topic):
        raise RecordingError("topic: expected an absolute ROS 2 topic name (tokens of letters, digits and _, "
                             f"none starting with a digit), got {topic!r}")
    return topic


WRITER_LIBRARY = "legfoot_ros"
"""The start of the MCAP header's ``library`` field of every recording this package writes
(``legfoot_ros <version>``): how a recording written by this tool is recognised."""
_BAG_FILES = (".mcap", ".db3", ".zstd", ".yaml", ".tmp")


def written_by_legfoot(path: str | PathLike) -> bool:
    """Whether ``path`` is a rosbag2 directory this package wrote: plain files only,
    ``metadata.yaml`` and ``.mcap`` files, at least one ``.mcap``, each with an MCAP header whose
    library is ``WRITER_LIBRARY ...`` (written first, so a bag whose recorder was killed before
    closing it is recognised too)."""
    import struct

    path = Path(path)
    if path.is_symlink() or not path.is_dir():
        return False
    entries = list(path.iterdir())
    mcaps = [e for e in entries if e.suffix == ".mcap"]
    if not mcaps or any(e.is_symlink() or not e.is_file() or e.suffix not in (".mcap", ".yaml") for e in entries):
        return False
    for m in mcaps:  # magic, then the Header record: opcode 0x01, u64 length, profile, library
        with m.open("rb") as f:
            head = f.read(8 + 1 + 8 + 4)
            if len(head) < 21 or head[:8] != MAGIC or head[8] != 0x01:
                return False
            f.seek(struct.unpack_from("<I", head, 17)[0], 1)  # the profile
            library = f.read(4 + len(WRITER_LIBRARY))[4:]
        if library != WRITER_LIBRARY.encode():
            return False
    return True


def check_recording_path(path: str | PathLike, *, overwrite: bool = False, replace_own: bool = False) -> str:
    """The one rule for what may be where a recording is to be written (every writer, the
    launcher's check before its recorder starts): returns what is there, ``"none"``, ``"empty"``
    (an empty directory), ``"own"`` (``written_by_legfoot``) or ``"bag"`` (another rosbag2
    recording), when it may be replaced; raises :class:`RecordingExistsError` naming ``path``
    for a symbolic link (never followed out of the output directory), a file or folder that is
    not a rosbag2 recording (never deleted), and an existing recording unless ``overwrite`` (or,
    ``replace_own``, one this package wrote)."""
    path = Path(path)
    if path.is_symlink():
        raise RecordingExistsError(f"{path}: is a symbolic link (to {path.readlink()}); not followed, not replaced: "
                                   "remove it or choose another --out")
    if not path.exists():
        return "none"
    if not path.is_dir():
        raise RecordingExistsError(f"{path}: exists and is not a recording (a file); not deleting it")
    entries = list(path.iterdir())
    if not entries:
        return "empty"
    foreign = [e.name for e in entries if e.is_symlink() or not e.is_file() or not e.name.endswith(_BAG_FILES)]
    if foreign:
        raise RecordingExistsError(f"{path}: exists and is not a rosbag2 recording (holds {foreign[:3]}); "
                                   "not deleting it")
    own = written_by_legfoot(path)
    if overwrite or (replace_own and own):
        return "own" if own else "bag"
    writer = "written by legfoot" if own else "another tool's"
    raise RecordingExistsError(f"{path}: a recording exists already ({writer}); give --overwrite to replace it, "
                               "or choose another --out")


def _remove_existing(path: Path, *, overwrite: bool, replace_own: bool) -> None:
    """Delete what ``check_recording_path`` allows to be replaced."""
    if check_recording_path(path, overwrite=overwrite, replace_own=replace_own) != "none":
        shutil.rmtree(path)


def plate_rows(plates: Sequence[ForcePlateData | RecordedPlate],
               stamps_ns: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The samples of plates 1..P as plate clouds (:meth:`RecordingWriter.write_plates_batch`,
    ``nodes.messages.SerializedPlates``): ``(stamps (N,), rows (N, P, 9))``, one cloud per
    distinct stamp of ``stamps_ns`` (one (n_p,) integer-ns array per plate, its samples' times),
    each holding every plate's force (N), COP (m) and free moment (N·m); a plate without a sample
    at a stamp (plates at other rates) is NaN there. Plates sharing one analog rate give one
    cloud per sample. ``plates``: a trial's ``ForcePlateData``, or the :class:`RecordedPlate` of
    :func:`read_recording_plates` (with ``[p.stamps_ns for p in plates]``: an older recording's
    per-plate topics as plate clouds, what a replay of such a bag publishes)."""
    if len(plates) != len(stamps_ns):
        raise RecordingError(f"plate_rows: {len(plates)} plates and {len(stamps_ns)} stamp arrays")
    if not plates:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 0, 9))
    own = [np.asarray(s, dtype=np.int64) for s in stamps_ns]
    same = all(len(s) == len(own[0]) and np.array_equal(s, own[0]) for s in own)
    stamps = own[0] if same else np.unique(np.concatenate(own))
    out = np.full((len(stamps), len(plates), 9), np.nan)
    for k, (plate, s) in enumerate(zip(plates, own)):
        at = slice(None) if same else np.searchsorted(stamps, s)
        for c, values in ((0, plate.force_n), (3, plate.cop_m), (6, plate.free_moment_nm)):
            v = np.asarray(values, dtype=float)
            if v.shape != (len(s), 3):
                raise RecordingError(f"plate_rows: plate {k + 1}: expected ({len(s)}, 3) values, one row per "
                                     f"sample, got {v.shape}")
            out[at, k, c:c + 3] = v
    return stamps, out


# ------------------------------------------------------------------------------------------- writer

@dataclass(frozen=True)
class _Connection:
    """A topic of the recording: its MCAP channel id, message type and offered QoS."""
    id: int
    msgtype: str
    qos: wire.Qos


class RecordingWriter:
    """Writes one rosbag2 recording (MCAP storage, metadata version 9) with typed methods.

    ``RecordingWriter(path, overwrite=False)`` creates the rosbag2 directory ``path`` at once
    (:class:`RecordingExistsError`, naming the path, if a recording exists; ``overwrite=True``
    deletes an existing recording first, ``replace_own=True`` one this package wrote; a symbolic
    link or what is not a recording is never deleted: :func:`check_recording_path`). Use it as a context manager, or call :meth:`close`: on leaving
    the ``with`` block the bag is closed into a valid recording (MCAP summary and
    ``metadata.yaml``) **even when an exception is propagating**, so the messages written
    before the error stay readable. Connections are added on a topic's first message; a topic
    keeps the type of its first message.

    ``counts`` is ``{topic: messages written}`` and ``topics`` is ``{topic: message type}``,
    both in order of first use. Messages go into the current MCAP chunk; a chunk is
    compressed, written and flushed once it holds about 1 MiB or is ``chunk_period_s`` old
    (wall clock; checked on each write and by :meth:`flush_due`), so a killed process loses at
    most that much: ``metadata.yaml`` is written at once and rewritten every few seconds, and
    :func:`recover_recording` (``legfoot recording recover DIR``) finishes a recording cut short.
    """

    def __init__(self, path: str | PathLike, *, overwrite: bool = False, replace_own: bool = False,
                 chunk_period_s: float = CHUNK_PERIOD_S) -> None:
        self._path = Path(path)
        _remove_existing(self._path, overwrite=overwrite, replace_own=replace_own)
        self._bag: Rosbag2McapStorage | None = Rosbag2McapStorage(
            self._path, type_info=_type_info, library=f"legfoot_ros {__version__}", chunk_period_s=chunk_period_s)
        self._connections: dict[str, _Connection] = {}
        self._counts: dict[str, int] = {}
        self._labels: tuple[str, ...] | None = None
        self._serialized_ok: set[tuple[str, str]] = set()
        self._failed: OSError | None = None

    # -- state
    @property
    def _store(self) -> Any:
        """The rosbags type store of the single-message writers (built on first use)."""
        return typestore()

    @property
    def path(self) -> Path:
        """The rosbag2 directory."""
        return self._path

    @property
    def closed(self) -> bool:
        return self._bag is None

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic (a copy)."""
        return dict(self._counts)

    @property
    def topics(self) -> dict[str, str]:
        """Message type per topic (a copy)."""
        return {t: c.msgtype for t, c in self._connections.items()}

    @property
    def labels(self) -> tuple[str, ...] | None:
        """The marker labels last written (None before :meth:`write_marker_labels`)."""
        return self._labels

    # -- lifetime
    def flush_due(self) -> None:
        """Write the open chunk if it is older than the chunk period (call it from a timer)."""
        if self._bag is not None:
            self._bag.flush_due()

    @property
    def failed(self) -> OSError | None:
        """The write that failed (a full disk): the recording stopped there, left as it was cut
        (its complete chunks kept: ``legfoot recording recover``); every later write raises."""
        return self._bag.failed if self._bag is not None else self._failed

    def close(self) -> None:
        """Finish the bag (last chunk, MCAP summary, ``metadata.yaml``). Idempotent. After a
        failed write nothing more is written (the bag is left as it was cut)."""
        bag, self._bag = self._bag, None
        if bag is not None:
            try:
                bag.close()
            finally:
                self._failed = bag.failed

    def __enter__(self) -> RecordingWriter:
        if self._bag is None:
            raise RecordingError(f"{self._path}: recording is closed")
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> Literal[False]:
        if exc_type is None:
            self.close()
            return False
        try:            # keep what was written before the error: close normally, never abort
            self.close()
        except Exception as close_error:     # noqa: BLE001 - the original exception matters more
            exc.add_note(f"closing recording {self._path} failed too: {close_error!r}")
        return False

    # -- low level
    def _channel(self, topic: str, msgtype: str, qos: wire.Qos | None = None, *, create: bool = True) -> int | None:
        """The channel id of ``topic``, added with ``msgtype`` and ``qos`` (default: latched for
        :data:`LATCHED_TOPICS`, else the recorded stream profile) on first use when ``create``;
        checks that the recording is open and that the topic keeps its type and QoS."""
        if self._bag is None:
            raise RecordingError(f"{self._path}: recording is closed")
        conn = self._connections.get(topic)
        if conn is None:
            if not create:
                return None
            if qos is None:
                qos = _QOS_LATCHED if topic in LATCHED_TOPICS else _QOS_STREAM
            conn = _Connection(self._bag.add_channel(topic, msgtype, qos), msgtype, qos)
            self._connections[topic] = conn
            self._counts[topic] = 0
        elif conn.msgtype != msgtype:
            raise RecordingError(f"topic {topic}: carries {conn.msgtype}, cannot write a {msgtype}")
        elif qos is not None and conn.qos != qos:
            raise RecordingError(f"topic {topic}: its QoS was fixed by its first message")
        return conn.id

    def write_serialized(self, topic: str, msgtype: str, data: bytes, *, stamp_ns: int) -> None:
        """Write a message that is already CDR-serialized (as a ROS 2 subscription receives it
        with ``raw=True``, encapsulation header included): what a recorder does without
        decoding. ``msgtype`` must be a Jazzy standard type."""
        if not isinstance(topic, str) or (topic, msgtype) not in self._serialized_ok:   # once per topic and type
            topic = _check_topic(topic)
            if msgtype not in DEFINITIONS and msgtype not in self._store.types:
                raise RecordingError(f"topic {topic}: type {msgtype} is not a ROS 2 Jazzy standard type")
            self._serialized_ok.add((topic, msgtype))
        if len(data) < 4 or bytes(data[:2]) not in (b"\x00\x01", b"\x00\x00"):
            raise RecordingError(f"topic {topic}: expected CDR bytes (encapsulation 00 01 or 00 00), "
                                 f"got {bytes(data[:4])!r}")
        self._write_cdr(topic, msgtype, bytes(data), _stamp(stamp_ns), None)

    def _write_cdr(self, topic: str, msgtype: str, data: bytes, stamp_ns: int, qos: wire.Qos | None) -> None:
        cid = self._channel(topic, msgtype, qos)
        assert self._bag is not None and cid is not None
        self._bag.write(cid, stamp_ns, data)
        self._counts[topic] += 1

    def _write_rows(self, topic: str, msgtype: str, stamps: np.ndarray, rows: np.ndarray) -> None:
        """N messages serialized by :mod:`legfoot_ros.wire.cdr` (rows (N, S) uint8), log times = stamps."""
        cid = self._channel(topic, msgtype, create=len(stamps) > 0)
        if cid is None:
            return
        assert self._bag is not None
        self._bag.write_rows(cid, stamps, rows)
        self._counts[topic] += len(stamps)

    def _write_one(self, topic: str, msgtype: str, stamp_ns: int, rows: np.ndarray) -> None:
        """One message encoded as a batch of one (rows (1, S) uint8 of :mod:`legfoot_ros.wire.cdr`)."""
        self._write_cdr(topic, msgtype, rows[0].tobytes(), stamp_ns, None)

    # -- typed writers
    def write_marker_labels(self, labels: Sequence[str], *, stamp_ns: int, frame_id: str = LAB_FRAME) -> bool:
        """Write the marker labels (``std_msgs/msg/String`` JSON on ``/legfoot/markers/labels``).

        The text is ``{"labels": [...], "frame_id": "lab"}``, on a transient-local, reliable,
        keep-last-1 connection (latched on playback). Labels identical to the last ones written
        are not written again. Returns whether a message was written. The labels set the order
        and the number of points of the following marker clouds.
        """
        stamp = _stamp(stamp_ns)
        if isinstance(labels, str) or not isinstance(labels, Iterable):
            raise RecordingError(f"labels: expected a list of strings, got {labels!r}")
        labels = tuple(labels)
        bad = [x for x in labels if not isinstance(x, str) or not x]
        if not labels or bad:
            raise RecordingError(f"labels: expected a non-empty list of non-empty strings, got {list(labels)!r}")
        if len(set(labels)) != len(labels):
            dup = sorted({x for x in labels if labels.count(x) > 1})
            raise RecordingError(f"labels: expected unique labels, got duplicates {dup}")
        _text("frame_id", frame_id)
        if labels == self._labels:
            return False
        text = wire.labels_text(labels, frame_id)
        self._write_cdr(MARKER_LABELS_TOPIC, _STRING, cdr.string_message(text), stamp, _QOS_LATCHED)
        self._labels = labels
        return True

    def write_markers(self, positions_m: np.ndarray, *, stamp_ns: int, topic: str = MARKERS_TOPIC,
                      frame_id: str = LAB_FRAME) -> None:
        """Write marker positions as ``sensor_msgs/msg/PointCloud2``.

        ``positions_m`` is ``(M, 3)`` in m, one row per protocol marker in the order of the
        labels last written with :meth:`write_marker_labels` (required first; M must equal
        their number), NaN rows for occluded markers. The cloud is unordered: height 1,
        width M, is_dense False (NaN points are kept, not dropped), little endian, point_step
        16, row_step 16·M, fields (PointField name / offset / datatype / count):

        =============  ======  =============  =====
        x              0       FLOAT32 (7)    1
        y              4       FLOAT32 (7)    1
        z              8       FLOAT32 (7)    1
        label_index    12      UINT32 (6)     1
        =============  ======  =============  =====

        ``label_index`` of point i is i, its index in the label list, so a consumer can drop
        NaN points and still name the rest. See :data:`CLOUD_POINT_DTYPE`.
        """
        stamp = _stamp(stamp_ns)
        topic = _check_topic(topic)
        if self._labels is None:
            raise RecordingError("write_markers: write the marker labels first (write_marker_labels)")
        m = len(self._labels)
        pos = np.asarray(positions_m, dtype=float)
        if pos.shape != (m, 3):
            raise RecordingError(f"positions_m: expected shape ({m}, 3), one row per marker label "
                                 f"{list(self._labels)}, got {pos.shape}")
        self._write_one(topic, _CLOUD, stamp, cdr.point_cloud(_one(stamp), _text("frame_id", frame_id), pos[None]))

    def write_plates(self, plates: np.ndarray, *, stamp_ns: int, topic: str = FORCEPLATES_TOPIC,
                     frame_id: str = LAB_FRAME) -> None:
        """Write the force plates of one camera frame (or plate sample) as one
        ``sensor_msgs/msg/PointCloud2`` on ``/legfoot/forceplates`` (``FORCEPLATES_TOPIC``; the
        filter's on ``FORCEPLATES_FILTERED_TOPIC``).

        ``plates`` is ``(P, 9)``, one row per plate 1..P: the force of the ground on the foot
        (N), the centre of pressure (m, NaN while unloaded) and the free moment about it (N·m),
        all in ``frame_id``; NaN force where the plate's signal is unknown. The cloud is the
        graph's (``wire.PLATE_CLOUD_FIELDS``, what ``nodes.messages.plates_cloud`` publishes):
        height 1, width P, little endian, is_dense False, point_step 80, row_step 80·P, fields
        (PointField name / offset / datatype / count):

        ==========================================  ==========  ============  =====
        force_x, force_y, force_z                   0, 8, 16    FLOAT64 (8)   1
        x, y, z (the COP)                           24, 32, 40  FLOAT64 (8)   1
        free_moment_x, free_moment_y, free_moment_z 48, 56, 64  FLOAT64 (8)   1
        plate                                       72          UINT32 (6)    1
        ==========================================  ==========  ============  =====

        ``plate`` of point i is i + 1 (the last 4 bytes of a point are zero). See
        :data:`PLATE_POINT_DTYPE`.
        """
        self._write_row_cloud(PLATE_CLOUD, _plates("plates", plates, None), stamp_ns, topic, frame_id)

    def _write_row_cloud(self, layout: wire.RowCloud, rows: np.ndarray, stamp_ns: int, topic: str,
                         frame_id: str) -> None:
        """One cloud of ``layout`` (``wire.RowCloud``) of checked ``rows`` (W, layout.n_values)."""
        stamp = _stamp(stamp_ns)
        topic = _check_topic(topic)
        self._write_one(topic, _CLOUD, stamp, cdr.row_cloud(layout, _one(stamp), _text("frame_id", frame_id), rows[None]))

    def write_reactions(self, reactions: np.ndarray, *, stamp_ns: int, topic: str = REACTIONS_TOPIC,
                        frame_id: str = LAB_FRAME) -> None:
        """Write the joint reactions of one frame as one ``sensor_msgs/msg/PointCloud2`` on
        ``/legfoot/reactions`` (``REACTIONS_TOPIC``; a leg's of a both-legs graph on
        ``wire.leg_topic(REACTIONS_TOPIC, side)``), what the dynamics node publishes.

        ``reactions`` is ``(5, 9)``, one row per joint of :data:`REACTION_JOINTS` (mtp,
        midtarsal, talocalcaneal, talocrural, knee; ``wire.reaction_rows`` makes them): the joint
        centre (m), the force of the proximal on the distal body (N) and the moment (N·m; zero
        at the foot joints, the knee moment at the knee), all in ``frame_id``. The cloud
        (``wire.REACTION_CLOUD_FIELDS``, ``nodes.messages.reactions_cloud``): height 1, width 5,
        little endian, is_dense False, point_step 80, row_step 400, fields:

        ==========================================  ==========  ============  =====
        x, y, z (the joint centre)                  0, 8, 16    FLOAT64 (8)   1
        force_x, force_y, force_z                   24, 32, 40  FLOAT64 (8)   1
        moment_x, moment_y, moment_z                48, 56, 64  FLOAT64 (8)   1
        joint                                       72          UINT32 (6)    1
        ==========================================  ==========  ============  =====

        ``joint`` of point i is i (the last 4 bytes of a point are zero)."""
        self._write_row_cloud(REACTIONS_CLOUD, _reactions("reactions", reactions, None), stamp_ns, topic, frame_id)

    def write_wrench(self, topic: str, *, stamp_ns: int, frame_id: str, force_n: np.ndarray,
                     torque_nm: np.ndarray) -> None:
        """Write a ``geometry_msgs/msg/WrenchStamped`` (force in N, torque in N·m)."""
        stamp = _stamp(stamp_ns)
        topic = _check_topic(topic)
        frame = _text("frame_id", frame_id)
        force, torque = _vector("force_n", force_n, (3,)), _vector("torque_nm", torque_nm, (3,))
        self._write_one(topic, _WRENCH, stamp, cdr.wrench_stamped(_one(stamp), frame, force[None], torque[None]))

    def write_point(self, topic: str, *, stamp_ns: int, frame_id: str, point_m: np.ndarray) -> None:
        """Write a ``geometry_msgs/msg/PointStamped`` (m)."""
        stamp = _stamp(stamp_ns)
        topic = _check_topic(topic)
        point = _vector("point_m", point_m, (3,))
        self._write_one(topic, _POINT, stamp, cdr.point_stamped(_one(stamp), _text("frame_id", frame_id), point[None]))

    def write_joint_state(self, *, stamp_ns: int, names: Sequence[str], position: np.ndarray,
                          velocity: np.ndarray | None = None, effort: np.ndarray | None = None,
                          topic: str = JOINT_STATES_TOPIC, frame_id: str = "") -> None:
        """Write a ``sensor_msgs/msg/JointState``: position rad, velocity rad/s, effort N·m.

        ``velocity`` and ``effort`` may be None (written empty, as JointState allows);
        otherwise every array has one value per name.
        """
        stamp = _stamp(stamp_ns)
        topic = _check_topic(topic)
        if isinstance(names, str):
            raise RecordingError(f"names: expected a list of strings, got {names!r}")
        names = [_text("names[]", n) for n in names]
        n = len(names)
        arrays = {key: None if value is None and key != "position" else _vector(key, value, (n,))[None]
                  for key, value in (("position", position), ("velocity", velocity), ("effort", effort))}
        self._write_one(topic, _JOINTS, stamp, cdr.joint_state(_one(stamp), _text("frame_id", frame_id), names,
                                                               arrays["position"], arrays["velocity"], arrays["effort"]))

    def write_poses(self, *, stamp_ns: int, frame_id: str, positions_m: np.ndarray,
                    quaternions_xyzw: np.ndarray, topic: str = SEGMENTS_TOPIC) -> None:
        """Write a ``geometry_msgs/msg/PoseArray``: positions ``(B, 3)`` m, quaternions ``(B, 4)``
        x, y, z, w (see :func:`rotation_to_quaternion`), B poses in :data:`SEGMENT_BODIES`
        order on ``/legfoot/segments``."""
        stamp = _stamp(stamp_ns)
        topic = _check_topic(topic)
        pos = np.asarray(positions_m, dtype=float)
        if pos.ndim != 2 or pos.shape[1] != 3:
            raise RecordingError(f"positions_m: expected shape (B, 3), got {pos.shape}")
        quat = _vector("quaternions_xyzw", quaternions_xyzw, (pos.shape[0], 4))
        self._write_one(topic, _POSES, stamp, cdr.pose_array(_one(stamp), _text("frame_id", frame_id), pos[None],
                                                             quat[None]))

    def write_diagnostics(self, *, stamp_ns: int, statuses: Sequence[Mapping[str, Any]],
                          topic: str = DIAGNOSTICS_TOPIC) -> None:
        """Write a ``diagnostic_msgs/msg/DiagnosticArray``.

        Each status is a dict: ``name`` (str), ``level`` (0 OK, 1 WARN, 2 ERROR, 3 STALE),
        ``message`` (str), and optionally ``hardware_id`` (str, default '') and ``values``
        (``dict[str, str]``, written as KeyValue pairs in dict order).
        """
        stamp = _stamp(stamp_ns)
        topic = _check_topic(topic)
        self._write_cdr(topic, _DIAG, cdr.diagnostic_array(stamp, "", _statuses("statuses", statuses)), stamp, None)

    def write_string(self, topic: str, *, stamp_ns: int, text: str, latched: bool | None = None) -> None:
        """Write a ``std_msgs/msg/String`` (metadata, e.g. the JSON ``/legfoot/summary``).

        ``latched`` offers the topic transient local (default: True for the topics of
        :data:`LATCHED_TOPICS`); it is fixed by the topic's first message.
        """
        stamp = _stamp(stamp_ns)
        topic = _check_topic(topic)
        if topic == MARKER_LABELS_TOPIC:
            raise RecordingError(f"{topic}: write the labels with write_marker_labels")
        qos = None if latched is None else (_QOS_LATCHED if latched else _QOS_STREAM)
        self._write_cdr(topic, _STRING, cdr.string_message(_text("text", text)), stamp, qos)

    # -- batched writers: N messages of one topic at once (CDR by numpy, one block of records)
    def write_wrenches(self, topic: str, *, stamps_ns: np.ndarray, frame_id: str, forces_n: np.ndarray,
                       torques_nm: np.ndarray) -> None:
        """Write N ``geometry_msgs/msg/WrenchStamped``: ``stamps_ns`` (N,) integer ns (header
        stamp and log time), forces ``(N, 3)`` N and torques ``(N, 3)`` N·m in ``frame_id``;
        the messages equal N :meth:`write_wrench` calls."""
        topic = _check_topic(topic)
        stamps = _stamps(stamps_ns)
        n = len(stamps)
        rows = cdr.wrench_stamped(stamps, _text("frame_id", frame_id), _vectors("forces_n", forces_n, (n, 3)),
                                        _vectors("torques_nm", torques_nm, (n, 3)))
        self._write_rows(topic, _WRENCH, stamps, rows)

    def write_points(self, topic: str, *, stamps_ns: np.ndarray, frame_id: str, points_m: np.ndarray) -> None:
        """Write N ``geometry_msgs/msg/PointStamped``: ``stamps_ns`` (N,) integer ns, points
        ``(N, 3)`` m in ``frame_id``; the messages equal N :meth:`write_point` calls."""
        topic = _check_topic(topic)
        stamps = _stamps(stamps_ns)
        rows = cdr.point_stamped(stamps, _text("frame_id", frame_id),
                                       _vectors("points_m", points_m, (len(stamps), 3)))
        self._write_rows(topic, _POINT, stamps, rows)

    def write_joint_states(self, *, stamps_ns: np.ndarray, names: Sequence[str], position: np.ndarray,
                           velocity: np.ndarray | None = None, effort: np.ndarray | None = None,
                           topic: str = JOINT_STATES_TOPIC, frame_id: str = "") -> None:
        """Write N ``sensor_msgs/msg/JointState`` with the same ``names`` (J of them):
        ``stamps_ns`` (N,) integer ns, position ``(N, J)`` rad, velocity ``(N, J)`` rad/s,
        effort ``(N, J)`` N·m (velocity/effort None: written empty); the messages equal N
        :meth:`write_joint_state` calls."""
        topic = _check_topic(topic)
        stamps = _stamps(stamps_ns)
        if isinstance(names, str):
            raise RecordingError(f"names: expected a list of strings, got {names!r}")
        names = [_text("names[]", x) for x in names]
        shape = (len(stamps), len(names))
        arrays = {key: None if value is None and key != "position" else _vectors(key, value, shape)
                  for key, value in (("position", position), ("velocity", velocity), ("effort", effort))}
        rows = cdr.joint_state(stamps, _text("frame_id", frame_id), names, arrays["position"],
                                     arrays["velocity"], arrays["effort"])
        self._write_rows(topic, _JOINTS, stamps, rows)

    def write_markers_batch(self, positions_m: np.ndarray, *, stamps_ns: np.ndarray, topic: str = MARKERS_TOPIC,
                            frame_id: str = LAB_FRAME) -> None:
        """Write N marker clouds (``sensor_msgs/msg/PointCloud2``, the layout of
        :meth:`write_markers`): ``positions_m`` ``(N, M, 3)`` m in ``frame_id``, M = the number
        of labels last written (required first), NaN rows for occluded markers; ``stamps_ns``
        (N,) integer ns. The messages equal N :meth:`write_markers` calls."""
        topic = _check_topic(topic)
        stamps = _stamps(stamps_ns)
        if self._labels is None:
            raise RecordingError("write_markers_batch: write the marker labels first (write_marker_labels)")
        m = len(self._labels)
        pos = np.asarray(positions_m, dtype=float)
        if pos.shape != (len(stamps), m, 3):
            raise RecordingError(f"positions_m: expected shape ({len(stamps)}, {m}, 3), one row per stamp and marker "
                                 f"label {list(self._labels)}, got {pos.shape}")
        rows = cdr.point_cloud(stamps, _text("frame_id", frame_id), pos)
        self._write_rows(topic, _CLOUD, stamps, rows)

    def write_plates_batch(self, plates: np.ndarray, *, stamps_ns: np.ndarray, topic: str = FORCEPLATES_TOPIC,
                           frame_id: str = LAB_FRAME) -> None:
        """Write N force-plate clouds (the layout of :meth:`write_plates`): ``plates``
        ``(N, P, 9)`` (per stamp and plate: force N, COP m, free moment N·m, in ``frame_id``;
        NaN kept), ``stamps_ns`` (N,) integer ns. The messages equal N :meth:`write_plates` calls."""
        topic = _check_topic(topic)
        stamps = _stamps(stamps_ns)
        rows = _plates("plates", plates, len(stamps))
        self._write_rows(topic, _CLOUD, stamps, cdr.plate_cloud(stamps, _text("frame_id", frame_id), rows))

    def write_reactions_batch(self, reactions: np.ndarray, *, stamps_ns: np.ndarray, topic: str = REACTIONS_TOPIC,
                              frame_id: str = LAB_FRAME) -> None:
        """Write N reactions clouds (the layout of :meth:`write_reactions`): ``reactions``
        ``(N, 5, 9)`` (per stamp and joint: centre m, force N, moment N·m, in ``frame_id``; NaN
        kept), ``stamps_ns`` (N,) integer ns. The messages equal N :meth:`write_reactions` calls."""
        topic = _check_topic(topic)
        stamps = _stamps(stamps_ns)
        rows = _reactions("reactions", reactions, len(stamps))
        self._write_rows(topic, _CLOUD, stamps, cdr.reaction_cloud(stamps, _text("frame_id", frame_id), rows))

    def write_poses_batch(self, *, stamps_ns: np.ndarray, frame_id: str, positions_m: np.ndarray,
                          quaternions_xyzw: np.ndarray, topic: str = SEGMENTS_TOPIC) -> None:
        """Write N ``geometry_msgs/msg/PoseArray`` of B poses each: positions ``(N, B, 3)`` m,
        unit quaternions ``(N, B, 4)`` x, y, z, w, in ``frame_id``; ``stamps_ns`` (N,) integer
        ns. The messages equal N :meth:`write_poses` calls."""
        topic = _check_topic(topic)
        stamps = _stamps(stamps_ns)
        pos = np.asarray(positions_m, dtype=float)
        if pos.ndim != 3 or pos.shape[0] != len(stamps) or pos.shape[2] != 3:
            raise RecordingError(f"positions_m: expected shape ({len(stamps)}, B, 3), got {pos.shape}")
        quat = _vectors("quaternions_xyzw", quaternions_xyzw, pos.shape[:2] + (4,))
        rows = cdr.pose_array(stamps, _text("frame_id", frame_id), pos, quat)
        self._write_rows(topic, _POSES, stamps, rows)


    def write_diagnostics_batch(self, *, stamps_ns: np.ndarray, statuses: Sequence[Sequence[Mapping[str, Any]]],
                                topic: str = DIAGNOSTICS_TOPIC) -> None:
        """Write N ``diagnostic_msgs/msg/DiagnosticArray``: ``stamps_ns`` (N,) integer ns and
        ``statuses`` N lists of status dicts (as for :meth:`write_diagnostics`, whose messages
        these equal; the strings may differ from message to message)."""
        topic = _check_topic(topic)
        stamps = _stamps(stamps_ns)
        if isinstance(statuses, (str, Mapping)) or not isinstance(statuses, Sequence) or len(statuses) != len(stamps):
            raise RecordingError(f"statuses: expected {len(stamps)} lists of status dicts, one per stamp, got "
                                 f"{len(statuses) if isinstance(statuses, Sequence) else type(statuses).__name__}")
        checked = [_statuses(f"statuses[{k}]", st) for k, st in enumerate(statuses)]
        cid = self._channel(topic, _DIAG, create=len(stamps) > 0)
        if cid is None:
            return
        assert self._bag is not None
        for stamp, st in zip(stamps.tolist(), checked):
            self._bag.write(cid, stamp, cdr.diagnostic_array(stamp, "", st))
        self._counts[topic] += len(stamps)


# ------------------------------------------------------------------------------------------- reader

def _bag_dir(path: str | PathLike) -> Path:
    """The rosbag2 directory of ``path`` (a directory, or an ``.mcap`` file in one)."""
    p = Path(path)
    return p.parent if p.suffix.lower() == ".mcap" and p.is_file() else p


def _recover_hint(bag: Path) -> str:
    return f"run `legfoot recording recover {bag}`"


def check_recording(path: str | PathLike) -> Path:
    """What to read of ``path`` once it is known to be readable: a rosbag2 directory (its MCAP
    file(s) start with the MCAP magic, every chunk decompresses and matches its CRC, each ends
    with its summary, and ``metadata.yaml`` exists), or an ``.mcap`` file given itself (that file
    only, checked the same way; the other files of its folder are not looked at).

    Raises :class:`MissingFileError`, :class:`RecordingFileError` (an empty file or directory,
    not an MCAP file, damaged bytes) or :class:`RecordingCutShortError` (no summary or no
    ``metadata.yaml``: a writer killed before closing; the message says to run
    ``legfoot recording recover DIR``), each naming the file.
    """
    p = Path(path)
    if not p.exists():
        raise MissingFileError(p)
    bag = _bag_dir(p)
    if not bag.is_dir():
        raise RecordingFileError(p, "recording", "a rosbag2 directory or an .mcap file", "another file")
    one_file = bag != p  # an .mcap file given: that file only (its siblings may be other recordings)
    mcaps = [p] if one_file else sorted(bag.glob("*.mcap"))
    if not mcaps:
        got = "an empty directory" if not any(bag.iterdir()) else "no .mcap file in it"
        raise RecordingFileError(bag, "recording", "a rosbag2 directory of MCAP storage (metadata.yaml and an "
                                                   ".mcap file)", got)
    for f in mcaps:
        try:
            scan = scan_mcap(f, messages=False)
            with f.open("rb") as fh:
                fh.seek(max(0, scan.size - len(MAGIC)))
                ends_with_magic = fh.read(len(MAGIC)) == MAGIC
        except OSError as exc:
            raise RecordingFileError(f, "file", "a readable file", exc.strerror or str(exc)) from exc
        if scan.data_end == 0:
            assert scan.damage is not None
            raise RecordingFileError(f, "content", "an MCAP file", scan.damage.reason)
        if scan.complete:
            continue
        assert scan.damage is not None
        kept = f"{len(scan.chunk_indexes)} complete chunk(s) before it"
        if ends_with_magic:            # closed, then damaged: recovery would lose the rest of the file
            raise RecordingFileError(f, f"byte {scan.damage.offset}", "an intact MCAP record",
                                     f"{scan.damage.reason} ({kept})")
        raise RecordingCutShortError(f, "end of file", "the MCAP summary and footer (a closed recording)",
                                     f"{scan.damage.reason} at byte {scan.damage.offset}, {kept}: a recording cut "
                                     f"short; {_recover_hint(bag)}")
    if one_file:
        return p      # an MCAP file holds its own summary: read without the directory's metadata.yaml
    if not (bag / "metadata.yaml").is_file():
        raise RecordingCutShortError(bag, "metadata.yaml", "the rosbag2 metadata file", "none; "
                                     f"{_recover_hint(bag)} to rebuild it")
    return bag


def _old_digests(bag: Path) -> dict[str, str]:
    """topic -> type hash of an existing (possibly early) ``metadata.yaml``; {} if unreadable."""
    import yaml
    try:
        info = yaml.safe_load((bag / "metadata.yaml").read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
        return {t["topic_metadata"]["name"]: str(t["topic_metadata"].get("type_description_hash", ""))
                for t in info.get("topics_with_message_count") or []}
    except (OSError, ValueError, KeyError, TypeError, AttributeError, yaml.YAMLError):
        return {}


def recover_recording(path: str | PathLike) -> Recovery:
    """Finish a recording cut short (``legfoot recording recover DIR``): keep every complete
    MCAP chunk from the start, drop the torn tail, write the summary, footer and magic, and
    rewrite ``metadata.yaml`` with the true counts (:func:`rosbag2_mcap.recover_mcap`).
    A complete recording is left as it is (its ``metadata.yaml`` rebuilt if missing).
    Raises :class:`RecordingFileError` for what is not a recording at all."""
    p = Path(path)
    if not p.exists():
        raise MissingFileError(p)
    bag = _bag_dir(p)
    mcaps = sorted(bag.glob("*.mcap")) if bag.is_dir() else []
    if len(mcaps) != 1:
        raise RecordingFileError(bag, "recording", "a rosbag2 directory holding one .mcap file",
                                 f"{len(mcaps)} .mcap files" if bag.is_dir() else "not a directory")
    old = _old_digests(bag)

    def digest(topic: str, msgtype: str) -> str:
        if old.get(topic):
            return old[topic]
        try:
            return _type_info(msgtype)[1]
        except Exception:                            # noqa: BLE001 - a type unknown to the store: no hash
            return ""

    try:
        return recover_mcap(bag, mcaps[0], digest=digest)
    except McapDamageError as exc:
        raise RecordingFileError(mcaps[0], "content", "an MCAP file", exc.reason) from None
    except OSError as exc:
        raise RecordingFileError(mcaps[0], "file", "a readable and writable file", exc.strerror or str(exc)) from exc


def read_recording(path: str | PathLike, *,
                   topics: Iterable[str] | None = None) -> dict[str, list[tuple[int, object]]]:
    """Every message of a recording, deserialized: ``{topic: [(log time ns, message), ...]}``.

    Messages are rosbags dataclasses of the Jazzy type store (``msg.header.stamp.sec``,
    ``msg.data`` as a numpy array, ...), in log-time order per topic. ``topics`` restricts
    the topics read; every topic of the recording is a key, even without messages.
    """
    from rosbags.rosbag2 import Reader

    bag = check_recording(path)
    store = typestore()
    wanted = None if topics is None else set(topics)
    out: dict[str, list[tuple[int, object]]] = {}
    topic = None
    try:
        with Reader(bag) as reader:
            conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
            for c in conns:
                out.setdefault(c.topic, [])
                if c.msgtype not in store.types:
                    raise RecordingError(
                        f"{path}: topic {c.topic} has type {c.msgtype}, not a ROS 2 Jazzy standard type")
            if conns:
                for conn, stamp, raw in reader.messages(connections=conns):
                    topic = conn.topic
                    out[conn.topic].append((stamp, store.deserialize_cdr(raw, conn.msgtype)))
    except RecordingError:
        raise
    except (Exception, MemoryError) as exc:          # noqa: BLE001 - rosbags/zstd/CDR raise many types
        item = f"topic {topic}" if topic else "rosbag2 reader"
        raise RecordingFileError(bag, item, "a readable recording",
                                 f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}") from exc
    return out


def recording_summary(path: str | PathLike) -> dict[str, Any]:
    """What a recording holds, as JSON-able data::

        {"path", "storage" ('mcap'), "version" (rosbag2 metadata version), "message_count",
         "start_ns", "end_ns" (first and last log time), "duration_ns", "duration_s",
         "topics": {topic: {"type", "count", "durability" ('transient_local', 'volatile', ...)}},
         "plate_layout", "reaction_layout"}

    ``plate_layout`` says how the force plates are recorded: ``"cloud"`` (``/legfoot/forceplates``,
    the graph's), ``"per_plate"`` (``/legfoot/forceplate<n>/wrench`` and ``cop`` only: a recording
    made before the cloud) or None (no plates); ``reaction_layout`` the joint reactions:
    ``"cloud"`` (``/legfoot/reactions``, or a leg's ``/legfoot/<side>/reactions``), ``"per_joint"``
    (``/legfoot/reaction/<joint>`` only: a recording made before the cloud) or None.
    """
    from rosbags.rosbag2 import Reader
    from ruamel.yaml import YAML

    path = check_recording(path)
    topics: dict[str, dict[str, Any]] = {}
    with Reader(path) as reader:
        for c in reader.connections:
            entry = topics.setdefault(c.topic, {"type": c.msgtype, "count": 0, "durability": None})
            entry["count"] += c.msgcount
            qos = getattr(c.ext, "offered_qos_profiles", None)
            if qos:
                entry["durability"] = qos[0].durability.name.lower()
        count = reader.message_count
        start = reader.start_time if count else 0
        end = reader.end_time - 1 if count else 0          # rosbags' end_time is exclusive
        meta = path / "metadata.yaml"
        version = None
        storage = "mcap" if path.is_file() else None
        if path.is_dir() and meta.is_file():
            info = YAML(typ="safe").load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
            version, storage = info.get("version"), info.get("storage_identifier")
    layout = ("cloud" if FORCEPLATES_TOPIC in topics else
              "per_plate" if any(wire.plate_number(t) is not None for t in topics) else None)
    clouds, joints = zip(*(_reaction_topics(s) for s in (None, "right", "left")))
    reactions = ("cloud" if any(t in topics for t in clouds) else
                 "per_joint" if any(t in topics for ts in joints for t in ts) else None)
    return {"path": str(path), "storage": storage, "version": version, "message_count": count,
            "start_ns": start, "end_ns": end, "duration_ns": end - start, "duration_s": (end - start) / 1e9,
            "topics": topics, "plate_layout": layout, "reaction_layout": reactions}


def _cloud_positions(msg: Any, n_labels: int) -> np.ndarray:
    """(n_labels, 3) float64 of a marker cloud written as RecordingWriter writes them (points
    placed by ``label_index``; missing points NaN)."""
    names = [f.name for f in msg.fields]
    if names[:3] != ["x", "y", "z"] or "label_index" not in names or int(msg.point_step) != 16:
        raise RecordingError(f"marker cloud: expected fields x, y, z, label_index (16-byte points), got {names} "
                             f"({msg.point_step}-byte points)")
    pts = np.frombuffer(bytes(msg.data), dtype=CLOUD_POINT_DTYPE, count=int(msg.width) * int(msg.height))
    out = np.full((n_labels, 3), np.nan)
    idx = pts["label_index"].astype(np.int64)
    ok = idx < n_labels
    out[idx[ok]] = np.stack([pts["x"], pts["y"], pts["z"]], axis=1)[ok].astype(float)
    return out


@dataclass(frozen=True)
class RecordedPlate:
    """One force plate's samples as a recording holds them, lab frame: ``stamps_ns`` (N,) header
    stamps, ``force_n`` (N, 3) the ground on the foot (N; NaN where the signal was unknown),
    ``cop_m`` (N, 3) the centre of pressure (m; NaN while unloaded), ``free_moment_nm`` (N, 3)
    about it (N·m). ``topic`` is where they came from: the plate cloud (``/legfoot/forceplates``,
    every plate at the cloud's stamps) or, in recordings made before it, the plate's
    ``/legfoot/forceplate<n>/wrench`` (with the ``cop`` of the same stamp)."""

    number: int
    topic: str
    stamps_ns: np.ndarray
    force_n: np.ndarray
    cop_m: np.ndarray
    free_moment_nm: np.ndarray


def _cloud_rows(layout: wire.RowCloud, msg: Any, where: str) -> np.ndarray:
    """(N, layout.n_values) rows of a cloud of ``layout`` written as :class:`RecordingWriter` writes
    them (row r is the point whose index field is ``layout.first_index`` + r; N the largest such
    r + 1; a row without a point NaN)."""
    fields = [(f.name, int(f.offset), int(f.datatype), int(f.count)) for f in msg.fields]
    want = list(layout.fields)
    if fields != want or bool(msg.is_bigendian) or int(msg.point_step) != layout.point_step:
        raise RecordingError(f"{where}: expected a {layout.what} cloud of fields {[f[0] for f in want]} "
                             f"({layout.point_step}-byte little-endian points), got fields {[f[0] for f in fields]} ({msg.point_step}-byte points"
                             + (", big endian" if msg.is_bigendian else "") + ")")
    count = int(msg.width) * int(msg.height)
    data = msg.data.tobytes() if isinstance(msg.data, np.ndarray) else bytes(msg.data)
    if len(data) < count * layout.point_step:
        raise RecordingError(f"{where}: a {layout.what} cloud of {count} points holds {len(data)} bytes of data")
    pts = np.frombuffer(data, dtype=layout.dtype, count=count)
    row = pts[layout.index].astype(np.int64) - layout.first_index
    if count and row.min() < 0:
        first = layout.first_index
        raise RecordingError(f"{where}: {layout.index} {int(row.min()) + first} in a {layout.what} cloud, expected "
                             f"{first}, {first + 1}, ...")
    out = np.full((int(row.max()) + 1 if count else 0, layout.n_values), np.nan)
    for c, name in enumerate(layout.values):
        out[row, c] = pts[name]
    return out


def _cloud_plates(msg: Any, where: str) -> np.ndarray:
    """(P, 9) plate rows (force, COP, free moment) of a force-plate cloud written as
    :meth:`RecordingWriter.write_plates` writes them (row n - 1 is the point whose ``plate`` is
    n; P the largest number; a plate without a point NaN)."""
    return _cloud_rows(PLATE_CLOUD, msg, where)


def _plate_topics(filtered: bool) -> tuple[str, str, str]:
    """(cloud, wrench kind, cop kind) of the raw or filtered plates."""
    if filtered:
        return FORCEPLATES_FILTERED_TOPIC, "wrench_filtered", "cop_filtered"
    return FORCEPLATES_TOPIC, "wrench", "cop"


def _recorded_plates(rec: Mapping[str, list[tuple[int, Any]]], where: str, filtered: bool) -> list[RecordedPlate]:
    """The plates of read messages (:func:`read_recording`): from the plate cloud when the
    recording has one, else from the per-plate topics (plates 1, 2, ... up to the first number
    without a wrench topic)."""
    cloud_topic, wrench_kind, cop_kind = _plate_topics(filtered)
    clouds = rec.get(cloud_topic) or []
    if clouds:
        stamps = np.array([_header_ns(m) for _, m in clouds], dtype=np.int64)
        order = np.argsort(stamps, kind="stable")
        rows = [_cloud_plates(clouds[i][1], f"{where}: {cloud_topic} message {i}") for i in order]
        p = max(len(r) for r in rows)
        table = np.full((len(rows), p, 9), np.nan)
        for k, r in enumerate(rows):
            table[k, :len(r)] = r
        return [RecordedPlate(n + 1, cloud_topic, stamps[order], table[:, n, 0:3].copy(), table[:, n, 3:6].copy(),
                              table[:, n, 6:9].copy()) for n in range(p)]
    plates = []
    n = 1
    while forceplate_topic(n, wrench_kind) in rec:
        wr = rec[forceplate_topic(n, wrench_kind)]
        ws = np.array([_header_ns(m) for _, m in wr], dtype=np.int64)
        force = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z] for _, m in wr], dtype=float)
        torque = np.array([[m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z] for _, m in wr], dtype=float)
        cops = {_header_ns(m): (m.point.x, m.point.y, m.point.z) for _, m in rec.get(forceplate_topic(n, cop_kind), [])}
        cop = np.array([cops.get(int(s), (np.nan, np.nan, np.nan)) for s in ws], dtype=float).reshape(-1, 3)
        plates.append(RecordedPlate(n, forceplate_topic(n, wrench_kind), ws, force.reshape(-1, 3), cop,
                                    torque.reshape(-1, 3)))
        n += 1
    return plates


def _plate_read_topics(filtered: bool) -> list[str]:
    cloud_topic, wrench_kind, cop_kind = _plate_topics(filtered)
    return [cloud_topic] + [forceplate_topic(n, kind) for n in range(1, 100) for kind in (wrench_kind, cop_kind)]


def read_recording_plates(path: str | PathLike, *, filtered: bool = False) -> list[RecordedPlate]:
    """Every force plate of a recording (``filtered``: the filter's), plate 1 first: from the
    plate cloud ``/legfoot/forceplates`` (``/filtered``) when the recording has it, else from
    the per-plate ``/legfoot/forceplate<n>/wrench`` and ``cop`` topics of recordings made before
    the cloud (or of a source asked for them); [] without plates."""
    return _recorded_plates(read_recording(path, topics=_plate_read_topics(filtered)), str(path), filtered)


@dataclass(frozen=True)
class RecordedReactions:
    """The joint reactions of a recording (one leg), lab frame, per frame with kinetics and joint of
    :data:`REACTION_JOINTS` (mtp, midtarsal, talocalcaneal, talocrural, knee): ``stamps_ns`` (N,)
    header stamps, ``centres_m`` (N, 5, 3) the joint centres (m; NaN in a recording made before the
    reactions cloud: its per-joint wrenches have no point), ``forces_n`` (N, 5, 3) the force of the
    proximal on the distal body (N), ``moments_nm`` (N, 5, 3) (N·m; zero at the foot joints, the
    knee moment at the knee). ``layout``: ``"cloud"`` (read from ``topic``, the reactions cloud),
    ``"per_joint"`` (from the per-joint ``/legfoot/reaction/<joint>`` WrenchStamped of a recording
    made before it; ``topic`` the first of them; a joint without a message at a stamp NaN) or None
    (no reactions: N = 0)."""

    topic: str | None
    layout: str | None
    stamps_ns: np.ndarray
    centres_m: np.ndarray
    forces_n: np.ndarray
    moments_nm: np.ndarray


def _reaction_topics(side: str | None) -> tuple[str, list[str]]:
    """(the reactions cloud, the per-joint topics) of the graph's own leg or of ``side``'s."""
    if side is None:
        return REACTIONS_TOPIC, [reaction_topic(j) for j in REACTION_JOINTS]
    return leg_topic(REACTIONS_TOPIC, side), [leg_topic(reaction_topic(j), side) for j in REACTION_JOINTS]


def read_recording_reactions(path: str | PathLike, *, side: str | None = None) -> RecordedReactions:
    """The joint reactions of a recording: from the reactions cloud ``/legfoot/reactions`` (of a
    both-legs graph's ``side``: ``/legfoot/<side>/reactions``) when the recording has it, else from
    the per-joint ``/legfoot/reaction/<joint>`` topics of recordings made before the cloud (or of a
    dynamics node asked for them); frames in stamp order (:class:`RecordedReactions`). A cloud
    that is not of the reactions layout is refused naming the recording, topic and message."""
    cloud_topic, joint_topics = _reaction_topics(side)
    rec = read_recording(path, topics=[cloud_topic, *joint_topics])
    n_joints = len(REACTION_JOINTS)
    clouds = rec.get(cloud_topic) or []
    if clouds:
        stamps = np.array([_header_ns(m) for _, m in clouds], dtype=np.int64)
        order = np.argsort(stamps, kind="stable")
        table = np.full((len(clouds), n_joints, 9), np.nan)
        for k, i in enumerate(order):
            rows = _cloud_rows(REACTIONS_CLOUD, clouds[i][1], f"{path}: {cloud_topic} message {i}")[:n_joints]
            table[k, :len(rows)] = rows
        return RecordedReactions(cloud_topic, "cloud", stamps[order], table[:, :, 0:3], table[:, :, 3:6],
                                 table[:, :, 6:9])
    present = [t for t in joint_topics if rec.get(t)]
    if not present:
        empty = np.zeros((0, n_joints, 3))
        return RecordedReactions(None, None, np.zeros(0, dtype=np.int64), empty, empty.copy(), empty.copy())
    per_joint = {t: ([_header_ns(m) for _, m in rec[t]],
                     [[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z,
                       m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z] for _, m in rec[t]]) for t in present}
    stamps = np.unique(np.concatenate([np.asarray(v[0], dtype=np.int64) for v in per_joint.values()]))
    table = np.full((len(stamps), n_joints, 6), np.nan)
    for j, t in enumerate(joint_topics):
        if t in per_joint:
            at = np.searchsorted(stamps, np.asarray(per_joint[t][0], dtype=np.int64))
            table[at, j] = np.asarray(per_joint[t][1], dtype=float).reshape(-1, 6)
    return RecordedReactions(present[0], "per_joint", stamps, np.full((len(stamps), n_joints, 3), np.nan),
                             table[:, :, 0:3], table[:, :, 3:6])


def read_recording_trial(path: str | PathLike) -> Trial:
    """A rosbag2 recording of our topics (anyone's that carries them) as a :class:`Trial`, so
    that it can be mapped and processed like a capture file: markers from ``/legfoot/markers``
    with the labels of ``/legfoot/markers/labels`` (the lab's own labels, e.g. ``R_M1``, or
    protocol labels), the rate from the stamps; the plates as :func:`read_recording_plates`
    reads them (the plate cloud, or the per-plate topics of an older recording), each at its
    own stamps. Times are from the first marker frame's stamp. Plate corners are not in a
    recording (NaN)."""
    p = Path(path)
    rec = read_recording(path, topics=[MARKERS_TOPIC, MARKER_LABELS_TOPIC, *_plate_read_topics(False)])
    if not rec.get(MARKERS_TOPIC):
        raise RecordingError(f"{p}: no {MARKERS_TOPIC} messages; a trial needs the marker clouds")
    if not rec.get(MARKER_LABELS_TOPIC):
        raise RecordingError(f"{p}: no {MARKER_LABELS_TOPIC} message; the marker clouds cannot be named")
    labels, _ = wire.parse_labels_text(rec[MARKER_LABELS_TOPIC][-1][1].data)
    stamps = np.array([_header_ns(m) for _, m in rec[MARKERS_TOPIC]], dtype=np.int64)
    order = np.argsort(stamps, kind="stable")
    stamps = stamps[order]
    if len(stamps) < 2 or np.any(np.diff(stamps) <= 0):
        raise RecordingError(f"{p}: {MARKERS_TOPIC}: expected at least 2 frames with increasing stamps, "
                             f"got {len(stamps)} frame(s)" + (" with repeated stamps" if len(stamps) > 1 else ""))
    positions = np.stack([_cloud_positions(rec[MARKERS_TOPIC][i][1], len(labels)) for i in order])
    t0 = stamps[0]
    rate = 1e9 / float(np.median(np.diff(stamps)))
    recorded = _recorded_plates(rec, str(p), False)
    plates = []
    for plate in recorded:
        ws = plate.stamps_ns
        prate = 1e9 / float(np.median(np.diff(ws))) if len(ws) > 1 else rate
        plates.append(ForcePlateData(f"plate {plate.number}", prate, (ws - t0) * 1e-9, plate.force_n, plate.cop_m,
                                     plate.free_moment_nm, _corners_from_cop(plate.cop_m)))
    where = f"the plate cloud {FORCEPLATES_TOPIC}" if recorded and recorded[0].topic == FORCEPLATES_TOPIC else \
        f"{forceplate_topic(1)} .." if recorded else "no plate topics"
    markers = MarkerData(labels, positions, rate, (stamps - t0) * 1e-9)
    return Trial(source=str(p), markers=markers, plates=plates,
                 notes=[f"rosbag2 recording {p}: {len(stamps)} marker frames at {rate:.6g} Hz, {len(plates)} plates "
                        f"({where}); plate corners are not recorded: taken as the bounding box of the recorded "
                        f"centres of pressure plus {PLATE_MARGIN_M * 100:g} cm"])


PLATE_MARGIN_M: Final = 0.05


def _corners_from_cop(cop: np.ndarray) -> np.ndarray:
    """(4, 3) corners of the COP's bounding box widened by PLATE_MARGIN_M (a plate never loaded:
    a 1 cm square at the origin, far from any foot)."""
    ok = np.isfinite(cop).all(axis=1)
    if not ok.any():
        lo, hi, z = np.array([-0.005, -0.005]), np.array([0.005, 0.005]), 0.0
    else:
        lo, hi = cop[ok, :2].min(axis=0) - PLATE_MARGIN_M, cop[ok, :2].max(axis=0) + PLATE_MARGIN_M
        z = float(np.median(cop[ok, 2]))
    return np.array([[lo[0], lo[1], z], [hi[0], lo[1], z], [hi[0], hi[1], z], [lo[0], hi[1], z]])


def _header_ns(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
