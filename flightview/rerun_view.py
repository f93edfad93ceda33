"""A flight in Rerun: the vehicle, its rotors, the cable and the load in 3-D on a sim-time timeline.

:func:`log_flight` sends a whole :class:`~flightlog.log.FlightLog` (``tiltrotor
view``); :class:`RerunLogWriter` takes the rows one by one as they are flown,
with the ``write`` of :class:`flightlog.log.CsvLogWriter`, and sends them in
blocks of ``block_rows`` (``tiltrotor sim/sitl/launch --view``). Both send
every block through the same columns, so a live recording and a replay of its
log hold the same samples.

Entities (world ENU, z up; timelines ``sim_time`` and ``step``)
----------------------------------------------------------------
One sample per logged row (rows with a non-finite pose are skipped by the
3-D entities):

==============================  ==========================================================
``world/vehicle``               Transform3D: xi, R_IB (A.7); under it, static: ``body``
                                (box from d1, d2: :func:`flightview.scene.body_box`),
                                ``arms`` (d2 to d3), ``axes`` (FLU, red-green-blue)
``world/vehicle/rotor_R|L``     Transform3D d2 / d3, R_BC2 (2.53) / R_BC3 (2.54); static
                                ``disc``; ``thrust``: Arrows3D along the rotor axis, f x 0.04 m/N
``world/cable``                 LineStrips3D body origin to load, taut or slack
                                (:mod:`flightview.scene`)
``world/load``                  Points3D xi + R d4 (2.1)
``world/reference``             Points3D, the reference position
``world/estimate``              Points3D, the estimated position (a ghost; logs with est_pos)
``world/path/flown|reference|estimate``  one point per row; the default view shows them from
                                the start to the cursor: the paths so far
``plots/tracking_error/x|y|z``  position minus reference, m
``plots/load_swing/gamma_1|2``  deg
``plots/thrust/f_R|f_L``        N;  ``plots/tilt_torque/tau_aR|tau_aL`` N m
``plots/tilt/alpha_R|alpha_L``  deg
``plots/estimation_error/x|y|z``  estimate minus truth, m (logs with est_pos)
==============================  ==========================================================

Besides: ``world/dgps`` (Points3D at each DGPS fix, 10 Hz, when it became
available), ``events`` (TextLog: the flight's description, the law, mode and
mission item changes, status texts), static ``world/ground`` (z = 0 grid) and
``world/reference_path`` (replay only).
"""

from __future__ import annotations

import math

import numpy as np

from .scene import ROTOR_RADIUS_M, SLACK_RGB, TAUT_RGB, THRUST_SCALE_M_PER_N, Scene, body_box, build_scene

__all__ = ["TIMELINE", "STEP_TIMELINE", "row_entities", "open_recording", "log_static", "log_flight",
           "RerunLogWriter", "blueprint", "require_rerun", "INSTALL_HINT"]

TIMELINE = "sim_time"
STEP_TIMELINE = "step"
INSTALL_HINT = "pip install -e '.[view]'  (or: pip install 'rerun-sdk~=0.46.1')"

FLOWN_RGB = (80, 160, 255)
REF_RGB = (255, 210, 0)
EST_RGB = (255, 90, 200)
DGPS_RGB = (120, 255, 120)
AXIS_RGB = ((255, 60, 60), (60, 220, 60), (80, 120, 255))
XYZ_RGB = ((230, 70, 70), (70, 200, 70), (80, 130, 255))
PAIR_RGB = ((255, 120, 60), (60, 180, 255))


def require_rerun():
    """Import rerun, or raise ImportError saying how to install the ``[view]`` extra."""
    try:
        import rerun
    except ImportError:
        raise ImportError(f"the 3-D view needs rerun-sdk: {INSTALL_HINT}") from None
    return rerun


def row_entities(has_estimate: bool) -> list[str]:
    """Entity paths that get one sample per logged row (see the module table)."""
    out = ["world/vehicle", "world/vehicle/rotor_R", "world/vehicle/rotor_L", "world/vehicle/rotor_R/thrust",
           "world/vehicle/rotor_L/thrust", "world/cable", "world/load", "world/reference", "world/path/flown",
           "world/path/reference"]
    out += [f"plots/tracking_error/{a}" for a in "xyz"]
    out += ["plots/load_swing/gamma_1", "plots/load_swing/gamma_2", "plots/thrust/f_R", "plots/thrust/f_L",
            "plots/tilt_torque/tau_aR", "plots/tilt_torque/tau_aL", "plots/tilt/alpha_R", "plots/tilt/alpha_L"]
    if has_estimate:
        out += ["world/estimate", "world/path/estimate"] + [f"plots/estimation_error/{a}" for a in "xyz"]
    return out


