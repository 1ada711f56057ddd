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

* a stream of messages (the recorder node, ``legfoot replay`` and ``live``): :meth:`RerunLog.markers`,
  :meth:`~RerunLog.segments`, :meth:`~RerunLog.plate`, :meth:`~RerunLog.joint_state` take one
  message's arrays and keep its rows; :meth:`~RerunLog.send` sends what is kept as columns, one
  ``rr.send_columns`` per entity (the recorder calls it every ``rerun_period_ms`` and
  :meth:`~RerunLog.close` at the end), where an ``rr.log`` per message and entity cost about
  30-70 µs each. The rows are those ``rr.log`` would write (the same components, values and
  order), on the ``capture`` timeline as a timestamp (the message's header stamp) and on
  ``log_time`` (the wall time the row was kept, the timeline ``rr.log`` adds);
* whole trials already in arrays (``legfoot process``, ``outputs.process_rerun``): the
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
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import import_module
from pathlib import Path
from typing import Any

import numpy as np

from legfoot_ros.core.conventions import DOF_NAMES


class _Lazy:
    """A module imported on its first attribute (rerun's import costs about 0.45 s: the recorder
    node opens its stream after it is up, ``RerunLog(open_now=False)``)."""

    def __init__(self, name: str) -> None:
        self._name = name
        self._module: object | None = None

    def __getattr__(self, attr: str) -> object:
        if self._module is None:
            self._module = import_module(self._name)
        return getattr(self._module, attr)


rr: Any = _Lazy("rerun")
rrb: Any = _Lazy("rerun.blueprint")


def import_rerun() -> None:
    """Import rerun now (``legfoot process``'s rerun file writer does, at its start, on the other
    core while the trial is processed: else the import falls after the trial, 0.45 s of the run)."""
    rr.RecordingStream
    rrb.Blueprint

__all__ = ["RerunLog", "RerunLogError", "GRF_ARROW_M_PER_N", "REACTION_ARROW_M_PER_N", "TIMELINE", "GAIT_TIMELINE",
           "LOG_TIME_TIMELINE", "MARKER_RADIUS_M", "blueprint", "series_color"]

GRF_ARROW_M_PER_N = 1e-3
"""Length of the GRF arrow per newton (m/N)."""
REACTION_ARROW_M_PER_N = GRF_ARROW_M_PER_N
"""Length of a joint reaction-force arrow per newton (m/N): the GRF's scale, so the arrows compare."""
AXES_LENGTH_M = 0.06
MARKER_RADIUS_M = 0.007
TIMELINE = "capture"
LOG_TIME_TIMELINE = "log_time"
"""The wall-clock timeline ``rr.log`` adds to every row (a timestamp); the streamed rows carry it too."""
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


def _marker_color(name: str) -> tuple[int, int, int]:
    return _RIGHT if name.startswith("right/") else _LEFT if name.startswith("left/") else _OTHER


@dataclass
class _Rows:
    """The rows kept for one entity (or one component set of it) until :meth:`RerunLog.send`:
    per row its capture stamp and log time (ns) and the values of its components."""

    stamps: list[int] = field(default_factory=list)
    logged: list[int] = field(default_factory=list)
    values: list[tuple] = field(default_factory=list)

    def add(self, stamp_ns: int, logged_ns: int, *values: object) -> None:
        self.stamps.append(stamp_ns)
        self.logged.append(logged_ns)
        self.values.append(values)

    def times(self) -> list[rr.TimeColumn]:
        return [rr.TimeColumn(TIMELINE, timestamp=np.array(self.stamps, dtype="datetime64[ns]")),
                rr.TimeColumn(LOG_TIME_TIMELINE, timestamp=np.array(self.logged, dtype="datetime64[ns]"))]


@dataclass
class _Kept:
    """The rows kept until :meth:`RerunLog.send`, per entity path, in the order they came."""

    points: dict[str, _Rows] = field(default_factory=dict)    # /lab/markers: (labels, positions (M, 3))
    poses: dict[str, _Rows] = field(default_factory=dict)     # /lab/segments/<body>: (translation, quaternion)
    arrows: dict[str, _Rows] = field(default_factory=dict)    # /lab/grf/forceplate<n>: (origin, vector, label)
    clears: dict[str, _Rows] = field(default_factory=dict)    # /lab/grf/forceplate<n>: ()
    scalars: dict[str, _Rows] = field(default_factory=dict)   # a series: (value,)


class RerunLog:
    """One rerun recording; ``path`` (``.rrd``) and/or ``spawn_viewer``. Use :meth:`close`.
    ``powers``: the blueprint has the joint-power plot; ``recording_name``: the name the
    viewer lists the recording by."""

    def __init__(self, path: str | os.PathLike | None = None, *, spawn_viewer: bool = False, port: int = 9876,
                 application_id: str = "legfoot_ros", recording_id: str | None = None,
                 powers: bool = False, recording_name: str | None = None, open_now: bool = True) -> None:
        if path is None and not spawn_viewer:
            raise ValueError("RerunLog: give a .rrd path, spawn_viewer=True, or both")
        self.path = None if path is None else Path(path)
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        self.viewer: subprocess.Popen | None = None
        self._stream_args = (application_id, recording_id, powers, recording_name, spawn_viewer, int(port))
        self._rec: Any = None
        self._opening: threading.Thread | None = None
        self._open_error: BaseException | None = None
        self._series: set[str] = set()
        self._loaded: dict[int, bool] = {}
        self._kept = _Kept()
        self._names: dict[str, str] = {}
        self.pending = 0
        """Rows kept and not yet sent (:meth:`send`)."""
        self.closed = False
        if open_now:
            self._open()

    def open_in_background(self) -> None:
        """Import rerun and open the stream in a thread of its own (``open_now=False``): rows are
        kept meanwhile and :meth:`send` sends nothing until it is open; :meth:`close` waits for it,
        and a failure to open is raised by :meth:`send` and :meth:`close`."""
        def opening() -> None:
            try:
                self._open()
            except BaseException as exc:  # noqa: BLE001 - raised again by send() and close()
                self._open_error = exc
        self._opening = threading.Thread(target=opening, name="legfoot-rerun-open", daemon=True)
        self._opening.start()

    def _open(self) -> None:
        application_id, recording_id, powers, recording_name, spawn_viewer, port = self._stream_args
        rec = rr.RecordingStream(application_id, recording_id=recording_id)
        bp = blueprint(powers=powers)
        sinks = []
        if self.path is not None:
            sinks.append(rr.FileSink(str(self.path)))
        if spawn_viewer:
            self.viewer = subprocess.Popen([_rerun_executable(), "--bind", "127.0.0.1", "--port", str(port),
                                            "--expect-data-soon"], stdin=subprocess.DEVNULL,
                                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{port}/proxy"))
        rec.set_sinks(*sinks, default_blueprint=bp)
        if recording_name:
            rec.send_recording_name(recording_name)
        rec.log("/lab", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._rec = rec  # last: send() sends once the stream is whole

    def opened(self) -> bool:
        """The stream's opening is over (open, or failed: :meth:`send` and :meth:`close` say why)."""
        return self._rec is not None or self._open_error is not None

    def _is_open(self, wait: bool = False) -> bool:
        """The stream is open (``wait``: wait for the thread opening it); a failure to open raises."""
        if self._opening is not None and wait:
            self._opening.join()
        if self._open_error is not None:
            raise RerunLogError(f"the rerun recording could not be opened: {type(self._open_error).__name__}: "
                                f"{self._open_error}") from self._open_error
        return self._rec is not None

    # -- helpers
    def _style(self, path: str, name: str) -> None:
        """The series' name and colour (:func:`series_color`), once per entity (static)."""
        if path not in self._series:
            self._rec.log(path, rr.SeriesLines(names=name, colors=[series_color(name)]), static=True)
            self._series.add(path)

    def _keep(self, rows: dict[str, _Rows], path: str, stamp_ns: int, logged_ns: int, *values: object) -> None:
        entity = rows.get(path)
        if entity is None:
            entity = rows[path] = _Rows()
        entity.add(stamp_ns, logged_ns, *values)
        self.pending += 1

    def _scalar(self, path: str, name: str, stamp_ns: int, logged_ns: int, value: float) -> None:
        self._names.setdefault(path, name)
        self._keep(self._kept.scalars, path, stamp_ns, logged_ns, float(value))

    # -- a stream of messages: rows kept, sent as columns by send()
    def markers(self, stamp_ns: int, labels: Sequence[str], positions_m: np.ndarray) -> None:
        """A marker cloud: ``positions_m`` (M, 3) m, one row per label; NaN rows are not drawn."""
        pos = np.array(positions_m, dtype=float)
        self._keep(self._kept.points, "/lab/markers", int(stamp_ns), time.time_ns(), labels, pos)

    def segments(self, stamp_ns: int, positions_m: np.ndarray, quaternions_xyzw: np.ndarray,
                 names: Sequence[str]) -> None:
        """Body poses: origins (B, 3) m and unit quaternions (B, 4) x, y, z, w, lab frame; a body
        with NaN is left out of this frame (its last pose stays drawn)."""
        now, stamp = time.time_ns(), int(stamp_ns)
        pos, quat = np.asarray(positions_m, dtype=float), np.asarray(quaternions_xyzw, dtype=float)
        ok = np.isfinite(pos).all(axis=1) & np.isfinite(quat).all(axis=1)
        for name, p, q, good in zip(names, pos, quat, ok.tolist()):
            if good:
                self._keep(self._kept.poses, f"/lab/segments/{name}", stamp, now, p.copy(), q.copy())

    def plate(self, stamp_ns: int, n: int, force_n: np.ndarray, cop_m: np.ndarray) -> None:
        """Plate ``n``'s ground reaction force (N) at its COP (m): the vertical force's series and
        the arrow; the arrow is cleared when the COP (or the force) is NaN."""
        now, stamp = time.time_ns(), int(stamp_ns)
        f = np.array(force_n, dtype=float)
        c = np.array(cop_m, dtype=float)
        force_ok = bool(np.isfinite(f).all())
        if force_ok:
            self._scalar(f"/plates/fz_n/forceplate{n}", f"plate {n}", stamp, now, f[2])
        path = f"/lab/grf/forceplate{n}"
        if force_ok and np.isfinite(c).all():
            self._keep(self._kept.arrows, path, stamp, now, c, f * GRF_ARROW_M_PER_N, f"{np.linalg.norm(f):.0f} N")
            self._loaded[n] = True
        elif self._loaded.get(n, True):
            self._keep(self._kept.clears, path, stamp, now)
            self._loaded[n] = False

    def joint_state(self, stamp_ns: int, names: Sequence[str], position_rad: np.ndarray,
                    moment_nm: np.ndarray | None) -> None:
        """Joint angles (rad, plotted in deg) and moments (N·m, Winter's sign as results.csv) by DOF name."""
        now, stamp = time.time_ns(), int(stamp_ns)
        for name, a in zip(names, np.degrees(np.asarray(position_rad, dtype=float)).tolist()):
            if np.isfinite(a):
                self._scalar(f"/joints/angle_deg/{name}", name, stamp, now, a)
        if moment_nm is not None:
            for name, m in zip(names, np.asarray(moment_nm, dtype=float).tolist()):
                if np.isfinite(m):
                    self._scalar(f"/joints/moment_nm/{name}", name, stamp, now, m)

    def send(self, wait: bool = False) -> int:
        """Send the rows kept since the last call, one ``rr.send_columns`` per entity (and
        component set); returns how many rows were sent (none while the stream opens in the
        background, unless ``wait``: then once it is open)."""
        sent = self.pending
        if not sent or not self._is_open(wait):
            return 0
        kept, self._kept = self._kept, _Kept()
        self.pending = 0
        for path, rows in kept.points.items():
            self._send_points(path, rows)
        for path, rows in kept.poses.items():
            p, q = (np.array(v) for v in zip(*rows.values))
            self._rec.send_columns(path, indexes=rows.times(), columns=[
                *rr.Transform3D.columns(translation=p, quaternion=q),
                *rr.TransformAxes3D.columns(axis_length=np.full(len(p), AXES_LENGTH_M))])
        for path, rows in kept.arrows.items():
            origins, vectors, labels = zip(*rows.values)
            k = len(labels)
            self._rec.send_columns(path, indexes=rows.times(), columns=rr.Arrows3D.columns(
                origins=np.array(origins), vectors=np.array(vectors),
                colors=np.tile(np.array(_ARROW, np.uint8), (k, 1)), labels=list(labels),
                show_labels=np.zeros(k, dtype=bool)))
        for path, rows in kept.clears.items():
            self._rec.send_columns(path, indexes=rows.times(),
                                   columns=rr.Clear.columns(is_recursive=np.zeros(len(rows.stamps), dtype=bool)))
        for path, rows in kept.scalars.items():
            self._style(path, self._names[path])
            self._rec.send_columns(path, indexes=rows.times(),
                                   columns=rr.Scalars.columns(scalars=np.array([v for (v,) in rows.values])))
        return sent

    def _send_points(self, path: str, rows: _Rows) -> None:
        """Marker clouds: the visible points of each row with their labels and colours, radius
        and hidden labels once per row (as one ``Points3D`` per frame); rows of one label set
        (and point count) at a time."""
        start = 0
        n = len(rows.values)
        while start < n:
            labels, first = rows.values[start]
            end = start + 1
            while end < n and rows.values[end][1].shape == first.shape and (rows.values[end][0] is labels
                                                                          or rows.values[end][0] == labels):
                end += 1
            pos = np.stack([v[1] for v in rows.values[start:end]])
            ok = np.all(np.isfinite(pos), axis=2)
            m = pos.shape[1]
            names = np.array([labels[i] if i < len(labels) else f"p{i}" for i in range(m)], dtype=object)
            colors = np.array([_marker_color(x) for x in names], dtype=np.uint8).reshape(-1, 3)
            cols = np.nonzero(ok)[1]
            times = _Rows(rows.stamps[start:end], rows.logged[start:end])
            k = end - start
            self._rec.send_columns(path, indexes=times.times(), columns=[
                *rr.Points3D.columns(positions=pos[ok], labels=names[cols].tolist(),
                                     colors=colors[cols]).partition(ok.sum(axis=1)),
                *rr.Points3D.columns(radii=np.full(k, MARKER_RADIUS_M), show_labels=np.zeros(k, dtype=bool))])
            start = end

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
        colors = np.array([_marker_color(n) for n in labels], dtype=np.uint8).reshape(-1, 3)
        self._rec.log("/lab/markers", rr.Points3D.from_fields(radii=MARKER_RADIUS_M, show_labels=False), static=True)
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
        """Send the rows still kept (:meth:`send`), flush and close the sinks (the .rrd gets its
        footer). Idempotent. A spawned viewer keeps running."""
        if self.closed:
            return
        self._is_open(wait=True)
        self.send()
        self.closed = True
        self._rec.flush()
        self._rec.disconnect()
