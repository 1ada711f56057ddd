"""A rerun (rerun-sdk 0.41) recording of the leg-and-foot graph: 3-D lab view and time series.

:class:`RerunLog` takes plain arrays (no ROS) and logs them to a ``.rrd`` file and/or a viewer:

==================================  ==============================================================
entity                              what
==================================  ==============================================================
``/lab``                            lab frame, right-handed, Z up (static ``ViewCoordinates``)
``/lab/markers``                    ``Points3D`` of the marker cloud, labelled (NaN points left
                                    out); right-leg labels red, left-leg blue
``/lab/segments/<body>``            ``Transform3D`` (pose of ``/legfoot/segments``) and
                                    ``TransformAxes3D`` (axes 6 cm): the body frames
``/lab/grf/forceplate<n>``          ``Arrows3D`` of the ground reaction force at the COP
                                    (1 mm per N: body weight ~ 0.7 m), cleared while unloaded
``/joints/angle_deg/<dof>``         ``Scalars``: the seven joint angles, deg
``/joints/moment_nm/<dof>``         ``Scalars``: the seven joint moments, N·m (JointState effort)
``/plates/fz_n/forceplate<n>``      ``Scalars``: vertical ground reaction force, N
==================================  ==============================================================

Every entry is logged on the ``capture`` timeline (a timestamp: the message's header stamp), and
the default blueprint lays out the 3-D view beside the angle, moment and GRF plots. The file
written by :meth:`RerunLog.close` is a complete ``.rrd`` (footer included) that ``rerun FILE``
opens. ``spawn_viewer`` starts a ``rerun`` viewer bound to 127.0.0.1 only and streams to it too.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import rerun as rr
import rerun.blueprint as rrb

__all__ = ["RerunLog", "GRF_ARROW_M_PER_N", "blueprint"]

GRF_ARROW_M_PER_N = 1e-3
"""Length of the GRF arrow per newton (m/N)."""
AXES_LENGTH_M = 0.06
TIMELINE = "capture"
_RIGHT, _LEFT, _OTHER = (220, 60, 40), (40, 110, 230), (200, 200, 200)
_ARROW = (30, 170, 60)


def blueprint() -> rrb.Blueprint:
    """3-D lab view on the left; joint angles, joint moments and vertical GRF stacked on the right."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="/lab", name="markers, segments, GRF"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/joints/angle_deg", name="joint angles (deg)"),
                rrb.TimeSeriesView(origin="/joints/moment_nm", name="joint moments (N·m)"),
                rrb.TimeSeriesView(origin="/plates/fz_n", name="vertical GRF (N)"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def _rerun_executable() -> str:
    here = Path(sys.executable).parent / "rerun"
    if here.is_file() and os.access(here, os.X_OK):
        return str(here)
    found = shutil.which("rerun")
    if not found:
        raise FileNotFoundError("rerun viewer executable not found next to Python or on PATH")
    return found


class RerunLog:
    """One rerun recording; ``path`` (``.rrd``) and/or ``spawn_viewer``. Use :meth:`close`."""

    def __init__(self, path: str | os.PathLike | None = None, *, spawn_viewer: bool = False, port: int = 9876,
                 application_id: str = "legfoot_ros", recording_id: str | None = None) -> None:
        if path is None and not spawn_viewer:
            raise ValueError("RerunLog: give a .rrd path, spawn_viewer=True, or both")
        self.path = None if path is None else Path(path)
        self.viewer: subprocess.Popen | None = None
        self._rec = rr.RecordingStream(application_id, recording_id=recording_id)
        bp = blueprint()
        sinks = []
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(str(self.path)))
        if spawn_viewer:
            self.viewer = subprocess.Popen([_rerun_executable(), "--bind", "127.0.0.1", "--port", str(int(port)),
                                            "--expect-data-soon"], stdin=subprocess.DEVNULL,
                                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{int(port)}/proxy"))
        self._rec.set_sinks(*sinks, default_blueprint=bp)
        self._rec.log("/lab", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._series: set[str] = set()
        self._loaded: dict[int, bool] = {}
        self.closed = False

    # -- helpers
    def _time(self, stamp_ns: int) -> None:
        self._rec.set_time(TIMELINE, timestamp=np.datetime64(int(stamp_ns), "ns"))

    def _scalar(self, path: str, name: str, value: float) -> None:
        if path not in self._series:
            self._rec.log(path, rr.SeriesLines(names=name), static=True)
            self._series.add(path)
        self._rec.log(path, rr.Scalars(float(value)))

    # -- logging
    def markers(self, stamp_ns: int, labels: Sequence[str], positions_m: np.ndarray) -> None:
        """A marker cloud: ``positions_m`` (M, 3) m, one row per label; NaN rows are not drawn."""
        pos = np.asarray(positions_m, dtype=float)
        ok = np.all(np.isfinite(pos), axis=1)
        names = [labels[i] if i < len(labels) else f"p{i}" for i in np.flatnonzero(ok)]
        colors = [_RIGHT if n.startswith("right/") else _LEFT if n.startswith("left/") else _OTHER for n in names]
        self._time(stamp_ns)
        self._rec.log("/lab/markers", rr.Points3D(pos[ok], labels=names, colors=colors, radii=0.007,
                                                  show_labels=False))

    def segments(self, stamp_ns: int, positions_m: np.ndarray, quaternions_xyzw: np.ndarray,
                 names: Sequence[str]) -> None:
        """Body poses: origins (B, 3) m and unit quaternions (B, 4) x, y, z, w, lab frame."""
        self._time(stamp_ns)
        for name, p, q in zip(names, np.asarray(positions_m, dtype=float), np.asarray(quaternions_xyzw, dtype=float)):
            if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
                continue
            self._rec.log(f"/lab/segments/{name}", rr.Transform3D(translation=p, quaternion=rr.Quaternion(xyzw=q)),
                          rr.TransformAxes3D(AXES_LENGTH_M))

    def plate(self, stamp_ns: int, n: int, force_n: np.ndarray, cop_m: np.ndarray) -> None:
        """Plate ``n``'s ground reaction force (N) at its COP (m); cleared when the COP is NaN."""
        f = np.asarray(force_n, dtype=float)
        c = np.asarray(cop_m, dtype=float)
        self._time(stamp_ns)
        if np.all(np.isfinite(f)):
            self._scalar(f"/plates/fz_n/forceplate{n}", f"plate {n}", f[2])
        path = f"/lab/grf/forceplate{n}"
        if np.all(np.isfinite(c)) and np.all(np.isfinite(f)):
            self._rec.log(path, rr.Arrows3D(origins=[c], vectors=[f * GRF_ARROW_M_PER_N], colors=[_ARROW],
                                            labels=[f"{np.linalg.norm(f):.0f} N"], show_labels=False))
            self._loaded[n] = True
        elif self._loaded.get(n, True):
            self._rec.log(path, rr.Clear(recursive=False))
            self._loaded[n] = False

    def joint_state(self, stamp_ns: int, names: Sequence[str], position_rad: np.ndarray,
                    effort_nm: np.ndarray | None) -> None:
        """Joint angles (rad, plotted in deg) and moments (N·m) by DOF name."""
        self._time(stamp_ns)
        pos = np.asarray(position_rad, dtype=float)
        for name, a in zip(names, pos):
            if np.isfinite(a):
                self._scalar(f"/joints/angle_deg/{name}", name, np.degrees(a))
        if effort_nm is not None:
            for name, m in zip(names, np.asarray(effort_nm, dtype=float)):
                if np.isfinite(m):
                    self._scalar(f"/joints/moment_nm/{name}", name, m)

    def close(self) -> None:
        """Flush and close the sinks (the .rrd gets its footer). Idempotent. A spawned viewer
        keeps running."""
        if self.closed:
            return
        self.closed = True
        self._rec.flush()
        self._rec.disconnect()