# ---------------------------------------------------------------------------- recording

def open_recording(name: str, *, save: str | None = None, spawn: bool = False, web: bool = False,
                   has_estimate: bool = True):
    """A Rerun recording stream with its sinks and the default layout (:func:`blueprint`).

    Parameters
    ----------
    name : str
        Recording name shown in the viewer.
    save : str, optional
        Write the recording to this ``.rrd`` file (no window needed).
    spawn : bool
        Start the native viewer and stream to it.
    web : bool
        Serve the web viewer (gRPC + HTTP on free ports); the URL is printed.
    """
    rr = require_rerun()
    rec = rr.RecordingStream("tiltrotor")
    rec.send_recording_name(name)
    bp = blueprint(has_estimate)
    sinks = []
    if spawn:
        rec.spawn(connect=False)
        sinks.append(rr.GrpcSink())
    if save:
        sinks.append(rr.FileSink(save))
    if sinks:
        rec.set_sinks(*sinks, default_blueprint=bp)
    if web:
        uri = rec.serve_grpc(default_blueprint=bp)
        rr.serve_web_viewer(connect_to=uri, open_browser=False, web_port=0)
        print(f"web viewer: see the URL above; the data is served at {uri}")
    return rec


def blueprint(has_estimate: bool = True):
    """The default layout: the 3-D scene beside the time series and the event log."""
    require_rerun()
    import rerun.blueprint as rrb

    so_far = rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                  end=rrb.TimeRangeBoundary.cursor_relative())
    trails = ["/world/path/flown", "/world/path/reference", "/world/dgps"] + (
        ["/world/path/estimate"] if has_estimate else [])
    scene = rrb.Spatial3DView(origin="/world", name="flight", overrides={p: so_far for p in trails})
    plots = [rrb.TimeSeriesView(origin=f"/plots/{p}", name=title) for p, title in (
        ("tracking_error", "tracking error (m)"), ("load_swing", "load swing (deg)"), ("thrust", "thrust (N)"),
        ("tilt", "rotor tilt (deg)"), ("tilt_torque", "tilt torque (N m)"))]
    if has_estimate:
        plots.append(rrb.TimeSeriesView(origin="/plots/estimation_error", name="estimation error (m)"))
    return rrb.Blueprint(rrb.Horizontal(scene, rrb.Vertical(*plots, rrb.TextLogView(origin="/events", name="events")),
                                        column_shares=[3, 2]), collapse_panels=True)


def _circle(r: float, n: int = 24) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * math.pi, n + 1)
    return np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros_like(a)])


def log_static(rec, params, *, extent: tuple[float, float, float, float] = (-5.0, 5.0, -5.0, 5.0),
               has_estimate: bool = True) -> None:
    """What does not move: the frame convention, the ground grid, the vehicle's shape in B, the plot styles.

    ``extent`` is the ground grid's (x_min, x_max, y_min, y_max), m, on 1 m lines.
    """
    rr = require_rerun()
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    x0, x1, y0, y1 = (math.floor(extent[0]), math.ceil(extent[1]), math.floor(extent[2]), math.ceil(extent[3]))
    lines = [[[x, y0, 0.0], [x, y1, 0.0]] for x in range(x0, x1 + 1)]
    lines += [[[x0, y, 0.0], [x1, y, 0.0]] for y in range(y0, y1 + 1)]
    rec.log("world/ground", rr.LineStrips3D(lines, colors=(110, 110, 110), radii=0.004), static=True)
    centre, half = body_box(params)
    rec.log("world/vehicle/body", rr.Boxes3D(centers=[centre], half_sizes=[half], colors=(170, 170, 190),
                                             fill_mode="solid"), static=True)
    d1, d2, d3 = (np.asarray(d, float) for d in (params.d1, params.d2, params.d3))
    rec.log("world/vehicle/arms", rr.LineStrips3D([[d2, d1, d3]], colors=(90, 90, 90), radii=0.008), static=True)
    rec.log("world/vehicle/axes", rr.Arrows3D(vectors=0.3 * np.eye(3), colors=AXIS_RGB, radii=0.006), static=True)
    for side in ("R", "L"):
        rec.log(f"world/vehicle/rotor_{side}/disc", rr.LineStrips3D([_circle(ROTOR_RADIUS_M)], colors=(200, 200, 200),
                                                                     radii=0.004), static=True)
    series = {"tracking_error": (list("xyz"), XYZ_RGB), "estimation_error": (list("xyz"), XYZ_RGB),
              "load_swing": (["gamma_1", "gamma_2"], PAIR_RGB), "thrust": (["f_R", "f_L"], PAIR_RGB),
              "tilt_torque": (["tau_aR", "tau_aL"], PAIR_RGB), "tilt": (["alpha_R", "alpha_L"], PAIR_RGB)}
    for group, (names, colors) in series.items():
        if group == "estimation_error" and not has_estimate:
            continue
        for name, color in zip(names, colors):
            rec.log(f"plots/{group}/{name}", rr.SeriesLines(names=name, colors=color), static=True)


