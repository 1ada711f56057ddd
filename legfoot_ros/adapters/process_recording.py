"""The rosbag2 MCAP recording of ``legfoot process``: inputs and results on the node graph's
topics (standard message types only), via ``recording.RecordingWriter``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..core.conventions import DOF_NAMES, REACTION_JOINTS
from ..core.model import BODY_STRUCTURE
from ..core.protocol import PROTOCOL_MARKERS
from ..core.trial import Trial
from ..pipeline import ProcessResult
from ..wire import LAB_FRAME, MARKERS_FILTERED_TOPIC, SUMMARY_TOPIC
from .recording import RecordingWriter, forceplate_topic, reaction_topic, rotation_to_quaternion


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def write_process_recording(result: ProcessResult, trial: Trial, path: Path) -> dict[str, int]:
    """Write ``path`` (a rosbag2 directory, replaced if it exists): protocol markers raw and
    filtered, every plate's wrench at its centre of pressure and the COP at the plate rate, joint
    states (angle rad, angular velocity rad/s, moment N·m as effort), reaction forces of the four
    joints and the knee, the six bodies' poses, diagnostics per frame and a JSON summary.
    Returns the message count per topic."""
    import shutil

    if path.exists():
        shutil.rmtree(path)
    labels = [m for m in PROTOCOL_MARKERS]
    n = len(result.time_s)
    nan = np.full((n, 3), np.nan)
    filt = np.stack([result.markers.positions.get(m, nan) for m in labels], 1)
    rawarr = np.stack([result.markers.raw.get(m, nan) for m in labels], 1)
    origins, quats = segment_poses(result)
    with RecordingWriter(path, overwrite=True) as w:
        w.write_marker_labels(labels, stamp_ns=_ns(result.time_s[0]))
        for k, t in enumerate(result.time_s):
            ns = _ns(t)
            w.write_markers(rawarr[k], stamp_ns=ns)
            w.write_markers(filt[k], stamp_ns=ns, topic=MARKERS_FILTERED_TOPIC)
            if result.valid[k]:
                kin = result.kinetics
                w.write_joint_state(stamp_ns=ns, names=list(DOF_NAMES), position=result.drivers.angles[k].tolist(),
                                    velocity=result.drivers.angular_velocity[k].tolist(),
                                    effort=kin.joint_moments[k].tolist())
                for j, name in enumerate(REACTION_JOINTS):
                    w.write_wrench(reaction_topic(name), stamp_ns=ns, frame_id=LAB_FRAME,
                                   force_n=kin.reaction_forces[k, j], torque_nm=np.zeros(3))
                w.write_wrench(reaction_topic("knee"), stamp_ns=ns, frame_id=LAB_FRAME, force_n=kin.knee_force[k],
                               torque_nm=kin.knee_moment[k])
                w.write_poses(stamp_ns=ns, frame_id=LAB_FRAME, positions_m=origins[k], quaternions_xyzw=quats[k])
            w.write_diagnostics(stamp_ns=ns, statuses=[{
                "name": "legfoot_process: frame", "level": 0 if result.valid[k] else 1,
                "message": "ok" if result.valid[k] else "no kinetics", "hardware_id": "legfoot_process",
                "values": {"quality": str(int(result.quality[k])),
                           "constraint_residual": f"{result.kinetics.residual[k]:.3e}",
                           "loaded_body": result.loaded_body[k]}}])
        for n, plate in enumerate(trial.plates, start=1):
            for i, t in enumerate(plate.time_s):
                ns = _ns(float(t))
                cop = plate.cop_m[i]
                w.write_wrench(forceplate_topic(n, "wrench"), stamp_ns=ns, frame_id=LAB_FRAME,
                               force_n=plate.force_n[i], torque_nm=plate.free_moment_nm[i])
                if np.all(np.isfinite(cop)):
                    w.write_point(forceplate_topic(n, "cop"), stamp_ns=ns, frame_id=LAB_FRAME, point_m=cop)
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
    from ..core.model import SLOTS
    return SLOTS.index(name)
