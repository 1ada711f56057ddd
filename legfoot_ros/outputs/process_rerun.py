"""The rerun recording of ``legfoot process``: ``DIR/legfoot.rrd``, the layout and blueprint of
``legfoot replay``'s (``outputs.rerun_log``), from a whole processed leg at once.

What is in it (each entity sent in one ``rr.send_columns`` call):

* ``/lab/markers``: this leg's filtered protocol markers and the other leg's mapped ones
  (``right/M9``, ``left/M9`` ...), per frame;
* ``/lab/segments/<body>``: the six bodies' poses where the frame has kinetics (cleared
  elsewhere: the solved configuration exists only there);
* ``/lab/grf/<side>_foot``: the foot's ground reaction force as the inverse dynamics used it
  (filtered, summed over the plates under the foot, results.csv ``grf_*``) from its COP, at
  frames with a contact and a measured load, and ``/plates/fz_n/<side>_foot`` its vertical
  component (0 off contact, a gap where not measured, as results.csv);
* ``/lab/reactions/<joint>``: each joint's reaction force (mtp, midtarsal, talocalcaneal,
  talocrural: the proximal body on the distal; knee: the thigh on the leg), results.csv
  ``<joint>_force_{x,y,z}_n``, as an arrow from the joint centre (1 mm per N, like the GRF);
* ``/joints/angle_deg/<dof>``, ``/joints/moment_nm/<dof>``, ``/joints/power_w/<dof>``: the
  measured DOFs' angles (deg), moments (N·m) and powers (W), NaN (a gap) without kinetics.

Timelines: ``capture`` (s, results.csv ``time_s``) for everything, and ``gait_phase_pct`` (% of
the stride, results.csv ``gait_phase_pct``, from ``process_outputs.gait_phase_pct``) for the
plots: every scalar series is sent again per stride as ``<series>/stride<k>`` (k from 1, in
``result.strides`` order; the frames results.csv puts in that stride) on that timeline only, so
that selecting it in the viewer's time panel overlays the strides on the gait-cycle axis, one
curve each (one entity over several strides would zig-zag between them). The 3-D entities are
on ``capture`` only.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from legfoot_ros.core.conventions import DOF_NAMES, REACTION_JOINTS
from legfoot_ros.core.protocol import PROTOCOL_MARKERS
from legfoot_ros.core.pipeline import ProcessResult
from legfoot_ros.wire import SEGMENT_BODIES
from legfoot_ros.outputs.process_outputs import ResultColumns
from legfoot_ros.outputs.process_recording import JOINT_POINTS, joint_points, segment_poses
from legfoot_ros.outputs.rrd_file import RrdColumns, RrdSummary, log_rrd

__all__ = ["RRD_NAME", "RrdColumns", "RrdSummary", "log_rrd", "rrd_columns", "stride_of_frame"]

RRD_NAME = "legfoot.rrd"
"""The file name in a leg's output directory."""


def stride_of_frame(result: ProcessResult) -> np.ndarray:
    """Per frame, the index in ``result.strides`` of the stride whose gait phase results.csv
    gives it (``process_outputs.gait_phase_pct``: a frame on a shared boundary goes to the later
    stride), -1 outside every stride."""
    owner = np.full(len(result.time_s), -1)
    for k, s in enumerate(result.strides):
        owner[(result.time_s >= s.start_s) & (result.time_s <= s.end_s)] = k
    return owner


def rrd_columns(result: ProcessResult, columns: ResultColumns | None = None) -> RrdColumns:
    """The arrays :func:`log_rrd` sends for one processed leg (see the module docstring); the
    per-frame values from ``columns`` (its ``process_outputs.ResultColumns``, built here when None)."""
    c = columns if columns is not None else ResultColumns.of(result)
    t = np.asarray(c.time_s, dtype=float)
    n = len(t)
    other = "left" if result.side == "right" else "right"
    labels, columns = [], []
    for side, markers in ((result.side, result.markers.positions), (other, result.other_markers)):
        for m in PROTOCOL_MARKERS:
            if m in markers:
                labels.append(f"{side}/{m}")
                columns.append(np.asarray(markers[m], dtype=float))
    origins, quats = segment_poses(result)
    cop = c.cop_m  # as results.csv: no COP off contact
    force = np.asarray(c.grf_n, dtype=float)
    points = joint_points(result)
    forces = {**{j: c.reaction_forces_n[:, i] for i, j in enumerate(REACTION_JOINTS)}, "knee": c.knee_force_n}
    series = {"angle_deg": c.angles_deg, "moment_nm": c.with_kinetics(c.moments_nm),
              "power_w": c.with_kinetics(c.power_w)}
    plots = [(f"/joints/{kind}/{d}", d, values[:, k]) for kind, values in series.items()
             for k, d in enumerate(DOF_NAMES) if d in result.measured_dofs]
    phase, owner = c.gait_phase_pct, stride_of_frame(result)
    strides = [(owner == k, phase[owner == k]) for k in range(len(result.strides))]
    return RrdColumns(f"{Path(result.source).name} ({result.side} leg)", result.side, t, labels,
                      np.stack(columns, axis=1) if columns else np.zeros((n, 0, 3)), list(SEGMENT_BODIES), origins,
                      quats, force, cop,
                      [(joint, forces[joint], points[:, i]) for i, joint in enumerate(JOINT_POINTS)], plots, strides)