def _ground_extent(log) -> tuple[float, float, float, float]:
    p = np.vstack([log.x[:, :2], log.ref_pos[:, :2]])
    p = p[np.all(np.isfinite(p), axis=1)]
    if not len(p):
        return (-5.0, 5.0, -5.0, 5.0)
    lo, hi = p.min(axis=0) - 2.0, p.max(axis=0) + 2.0
    return (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))


def _points(rr, p: np.ndarray, color, radius: float):
    """Points3D columns of one point per row, no point where the row is not finite."""
    ok = np.all(np.isfinite(p), axis=1)
    return rr.Points3D.columns(positions=p[ok], colors=np.tile(color, (int(ok.sum()), 1)),
                               radii=np.full(int(ok.sum()), radius)).partition(ok.astype(int))


def send_rows(rec, log, scene: Scene, step0: int = 0) -> None:
    """Send the rows of ``log`` (with their ``scene``) as columns: one sample per row per entity."""
    rr = require_rerun()
    n = len(log.t)
    if not n:
        return
    times = [rr.TimeColumn(TIMELINE, duration=log.t), rr.TimeColumn(STEP_TIMELINE, sequence=np.arange(step0, step0 + n))]
    ok = scene.finite

    def send(path, columns, rows=None):
        idx = times if rows is None else [rr.TimeColumn(TIMELINE, duration=log.t[rows]),
                                          rr.TimeColumn(STEP_TIMELINE, sequence=np.arange(step0, step0 + n)[rows])]
        rec.send_columns(path, indexes=idx, columns=columns)

    if ok.any():
        send("world/vehicle", rr.Transform3D.columns(translation=scene.position[ok], mat3x3=scene.R[ok]), ok)
        m = int(ok.sum())
        f = np.nan_to_num(log.u[ok, :2])
        for j, (side, d) in enumerate((("R", scene.params.d2), ("L", scene.params.d3))):
            rot = np.einsum("nij,njk->nik", np.transpose(scene.R[ok], (0, 2, 1)), scene.rotor_R[ok, j])
            send(f"world/vehicle/rotor_{side}", rr.Transform3D.columns(
                translation=np.tile(np.asarray(d, float), (m, 1)), mat3x3=rot), ok)
            vec = np.zeros((m, 3))
            vec[:, 2] = f[:, j] * THRUST_SCALE_M_PER_N
            send(f"world/vehicle/rotor_{side}/thrust", rr.Arrows3D.columns(
                vectors=vec, colors=np.tile(PAIR_RGB[j], (m, 1)), radii=np.full(m, 0.01)), ok)
        rows = np.flatnonzero(ok)
        strips = [scene.cable(k) for k in rows]
        colors = np.array([SLACK_RGB if scene.slack[k] else TAUT_RGB for k in rows])
        send("world/cable", rr.LineStrips3D.columns(strips=strips, colors=colors, radii=np.full(m, 0.005)), ok)
        send("world/load", rr.Points3D.columns(positions=scene.load[ok], colors=np.tile((255, 255, 255), (m, 1)),
                                               radii=np.full(m, 0.04)), ok)
    send("world/reference", _points(rr, log.ref_pos, REF_RGB, 0.05))
    send("world/path/flown", _points(rr, log.x[:, :3], FLOWN_RGB, 0.012))
    send("world/path/reference", _points(rr, log.ref_pos, REF_RGB, 0.008))
    err = log.x[:, :3] - log.ref_pos
    for i, a in enumerate("xyz"):
        send(f"plots/tracking_error/{a}", rr.Scalars.columns(scalars=err[:, i]))
    deg = np.degrees(log.x[:, 6:10])
    for i, name in enumerate(("alpha_R", "alpha_L")):
        send(f"plots/tilt/{name}", rr.Scalars.columns(scalars=deg[:, i]))
    for i, name in enumerate(("gamma_1", "gamma_2")):
        send(f"plots/load_swing/{name}", rr.Scalars.columns(scalars=deg[:, 2 + i]))
    for i, name in enumerate(("f_R", "f_L")):
        send(f"plots/thrust/{name}", rr.Scalars.columns(scalars=log.u[:, i]))
    for i, name in enumerate(("tau_aR", "tau_aL")):
        send(f"plots/tilt_torque/{name}", rr.Scalars.columns(scalars=log.u[:, 2 + i]))
    if log.est_pos is not None:
        send("world/estimate", _points(rr, log.est_pos, EST_RGB + (120,), 0.06))
        send("world/path/estimate", _points(rr, log.est_pos, EST_RGB, 0.008))
        est_err = log.est_pos - log.x[:, :3]
        for i, a in enumerate("xyz"):
            send(f"plots/estimation_error/{a}", rr.Scalars.columns(scalars=est_err[:, i]))


