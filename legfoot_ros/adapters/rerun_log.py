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
``/lab/reactions/<joint>``          ``Arrows3D`` of a joint's reaction force (N, 1 mm per N) at the
                                    joint centre (``legfoot process`` only)
``/joints/angle_deg/<dof>``         ``Scalars``: the seven joint angles, deg
``/joints/moment_nm/<dof>``         ``Scalars``: the seven joint moments, N·m (JointState effort)
``/joints/power_w/<dof>``           ``Scalars``: joint powers, W (``legfoot process`` only)
``/plates/fz_n/forceplate<n>``      ``Scalars``: vertical ground reaction force, N
==================================  ==============================================================

Two ways in, one layout:

* per message (the recorder node, ``legfoot replay`` and ``live``): :meth:`RerunLog.markers`,
  :meth:`~RerunLog.segments`, :meth:`~RerunLog.plate`, :meth:`~RerunLog.joint_state`, each on
  the ``capture`` timeline as a timestamp (the message's header stamp);
* whole trials already in arrays (``legfoot process``, ``adapters.process_rerun``): the
  ``*_columns`` methods, one ``rr.send_columns`` call per entity, on the ``capture`` timeline
  as a duration (s of the trial, results.csv ``time_s``). A scalar series can
  also be sent on the ``gait_phase_pct`` timeline (:data:`GAIT_TIMELINE`, % of the stride, as a
  duration of 1 s per %: the viewer labels it in s), one entity per stride so that the strides
  overlay as separate curves when that timeline is selected.

The default blueprint (:func:`blueprint`) lays out the 3-D view beside the angle, moment
(power) and GRF plots, the time panel on ``capture``. The file written by
:meth:`RerunLog.close` is a complete ``.rrd`` (footer included) that ``rerun FILE`` opens.
``spawn_viewer`` starts a ``rerun`` viewer bound to 127.0.0.1 only and streams to it too.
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

from ..core.conventions import DOF_NAMES

__all__ = ["RerunLog", "RerunLogError", "GRF_ARROW_M_PER_N", "REACTION_ARROW_M_PER_N", "TIMELINE", "GAIT_TIMELINE",
           "blueprint", "series_color"]

GRF_ARROW_M_PER_N = 1e-3
"""Length of the GRF arrow per newton (m/N)."""
REACTION_ARROW_M_PER_N = GRF_ARROW_M_PER_N
"""Length of a joint reaction-force arrow per newton (m/N): the GRF's scale, so the arrows compare."""
AXES_LENGTH_M = 0.06
TIMELINE = "capture"
GAIT_TIMELINE = "gait_phase_pct"
"""The gait-cycle timeline: % of the stride (results.csv ``gait_phase_pct``), 1 s per %."""
_RIGHT, _LEFT, _OTHER = (220, 60, 40), (40, 110, 230), (200, 200, 200)
_ARROW = (30, 170, 60)
_REACTION = (235, 140, 20)
_PALETTE = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75),
            (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))


class RerunLogError(ValueError):
    """Arrays handed to a ``*_columns`` method have the wrong shape (names what was expected)."""


def series_color(name: str) -> tuple[int, int, int]:
    """The plot colour of a series name: a DOF keeps its colour in every plot and stride."""
    base = name.split(" ")[0]
    i = DOF_NAMES.index(base) if base in DOF_NAMES else len(DOF_NAMES) + sum(base.encode())
    return _PALETTE[i % len(_PALETTE)]


