"""The rosbag2 MCAP recording of ``legfoot process``: inputs and results on the node graph's
topics, in the graph's layout (the plates in one cloud per sample, ``/legfoot/forceplates``; the
joint reactions in one cloud per frame, ``/legfoot/reactions``; standard message types only), via
``recording.RecordingWriter``."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from legfoot_ros.core.conventions import DOF_NAMES, joint_effort
from legfoot_ros.core.model import BODY_STRUCTURE
from legfoot_ros.core.protocol import PROTOCOL_MARKERS
from legfoot_ros.core.trial import Trial
from legfoot_ros.core.pipeline import ProcessResult
from legfoot_ros.wire import LAB_FRAME, MARKERS_FILTERED_TOPIC, SUMMARY_TOPIC, reaction_rows
from legfoot_ros.recordings.recording import RecordingWriter, plate_rows, rotation_to_quaternion


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def _ns_array(t: np.ndarray) -> np.ndarray:
    """(N,) int64 ns of times in s, rounded as :func:`_ns` rounds (half to even)."""
    return np.rint(np.asarray(t, dtype=float) * 1e9).astype(np.int64)


def write_process_recording(result: ProcessResult, trial: Trial, path: Path, *,
                            overwrite: bool = False) -> dict[str, int]:
    """Write ``path`` (a rosbag2 directory; an existing one is replaced if this package wrote it,
    or with ``overwrite`` if another tool did, ``recording.check_recording_path``): protocol markers raw and
    filtered, the force plates as the graph's plate cloud (``/legfoot/forceplates``: every plate's
    force, centre of pressure and free moment in one message) at the plate rate, joint
    states (angle rad, angular velocity rad/s, effort N·m in the angle's sense: ``joint_effort``, -moment), the joint
    reactions as the graph's reactions cloud (``/legfoot/reactions``: per joint of the four and the
    knee its centre, :func:`joint_points`, the force of the proximal on the distal body and the
    moment), the six bodies' poses, diagnostics per frame and a JSON summary.
    Each topic is written as one batch (``RecordingWriter.write_*_batch``, ``write_wrenches``,
    ...); every message's log time is its header stamp. Returns the message count per topic."""
    labels = [m for m in PROTOCOL_MARKERS]
    n = len(result.time_s)
    nan = np.full((n, 3), np.nan)
    filt = np.stack([result.markers.positions.get(m, nan) for m in labels], 1)
    rawarr = np.stack([result.markers.raw.get(m, nan) for m in labels], 1)
    origins, quats = segment_poses(result)
    stamps = _ns_array(result.time_s)
    valid = np.asarray(result.valid, dtype=bool)
    vs = stamps[valid]
    kin = result.kinetics
    loaded_body = result.loaded_body            # a property computed on each access
    # chunks by size only (no wall-clock period): a trial gives the same bytes however busy the machine
    with RecordingWriter(path, overwrite=overwrite, replace_own=True, chunk_period_s=math.inf) as w:
        w.write_marker_labels(labels, stamp_ns=_ns(result.time_s[0]))
        w.write_markers_batch(rawarr, stamps_ns=stamps)
        w.write_markers_batch(filt, stamps_ns=stamps, topic=MARKERS_FILTERED_TOPIC)
        w.write_joint_states(stamps_ns=vs, names=list(DOF_NAMES), position=result.drivers.angles[valid],
                             velocity=result.drivers.angular_velocity[valid],
                             effort=joint_effort(kin.joint_moments[valid]))
        w.write_reactions_batch(reaction_rows(joint_points(result)[valid], kin.reaction_forces[valid],
                                              kin.knee_force[valid], kin.knee_moment[valid]),
                                stamps_ns=vs, frame_id=LAB_FRAME)
        w.write_poses_batch(stamps_ns=vs, frame_id=LAB_FRAME, positions_m=origins[valid],
                            quaternions_xyzw=quats[valid])
        w.write_diagnostics_batch(stamps_ns=stamps, statuses=[[{
            "name": "legfoot_process: frame", "level": 0 if valid[k] else 1,
            "message": "ok" if valid[k] else "no kinetics", "hardware_id": "legfoot_process",
            "values": {"quality": str(int(result.quality[k])), "constraint_residual": f"{kin.residual[k]:.3e}",
                       "loaded_body": loaded_body[k]}}] for k in range(n)])
        if trial.plates:
            plate_ns, plates = plate_rows(trial.plates, [_ns_array(p.time_s) for p in trial.plates])
            w.write_plates_batch(plates, stamps_ns=plate_ns, frame_id=LAB_FRAME)
        w.write_string(SUMMARY_TOPIC, stamp_ns=_ns(result.time_s[-1]),
                       text=json.dumps({"source": result.source, "side": result.side,
                                        "frames": len(result.time_s), "frames_with_kinetics": int(result.valid.sum())}))
        return dict(w.counts)


JOINT_POINTS: dict[str, str] = {"mtp": "P2", "midtarsal": "P4", "talocalcaneal": "P7", "talocrural": "P8",
                                "knee": "P9"}
"""The model point at each joint centre (``docs/model.md``): MTP P2 (≡ P3), midtarsal P4 (≡ P5),
talocalcaneal P7, talocrural P8, knee P9: where ``REACTION_JOINTS`` and the knee force act."""


def segment_poses(result: ProcessResult) -> tuple[np.ndarray, np.ndarray]:
    """The six bodies' poses (``BODY_STRUCTURE`` order, = ``wire.SEGMENT_BODIES``) from the
    solved configuration ``kinetics.q``: origins (frames, 6, 3) m (each body's first point) and
    unit quaternions (frames, 6, 4) x, y, z, w, lab frame; NaN at frames without kinetics."""
    q = result.kinetics.q
    frames = result.model.body_frames(np.nan_to_num(q))
    quats = rotation_to_quaternion(frames[:, :6])
    origins = np.stack([q.reshape(len(q), -1, 3)[:, i] for i in
                        [_slot(BODY_STRUCTURE[b][0]) for b in BODY_STRUCTURE]], axis=1)
    quats[~np.all(np.isfinite(q), axis=1)] = np.nan
    return origins, quats


def joint_points(result: ProcessResult) -> np.ndarray:
    """(frames, 5, 3) m: the joint centres of ``JOINT_POINTS`` (mtp, midtarsal, talocalcaneal,
    talocrural, knee) in the solved configuration ``kinetics.q``, lab frame; NaN without kinetics."""
    q = result.kinetics.q.reshape(len(result.kinetics.q), -1, 3)
    return np.stack([q[:, _slot(p)] for p in JOINT_POINTS.values()], axis=1)


def _slot(name: str) -> int:
    from legfoot_ros.core.model import SLOTS
    return SLOTS.index(name)