def send_fixes(rec, fixes) -> None:
    """DGPS fixes as points on ``world/dgps`` at the time each became available (``(t, p_enu)`` pairs)."""
    rr = require_rerun()
    if not fixes:
        return
    t = np.array([f[0] for f in fixes], float)
    p = np.array([f[1] for f in fixes], float).reshape(-1, 3)
    rec.send_columns("world/dgps", indexes=[rr.TimeColumn(TIMELINE, duration=t)],
                     columns=rr.Points3D.columns(positions=p, colors=np.tile(DGPS_RGB, (len(t), 1)),
                                                 radii=np.full(len(t), 0.03)))


def send_events(rec, events) -> None:
    """``(t, text)`` pairs as TextLog entries on ``events``."""
    rr = require_rerun()
    for t, text in events:
        rec.set_time(TIMELINE, duration=float(t))
        rec.log("events", rr.TextLog(text, level="INFO"))


def describe(meta: dict) -> str:
    """One line of the flight's description from a log's ``meta``."""
    keys = ("source", "mission", "scenario", "controller", "estimator", "seed", "rate_hz", "status")
    return ", ".join(f"{k} {meta[k]}" for k in keys if meta.get(k) is not None) or "flight"


def log_flight(rec, log, params, *, fixes=(), events=()) -> dict:
    """Send a whole flight log: static scene, every row, the DGPS fixes and the events.

    Parameters
    ----------
    rec : rerun.RecordingStream
    log : flightlog.log.FlightLog
    params : dynamics.params.VehicleParams
        The vehicle drawn (its d1..d3, l, beta).
    fixes : sequence of (t, p_enu)
        DGPS fixes (:func:`flightview.sources.dgps_fixes`).
    events : sequence of (t, text)
        Text events; the log's description is always the first.

    Returns
    -------
    dict
        ``rows``, ``fixes``, ``events`` counts.
    """
    rr = require_rerun()
    has_est = log.est_pos is not None
    log_static(rec, params, extent=_ground_extent(log), has_estimate=has_est)
    ref = log.ref_pos[np.all(np.isfinite(log.ref_pos), axis=1)]
    if len(ref) > 1:
        rec.log("world/reference_path", rr.LineStrips3D([ref], colors=REF_RGB + (140,), radii=0.004), static=True)
    events = [(float(log.t[0]) if len(log.t) else 0.0, describe(log.meta))] + list(events)
    send_rows(rec, log, build_scene(log, params))
    send_fixes(rec, list(fixes))
    send_events(rec, events)
    rec.flush()
    return {"rows": len(log.t), "fixes": len(fixes), "events": len(events)}