def blueprint(*, powers: bool = False) -> rrb.Blueprint:
    """3-D lab view on the left; joint angles, joint moments (``powers``: joint powers) and
    vertical GRF stacked on the right; the (collapsed) time panel on the ``capture`` timeline."""
    plots = [rrb.TimeSeriesView(origin="/joints/angle_deg", name="joint angles (deg)"),
             rrb.TimeSeriesView(origin="/joints/moment_nm", name="joint moments (N·m)")]
    if powers:
        plots.append(rrb.TimeSeriesView(origin="/joints/power_w", name="joint powers (W)"))
    plots.append(rrb.TimeSeriesView(origin="/plates/fz_n", name="vertical GRF (N)"))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="/lab", name="markers, segments, GRF" + (", joint reactions" if powers else "")),
            rrb.Vertical(*plots),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(state="collapsed", timeline=TIMELINE),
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
    """One rerun recording; ``path`` (``.rrd``) and/or ``spawn_viewer``. Use :meth:`close`.
    ``powers``: the blueprint has the joint-power plot; ``recording_name``: the name the
    viewer lists the recording by."""

    def __init__(self, path: str | os.PathLike | None = None, *, spawn_viewer: bool = False, port: int = 9876,
                 application_id: str = "legfoot_ros", recording_id: str | None = None,
                 powers: bool = False, recording_name: str | None = None) -> None:
        if path is None and not spawn_viewer:
            raise ValueError("RerunLog: give a .rrd path, spawn_viewer=True, or both")
        self.path = None if path is None else Path(path)
        self.viewer: subprocess.Popen | None = None
        self._rec = rr.RecordingStream(application_id, recording_id=recording_id)
        bp = blueprint(powers=powers)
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
        if recording_name:
            self._rec.send_recording_name(recording_name)
        self._rec.log("/lab", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._series: set[str] = set()
        self._loaded: dict[int, bool] = {}
        self.closed = False

    # -- helpers
    def _time(self, stamp_ns: int) -> None:
        self._rec.set_time(TIMELINE, timestamp=np.datetime64(int(stamp_ns), "ns"))

    def _style(self, path: str, name: str) -> None:
        """The series' name and colour (:func:`series_color`), once per entity (static)."""
        if path not in self._series:
            self._rec.log(path, rr.SeriesLines(names=name, colors=[series_color(name)]), static=True)
            self._series.add(path)

    def _scalar(self, path: str, name: str, value: float) -> None:
        self._style(path, name)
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
                    moment_nm: np.ndarray | None) -> None:
        """Joint angles (rad, plotted in deg) and moments (N·m, Winter's sign as results.csv) by DOF name."""
        self._time(stamp_ns)
        pos = np.asarray(position_rad, dtype=float)
        for name, a in zip(names, pos):
            if np.isfinite(a):
                self._scalar(f"/joints/angle_deg/{name}", name, np.degrees(a))
        if moment_nm is not None:
            for name, m in zip(names, np.asarray(moment_nm, dtype=float)):
                if np.isfinite(m):
                    self._scalar(f"/joints/moment_nm/{name}", name, m)

    # -- whole trials: one rr.send_columns per entity (capture = a duration: s of the trial)
    @staticmethod
    def _frames(time_s: np.ndarray, what: str, values: np.ndarray, tail: tuple[int, ...]) -> np.ndarray:
        v = np.asarray(values, dtype=float)
        if v.shape[0] != len(time_s) or v.shape[1:] != tail:
            raise RerunLogError(f"{what}: expected shape {(len(time_s), *tail)} for {len(time_s)} frames, "
                                f"got {v.shape}")
        return v

    @staticmethod
    def _capture(time_s: np.ndarray) -> list[rr.TimeColumn]:
        return [rr.TimeColumn(TIMELINE, duration=np.asarray(time_s, dtype=float))]

    def markers_columns(self, time_s: np.ndarray, labels: Sequence[str], positions_m: np.ndarray) -> None:
        """``/lab/markers`` over a trial: ``positions_m`` (frames, M, 3) m, one column per label
        (``side/`` prefix colours right red, left blue); NaN points are left out of their frame."""
        t = np.asarray(time_s, dtype=float)
        pos = self._frames(t, "markers_columns positions_m", positions_m, (len(labels), 3))
        ok = np.all(np.isfinite(pos), axis=2)
        cols = np.nonzero(ok)[1]
        names = np.asarray(list(labels), dtype=object)
        colors = np.array([_RIGHT if n.startswith("right/") else _LEFT if n.startswith("left/") else _OTHER
                           for n in labels], dtype=np.uint8).reshape(-1, 3)
        self._rec.log("/lab/markers", rr.Points3D.from_fields(radii=0.007, show_labels=False), static=True)
        self._rec.send_columns("/lab/markers", indexes=self._capture(t), columns=rr.Points3D.columns(
            positions=pos[ok], labels=names[cols].tolist(), colors=colors[cols]).partition(ok.sum(axis=1)))

    def segments_columns(self, time_s: np.ndarray, names: Sequence[str], positions_m: np.ndarray,
                         quaternions_xyzw: np.ndarray) -> None:
        """``/lab/segments/<body>`` over a trial: origins (frames, B, 3) m and unit quaternions
        (frames, B, 4) x, y, z, w; a body is cleared (not drawn) at frames with NaN."""
        t = np.asarray(time_s, dtype=float)
        pos = self._frames(t, "segments_columns positions_m", positions_m, (len(names), 3))
        quat = self._frames(t, "segments_columns quaternions_xyzw", quaternions_xyzw, (len(names), 4))
        for b, name in enumerate(names):
            path = f"/lab/segments/{name}"
            ok = np.all(np.isfinite(pos[:, b]), axis=1) & np.all(np.isfinite(quat[:, b]), axis=1)
            if ok.any():
                self._rec.send_columns(path, indexes=self._capture(t[ok]), columns=[
                    *rr.Transform3D.columns(translation=pos[ok, b], quaternion=quat[ok, b]),
                    *rr.TransformAxes3D.columns(axis_length=np.full(int(ok.sum()), AXES_LENGTH_M))])
            self._clear_where(path, t, ok)

    def _clear_where(self, path: str, t: np.ndarray, ok: np.ndarray) -> None:
        """A ``Clear`` at the first frame of each run of frames without data."""
        starts = ~ok & np.concatenate([[True], ok[:-1]])
        if starts.any():
            self._rec.send_columns(path, indexes=self._capture(t[starts]),
                                   columns=rr.Clear.columns(is_recursive=np.zeros(int(starts.sum()), dtype=bool)))

    def _arrows(self, path: str, t: np.ndarray, origins: np.ndarray, vectors: np.ndarray,
                color: tuple[int, int, int]) -> None:
        """One arrow per frame (an empty batch, nothing drawn, where origin or vector is NaN)."""
        ok = np.all(np.isfinite(origins), axis=1) & np.all(np.isfinite(vectors), axis=1)
        self._rec.log(path, rr.Arrows3D.from_fields(colors=[color]), static=True)
        self._rec.send_columns(path, indexes=self._capture(t), columns=rr.Arrows3D.columns(
            origins=origins[ok], vectors=vectors[ok]).partition(ok.astype(np.int64)))

    def grf_columns(self, name: str, time_s: np.ndarray, force_n: np.ndarray, cop_m: np.ndarray) -> None:
        """A ground reaction force over a trial: ``/lab/grf/<name>`` the arrow (force (frames, 3)
        N, 1 mm per N, from the COP (frames, 3) m; no arrow where either is NaN) and
        ``/plates/fz_n/<name>`` its vertical component, N (a gap where NaN)."""
        t = np.asarray(time_s, dtype=float)
        f = self._frames(t, "grf_columns force_n", force_n, (3,))
        c = self._frames(t, "grf_columns cop_m", cop_m, (3,))
        self._arrows(f"/lab/grf/{name}", t, c, f * GRF_ARROW_M_PER_N, _ARROW)
        self.series_columns(f"/plates/fz_n/{name}", name.replace("_", " "), t, f[:, 2])

    def reaction_columns(self, joint: str, time_s: np.ndarray, force_n: np.ndarray, point_m: np.ndarray) -> None:
        """``/lab/reactions/<joint>`` over a trial: the joint's reaction force (frames, 3) N as an
        arrow (1 mm per N, :data:`REACTION_ARROW_M_PER_N`) from the joint centre (frames, 3) m;
        no arrow at frames with NaN."""
        t = np.asarray(time_s, dtype=float)
        f = self._frames(t, f"reaction_columns {joint} force_n", force_n, (3,))
        p = self._frames(t, f"reaction_columns {joint} point_m", point_m, (3,))
        self._arrows(f"/lab/reactions/{joint}", t, p, f * REACTION_ARROW_M_PER_N, _REACTION)

    def series_columns(self, path: str, name: str, time_s: np.ndarray, values: np.ndarray) -> None:
        """A scalar series over a trial on the ``capture`` timeline (``values`` (frames,), a gap
        in the line where NaN), named ``name`` and coloured by :func:`series_color`."""
        t = np.asarray(time_s, dtype=float)
        v = self._frames(t, f"series_columns {path}", values, ())
        self._send_series(path, name, self._capture(t), v)

    def cycle_columns(self, path: str, name: str, phase_pct: np.ndarray, values: np.ndarray) -> None:
        """One stride's scalar series on the ``gait_phase_pct`` timeline only (``phase_pct``
        (frames,) 0..100 % of the stride; ``values`` (frames,), a gap where NaN)."""
        pct = np.asarray(phase_pct, dtype=float)
        v = self._frames(pct, f"cycle_columns {path}", values, ())
        self._send_series(path, name, [rr.TimeColumn(GAIT_TIMELINE, duration=pct)], v)

    def _send_series(self, path: str, name: str, index: list[rr.TimeColumn], v: np.ndarray) -> None:
        self._style(path, name)
        ok = np.isfinite(v)
        self._rec.send_columns(path, indexes=index,
                               columns=rr.Scalars.columns(scalars=v[ok]).partition(ok.astype(np.int64)))

    def close(self) -> None:
        """Flush and close the sinks (the .rrd gets its footer). Idempotent. A spawned viewer
        keeps running."""
        if self.closed:
            return
        self.closed = True
        self._rec.flush()
        self._rec.disconnect()
