"""The autopilot's brain, free of sockets: estimate, reference, control law, failsafes.

:class:`Autopilot` implements the :class:`autopilot.gcs.vehicle.Vehicle` protocol
the ground-station services call, and :meth:`Autopilot.control_step` maps one
sensor frame (plus the DGPS fixes that arrived) to the actuator command.
The control law is the custom mode (NLPT, NLLS, PENDULUM, DSTABLE, HINF, or a
plug-in law following :class:`autopilot.control.law.ControlLaw`); what it
tracks is the flight activity: HOLD (the point where the hold began), MISSION
(:class:`autopilot.mission_follower.MissionFollower`), RTL (home at the RTL
altitude), REPOSITION (a commanded point) or TRAJECTORY (a scripted reference).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from autopilot.control.gains import GainSet, load_controllers
from autopilot.control.law import ControlLaw, build_law
from autopilot.control.reference import from_waypoints
from autopilot.estimation.state_estimate import StateEstimator
from autopilot.gcs.params import ParamRegistry
from autopilot.gcs.vehicle import Telemetry
from autopilot.mission_follower import MissionFollower
from dynamics.config import ParamError
from dynamics.equilibrium import hover_equilibrium
from dynamics.model import TiltrotorModel
from mavlink_contract import modes
from mavlink_contract.geodesy import Home, geodetic_to_enu
from mavlink_contract.mission import MissionItem
from mavlink_contract.modes import CustomMode, FlightActivity
from mavlink_contract.sim_link import SensorFrame

from .config import AutopilotConfig


class Autopilot:
    """One vehicle's autopilot state; every call returns quickly and never raises on bad input.

    Parameters
    ----------
    cfg : AutopilotConfig
    model : TiltrotorModel
        The nominal model the laws and the estimator use.
    home : Home
        What a real vehicle is told: the origin of its ENU frame.
    say : callable (severity, text), optional
        Where STATUSTEXT-worthy events go.
    force_noise : callable () -> 3-vector, optional
        Emulated noise on the estimator's known force (section 5.5), for research runs.
    estimator_params : LkfuiParams, optional
        Default ``params/estimator.yaml``.
    controllers : ControllerParams, optional
        The cascade gain sets (default ``params/controllers.yaml``); ``cfg.gains`` picks one.
    law : str, optional
        The law to start with instead of ``cfg.mode``: a built-in name or a plug-in
        (``package.module:Class`` or ``file.py:Class``), which is then listed as a mode
        after the built-in ones (:func:`mavlink_contract.modes.register_plugin_mode`).
    """

    def __init__(self, cfg: AutopilotConfig, model: TiltrotorModel, home: Home, say=None, force_noise=None, *,
                 estimator_params=None, controllers=None, law: str | None = None):
        self.cfg = cfg
        self.model = model
        self.home = home
        self.say = say or (lambda severity, text: None)
        self.dt = 1.0 / cfg.rate_hz
        self.gainset: GainSet = (controllers or load_controllers()).gains(cfg.gains)
        self._shared: dict = {}
        self._laws: dict[int, ControlLaw] = {}
        self._specs: dict[int, str] = {int(m): m.name.lower() for m in CustomMode}
        start = cfg.mode
        if law is not None and law.strip().lower() not in self._specs.values():
            plugin = build_law(law, model)
            number = int(modes.register_plugin_mode(plugin.name, f"plug-in law {law}").mode)
            self._specs[number], self._laws[number] = law, plugin
            start = modes.mode_name(number)
        elif law is not None:
            start = law
        self.u = hover_equilibrium(model).u.copy()
        self.x_hat = np.zeros(20)
        self.ref = None
        self.mode = self._mode_number(start)
        self._select_law(self.mode, initial=True)
        self.estimator = StateEstimator(cfg.estimator, model.params.beta, estimator_params)
        self.force_noise = force_noise
        self.armed = False                # until the first frame: armed if it shows the vehicle flying
        self._armed_known = False         # an arm/disarm command or the first frame settled it
        self._law_reset_due = False       # armed on the ground: the law starts afresh at the next step
        self.activity = FlightActivity.HOLD
        self.failsafe = ""
        self.mission: tuple[MissionItem, ...] = ()
        self.mission_current = 0
        self.follower: MissionFollower | None = None
        self._pending_activity: tuple | None = None
        self.t = 0.0
        self._traj = None                 # until the first frame: then hold where the vehicle starts
        self.last_fix_t: float | None = None
        self.gps_raw: dict | None = None
        self.events: list = []            # (kind, value) for the services: current, reached, complete
        self.speed = cfg.mission_speed_m_s
        self.jitter_ms = 0.0
        self.load_pct = 0.0
        self._desc_t0 = 0.0
        self.law_error = ""               # why the law failed at the last step ("" while it works)

    # ------------------------------------------------------------------ control law
    def _mode_number(self, name: str) -> int:
        info = modes.MODE_BY_NAME.get(str(name).upper())
        if info is None or int(info.mode) not in self._specs:
            known = ", ".join(modes.mode_name(n) for n in self._specs)
            raise ParamError("autopilot.mode", str(name), f"unknown mode (known: {known})")
        return int(info.mode)

    def law(self, mode: int | None = None) -> ControlLaw:
        """The law of a mode (default: the current one), built on first use."""
        mode = self.mode if mode is None else int(mode)
        law = self._laws.get(mode)
        if law is None:
            spec = self._specs[mode]
            law = self._laws[mode] = build_law(spec, self.model, gains=self.gainset, shared=self._shared,
                                               gain_files={"dstable": self.cfg.dstable_gains,
                                                           "hinf": self.cfg.hinf_gains})
        return law

    @property
    def law_name(self) -> str:
        return self.law().name

    def _select_law(self, mode: int, initial: bool = False) -> None:
        """Make ``mode``'s law the active one; it enters bumplessly from the command applied last."""
        law = self.law(mode)
        if initial:
            law.reset(self.x_hat, self.ref, None)
        elif self.ref is not None and mode != self.mode:
            law.reset(self.x_hat, self.ref, self.u)
        self.mode = int(mode)

    # ------------------------------------------------------------------ references
    def _hold_here(self, t: float) -> None:
        p = self.x_hat[:3].copy()
        self._traj = from_waypoints([p], yaw="fixed", psi0=float(self.x_hat[5]), start_time=t)

    def _fly_to(self, t: float, target: np.ndarray) -> None:
        start = self.ref.pos.copy() if self.ref is not None else self.x_hat[:3].copy()
        psi = self.ref.psi if self.ref is not None else float(self.x_hat[5])
        if np.linalg.norm(target - start) < 1e-3:
            self._traj = from_waypoints([start], yaw="fixed", psi0=psi, start_time=t)
        else:
            self._traj = from_waypoints([start, target], speed=self.speed, yaw="fixed", psi0=psi, start_time=t)

    def follow_trajectory(self, traj) -> None:
        """Track a scripted reference (``traj.evaluate(t)``) from the next frame on, e.g. a scenario's."""
        self._traj = traj
        self.activity = FlightActivity.TRAJECTORY

    def _apply_pending(self, t: float) -> None:
        if self._pending_activity is None:
            return
        kind, arg = self._pending_activity
        self._pending_activity = None
        if kind == "hold":
            self.activity = FlightActivity.HOLD
            self._hold_here(t)
        elif kind == "rtl":
            self.activity = FlightActivity.RTL
            self._fly_to(t, np.array([0.0, 0.0, self.cfg.rtl_altitude_m]))
        elif kind == "reposition":
            self.activity = FlightActivity.REPOSITION
            self._fly_to(t, arg)
        elif kind == "mission":
            first = arg
            self.follower = MissionFollower(self.mission, self.home, self.speed, self.cfg.acceptance_radius_m,
                                            self.cfg.turn_time_s, self.cfg.rtl_altitude_m)
            start = self.ref.pos.copy() if self.ref is not None else self.x_hat[:3].copy()
            psi = self.ref.psi if self.ref is not None else float(self.x_hat[5])
            self._handle_follower_events(self.follower.start(t, start, psi, first))
            self.activity = FlightActivity.MISSION

    def _handle_follower_events(self, ev) -> None:
        if ev.set_mode is not None and int(ev.set_mode) in self._specs:
            self._select_law(int(ev.set_mode))
            self.say(mavlink.MAV_SEVERITY_INFO, f"mission: mode {modes.mode_name(ev.set_mode)}")
        for seq in ev.reached:
            self.events.append(("reached", seq))
        if ev.current is not None:
            self.mission_current = ev.current
            self.events.append(("current", ev.current))
        if ev.rtl:
            self.activity = FlightActivity.RTL
            self.say(mavlink.MAV_SEVERITY_INFO, "mission: returned to launch")
            self.events.append(("complete", None))
        elif ev.complete:
            self.activity = FlightActivity.HOLD
            self.say(mavlink.MAV_SEVERITY_INFO, "mission complete: holding")
            self.events.append(("complete", None))

    def _reference(self, t: float):
        if self.activity == FlightActivity.MISSION and self.follower is not None:
            ref, ev = self.follower.update(t, self.x_hat[:3])
            self._handle_follower_events(ev)
            if self.activity != FlightActivity.MISSION:
                self._traj = self.follower.traj
            return ref
        return self._traj.evaluate(t)

    # ------------------------------------------------------------------ one period
    def control_step(self, frame: SensorFrame) -> np.ndarray:
        """Estimate, reference and control law for one sensor frame (with the fixes that arrived)."""
        t = frame.t
        self.t = t
        if frame.fixes:
            self.last_fix_t = t
        self.x_hat = self.estimator.update(frame, self.u[:2], force_noise=self.force_noise)
        if self._traj is None:          # the first frame: hold the surveyed spawn point if told, else the estimate
            start = frame.truth if frame.truth is not None else self.x_hat
            self._traj = from_waypoints([start[:3].copy()], yaw="fixed", psi0=float(start[5]), start_time=t)
            if not self._armed_known:   # flying (spawn in the air) or landed, from where the vehicle is
                self.armed = bool(start[2] > self.cfg.landed_height_m)
                self._armed_known = True
        self._gps_failsafe(t)
        self._apply_pending(t)
        ref = self._reference(t)
        if self.failsafe == "descend":
            ref = replace(ref, pos=ref.pos - np.array([0.0, 0.0, self.cfg.descend_rate_m_s * (t - self._desc_t0)]),
                          vel=np.array([0.0, 0.0, -self.cfg.descend_rate_m_s]))
        self.ref = ref
        if not self.armed:
            self.u = self._disarmed_command()
            return self.u
        if self._law_reset_due:
            self._law_reset_due = False
            self.law().reset(self.x_hat, ref, None)
        try:
            u = np.asarray(self.law().step(self.x_hat, ref, self.model, self.dt), dtype=float).reshape(4)
        except Exception as exc:          # a plug-in's bug too: hold the last command, say why
            self.law_error = f"{type(exc).__name__}: {exc}"
            self.say(mavlink.MAV_SEVERITY_CRITICAL, f"law {self.law_name} failed: {exc}"[:50])
            u = self.u
        if not np.all(np.isfinite(u)):
            u = self.u
        self.u = self.model.params.saturate(u)
        return self.u

    def _disarmed_command(self) -> np.ndarray:
        """Motors off; the tilt servos, powered as on a real vehicle, hold alpha = 0 (a PD on the measured angle)."""
        u = np.zeros(4)
        u[2:] = -self.cfg.servo_hold_kp * self.x_hat[6:8] - self.cfg.servo_hold_kd * self.x_hat[16:18]
        return self.model.params.saturate(u)

    def _gps_failsafe(self, t: float) -> None:
        if self.estimator.kind == "truth":
            return
        age = t - (self.last_fix_t if self.last_fix_t is not None else 0.0)
        if age > self.cfg.gps_descend_s and self.failsafe != "descend":
            self.failsafe = "descend"
            self._desc_t0 = t
            self.say(mavlink.MAV_SEVERITY_CRITICAL, f"GPS lost {age:.1f} s: descending")
        elif self.cfg.gps_hold_s < age <= self.cfg.gps_descend_s and self.failsafe == "":
            self.failsafe = "gps_hold"
            self.activity = FlightActivity.HOLD
            self._hold_here(t)
            self.say(mavlink.MAV_SEVERITY_WARNING, f"GPS lost {age:.1f} s: holding on the estimate")
        elif age <= self.cfg.gps_hold_s and self.failsafe in ("gps_hold", "descend"):
            self.failsafe = ""
            self.say(mavlink.MAV_SEVERITY_INFO, "GPS back")

    # ------------------------------------------------------------------ Vehicle protocol
    def get_mode(self) -> int:
        return int(self.mode)

    def set_mode(self, custom_mode: int):
        mode = int(custom_mode)
        if mode not in self._specs:
            return False
        if mode != self.mode:
            self._select_law(mode)
            self.say(mavlink.MAV_SEVERITY_INFO, f"mode {modes.mode_name(mode)}")
        return True

    def arm(self, force: bool):
        if not self.armed:
            self._law_reset_due = True    # motors were off: the law starts from its trim, not from zero thrust
        self.armed = True
        self._armed_known = True
        return True

    def disarm(self, force: bool):
        if not force:
            self.say(mavlink.MAV_SEVERITY_WARNING, "disarm refused in flight (use force)")
            return False
        self.armed = False
        self._armed_known = True
        self.activity = FlightActivity.IDLE
        return True

    def start_mission(self, first: int, last: int):
        if not self.mission:
            self.say(mavlink.MAV_SEVERITY_WARNING, "no mission loaded")
            return False
        if not self.armed:
            return False
        self._pending_activity = ("mission", first)
        return True

    def hold(self):
        self._pending_activity = ("hold", None)
        return True

    def return_to_launch(self):
        self._pending_activity = ("rtl", None)
        return True

    def reposition(self, lat_deg: float, lon_deg: float, alt_m: float, ground_speed_m_s: float):
        cur = self.x_hat[:3]
        e, n, u = geodetic_to_enu(lat_deg if math.isfinite(lat_deg) else self.home.lat_deg,
                                  lon_deg if math.isfinite(lon_deg) else self.home.lon_deg,
                                  alt_m if math.isfinite(alt_m) else self.home.alt_m + cur[2], self.home)
        target = np.array([float(e) if math.isfinite(lat_deg) else cur[0],
                           float(n) if math.isfinite(lon_deg) else cur[1],
                           float(u) if math.isfinite(alt_m) else cur[2]])
        if math.isfinite(ground_speed_m_s) and ground_speed_m_s > 0:
            self.speed = float(ground_speed_m_s)
        self._pending_activity = ("reposition", target)
        return True

    def set_mission(self, items: tuple[MissionItem, ...]) -> None:
        self.mission = tuple(items)
        self.mission_current = 0
        if self.activity == FlightActivity.MISSION:
            self._pending_activity = ("hold", None)
            self.say(mavlink.MAV_SEVERITY_WARNING, "mission replaced in flight: holding")

    def set_mission_current(self, seq: int):
        self.mission_current = int(seq)
        if self.activity == FlightActivity.MISSION:
            self._pending_activity = ("mission", int(seq))
        return True

    def telemetry(self) -> Telemetry:
        x, u = self.x_hat, self.u
        ref = self.ref
        sigma = float("nan")
        est = self.estimator.last
        if est is not None:
            sigma = float(np.sqrt(np.max(np.diag(est.covariance)[:3])))
        named = {"gamma1": float(x[8]), "gamma2": float(x[9]), "alphaR": float(x[6]), "alphaL": float(x[7]),
                 "fR": float(u[0]), "fL": float(u[1]), "tauR": float(u[2]), "tauL": float(u[3]),
                 "est_sigma": sigma, "jitter_ms": float(self.jitter_ms)}
        if ref is not None:
            named.update(ref_x=float(ref.pos[0]), ref_y=float(ref.pos[1]), ref_z=float(ref.pos[2]))
        f_max = self.model.params.thrust_max
        pwm = [int(1000 + 1000 * min(max(u[i] / f_max, 0.0), 1.0)) for i in (0, 1)] + \
              [int(1500 + 500 * min(max(u[i] / self.model.params.servo_torque_max, -1.0), 1.0)) for i in (2, 3)]
        return Telemetry(time_boot_s=self.t, armed=self.armed, activity=self.activity, airborne=True,
                         failsafe=bool(self.failsafe), home=self.home, p_enu=tuple(map(float, x[:3])),
                         v_enu=tuple(map(float, x[10:13])), euler=tuple(map(float, x[3:6])),
                         rates_flu=tuple(map(float, x[13:16])), airspeed_m_s=float(np.linalg.norm(x[10:13])),
                         throttle_pct=float(100 * (u[0] + u[1]) / (2 * f_max)), load_pct=self.load_pct,
                         gps_raw=self.gps_raw, servo_pwm_us=pwm, named_values=named)

    # ------------------------------------------------------------------ parameters
    def register_parameters(self, reg: ParamRegistry) -> None:
        """Every tunable as a named float parameter; setters act on the running loop."""
        def gain(path: tuple):
            return lambda v: self._set_gain(path, v)

        g = self.gainset
        inner = g.inner
        names = {"z": "Z", "phi": "PHI", "theta": "THT", "psi": "PSI", "alpha": "ALP"}
        for loop, short in names.items():
            pid = getattr(inner, loop)
            for k in ("kp", "ki", "kd"):
                if getattr(pid, k) != 0 or k != "ki":
                    reg.add(f"CAS_{short}_{k.upper()}", getattr(pid, k), -1e5, 0.0,
                            f"cascade {loop} {k} (e = x - x_ref, so <= 0)", gain(("inner", loop, k)))
        for mode, short in (("nlpt", "NLPT"), ("nlls", "NLLS")):
            o = g.outer(mode)
            for k in ("kp", "ki", "kd"):
                reg.add(f"{short}_XY_{k.upper()}", getattr(o.x, k), -1e3, 0.0, f"{mode} x/y {k}",
                        gain((mode, "xy", k)))
        reg.add("NLLS_LD_KP", g.outer("nlls").load.kp, 0.0, 1e3, "NLLS load-velocity kp (4.83)", gain(("nlls", "load", "kp")))
        reg.add("NLLS_LD_KI", g.outer("nlls").load.ki, 0.0, 1e3, "NLLS load-velocity ki (4.83)", gain(("nlls", "load", "ki")))
        p = self.estimator.params
        reg.add("EST_Q_POS", p.q_matrix[0, 0], 1e-8, 10.0, "LKFUI process noise, position (m^2)",
                lambda v: self._set_est("q", 0, v))
        reg.add("EST_Q_VEL", p.q_matrix[3, 3], 1e-8, 10.0, "LKFUI process noise, velocity ((m/s)^2)",
                lambda v: self._set_est("q", 3, v))
        reg.add("EST_R_POS", p.r_diag[0], 1e-6, 100.0, "LKFUI GPS position noise (m^2)",
                lambda v: self._set_est("r", 0, v))
        reg.add("EST_R_VEL", p.r_diag[3], 1e-8, 10.0, "LKFUI GPS velocity noise ((m/s)^2)",
                lambda v: self._set_est("r", 3, v))
        for name, attr, lo, hi, desc in (
                ("FS_GPS_HOLD_S", "gps_hold_s", 0.2, 10.0, "GPS lost: hold after (s)"),
                ("FS_GPS_DESC_S", "gps_descend_s", 0.5, 60.0, "GPS lost: descend after (s)"),
                ("FS_DESC_RATE", "descend_rate_m_s", 0.05, 3.0, "failsafe descent rate (m/s)"),
                ("FS_SITL_SILENT", "sitl_silent_s", 0.05, 5.0, "no sensor frame: stop after (s)"),
                ("MIS_SPEED", "mission_speed_m_s", 0.05, 5.0, "default mission speed (m/s)"),
                ("MIS_ACC_RAD", "acceptance_radius_m", 0.05, 20.0, "default acceptance radius (m)"),
                ("MIS_TURN_S", "turn_time_s", 0.1, 10.0, "yaw turn time at a corner (s)"),
                ("RTL_ALT", "rtl_altitude_m", 1.0, 100.0, "RTL altitude above home (m)")):
            reg.add(name, getattr(self.cfg, attr), lo, hi, desc, lambda v, a=attr: self._set_cfg(a, v))

    def _set_cfg(self, attr: str, v: float) -> None:
        self.cfg = replace(self.cfg, **{attr: float(v)})
        if attr == "mission_speed_m_s":
            self.speed = float(v)

    def _set_est(self, which: str, start: int, v: float) -> None:
        p = self.estimator.params
        key = "q_diag" if which == "q" else "r_diag"
        diag = list(np.diag(p.q_matrix)) if which == "q" else list(p.r_diag)
        if diag[start:start + 3] == [float(v)] * 3:
            return                                  # unchanged (the registration's call): keep the Q model
        diag[start:start + 3] = [float(v)] * 3
        new = p.with_overrides({key: diag, **({"q_model": "diag"} if which == "q" else {})})   # Q set by hand
        self.estimator.params = new
        f = self.estimator.filter
        if f is not None:
            f.params = new
            f._Q, f._R = new.q_matrix, np.diag(new.r_diag)

    def _set_gain(self, path: tuple, v: float) -> None:
        g = self.gainset
        if path[0] == "inner":
            _, loop, k = path
            inner = replace(g.inner, **{loop: replace(getattr(g.inner, loop), **{k: float(v)})})
            g = replace(g, inner=inner)
        else:
            mode, part, k = path
            o = g.modes[mode]
            if part == "xy":
                o = replace(o, x=replace(o.x, **{k: float(v)}), y=replace(o.y, **{k: float(v)}))
            else:
                o = replace(o, load=replace(o.load, **{k: float(v)}))
            g = replace(g, modes={**g.modes, mode: o})
        self.gainset = g
        if "cascade" in self._shared:
            self._shared["cascade"].gains = g