# ---------------------------------------------------------------------------- live

class RerunLogWriter:
    """A flight-log writer that streams to Rerun as the flight is flown (``--view``).

    Takes the rows of :class:`flightlog.log.CsvLogWriter` (``write(t, x, u,
    ref_pos, ref_psi, dist, est_pos=None)``), buffers ``block_rows`` of them
    and sends them with :func:`send_rows`, so the viewer trails the flight by
    at most ``block_rows`` control periods (0.1 s at 100 Hz).

    Parameters
    ----------
    rec : rerun.RecordingStream
        From :func:`open_recording`; closed (flushed and disconnected) by :meth:`close`.
    params : VehicleParams
        The vehicle drawn (the true one of the plant).
    meta : dict
        The flight's description (first event).
    gps : sitl.gps.DgpsEmulator-like, optional
        ``params`` and ``seed`` of the vehicle's receiver: the fixes are re-drawn
        row by row from the true state, identical to the receiver's
        (:class:`flightview.sources.DgpsRedraw`); the last row, written after
        the last frame, adds none (as in :func:`flightview.sources.dgps_fixes`).
    status : callable, optional
        Returns a text (law, mode, mission item); each change becomes an event.
    tee : writer, optional
        Also passes every row on to this writer (e.g. the CSV log).
    """

    def __init__(self, rec, params, meta: dict | None = None, *, gps=None, status=None, tee=None,
                 block_rows: int = 25, extent=(-5.0, 5.0, -5.0, 5.0)):
        from .sources import DgpsRedraw

        self.rec = rec
        self.params = params
        self.tee = tee
        self.block_rows = int(block_rows)
        self.status = status
        self._last_status = None
        self._rows: list[tuple] = []
        self._step = 0
        self._closed = False
        self._gps = DgpsRedraw(gps.params, gps.seed) if gps is not None else None
        self._fixes: list = []
        self._gps_row = None
        self.rows_sent = 0
        log_static(rec, params, extent=extent, has_estimate=True)
        send_events(rec, [(0.0, describe(meta or {}))])

    def write(self, t, x, u, ref_pos, ref_psi, d, est_pos=None, est_dist=None, tether=None) -> None:
        """One row (as :meth:`flightlog.log.CsvLogWriter.write`)."""
        if self.tee is not None:
            self.tee.write(t, x, u, ref_pos, ref_psi, d, est_pos=est_pos, tether=tether)
        x = np.array(x, float)
        self._rows.append((float(t), x, np.array(u, float), np.array(ref_pos, float), float(ref_psi),
                           np.array(d, float), np.full(3, np.nan) if est_pos is None else np.array(est_pos, float),
                           None if tether is None else np.array(tether, float)))
        if self._gps is not None:             # a row's fixes once the next row shows it was not the last
            if self._gps_row is not None:
                self._fixes += self._gps.sample(*self._gps_row)
            self._gps_row = (float(t), x[:3], x[10:13])
        if self.status is not None:
            text = self.status()
            if text != self._last_status:
                send_events(self.rec, [(t, text)])
                self._last_status = text
        if len(self._rows) >= self.block_rows:
            self.flush()

    def flush(self) -> None:
        """Send the buffered rows and fixes."""
        from flightlog.log import FlightLog

        if self._rows:
            c = list(zip(*self._rows))
            block = FlightLog(t=np.array(c[0]), x=np.array(c[1]), u=np.array(c[2]), ref_pos=np.array(c[3]),
                              ref_psi=np.array(c[4]), dist=np.array(c[5]), est_pos=np.array(c[6]),
                              tether=np.array(c[7]) if c[7][0] is not None else None)
            send_rows(self.rec, block, build_scene(block, self.params), step0=self._step)
            self._step += len(self._rows)
            self.rows_sent += len(self._rows)
            self._rows.clear()
        if self._fixes:
            send_fixes(self.rec, self._fixes)
            self._fixes = []

    def event(self, t: float, text: str) -> None:
        """A text event (e.g. the SITL's crash report)."""
        send_events(self.rec, [(t, text)])

    def close(self) -> None:
        """Send what is buffered, flush the recording and close the tee (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self.flush()
        self.rec.flush()
        self.rec.disconnect()
        if self.tee is not None:
            self.tee.close()
