"""The autopilot's brain, free of sockets: estimate, reference, control law, failsafes.

:class:`Autopilot` implements the :class:`autopilot.gcs.vehicle.Vehicle` protocol
the ground-station services call, and :meth:`Autopilot.control_step` maps one
sensor frame (plus the DGPS fixes that arrived) to the actuator command.
The control law is the custom mode (NLPT, NLLS, PENDULUM, DSTABLE, HINF); what it
tracks is the flight activity: HOLD (the point where the hold began), MISSION
(:class:`autopilot.mission_follower.MissionFollower`), RTL (home at the RTL
altitude) or REPOSITION (a commanded point).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from autopilot.control.cascade import MODES as CASCADE_MODES
from autopilot.control.cascade import CascadeController
from autopilot.control.gains import GainSet, load_controllers
from autopilot.control.linear import LINEAR_MODES, LinearController
from autopilot.control.reference import from_waypoints
from autopilot.estimation.state_estimate import Fix, StateEstimator
from autopilot.gcs.params import ParamRegistry
from autopilot.gcs.vehicle import Telemetry
from autopilot.mission_follower import MissionFollower
from dynamics.model import TiltrotorModel
from mavlink_contract.geodesy import Home, geodetic_to_enu
from mavlink_contract.mission import MissionItem
from mavlink_contract.modes import CustomMode, FlightActivity

from .config import AutopilotConfig

LAW = {CustomMode.NLPT: "nlpt", CustomMode.NLLS: "nlls", CustomMode.PENDULUM: "pendulum",
       CustomMode.DSTABLE: "dstable", CustomMode.HINF: "hinf"}


class Autopilot:
    """One vehicle's autopilot state; every call returns quickly and never raises on bad input."""

    def __init__(self, cfg: AutopilotConfig, model: TiltrotorModel, home: Home, say=None):
        self.cfg = cfg
        self.model = model
        self.home = home
        self.say = say or (lambda severity, text: None)
        self.dt = 1.0 / cfg.rate_hz
        self.gainset: GainSet = load_controllers().gains(cfg.gains)
        start_law = LAW[CustomMode[cfg.mode]]
        self.cascade = CascadeController(model, self.gainset, start_law if start_law in CASCADE_MODES else "nlls")
        self.linear: dict[str, LinearController] = {}
        self.mode = CustomMode[cfg.mode]
        self._select_law(self.mode, initial=True)
        self.estimator = StateEstimator(cfg.estimator, model.params.beta)
        self.estimator.initialise(0.0, [0.0, 0.0, cfg.spawn_altitude_m], [0.0, 0.0, 0.0])
        self.armed = True                 # the vehicle spawns airborne, motors running
        self.activity = FlightActivity.HOLD
        self.failsafe = ""
        self.mission: tuple[MissionItem, ...] = ()
        self.mission_current = 0
        self.follower: MissionFollower | None = None
        self._pending_activity: tuple | None = None
        self.t = 0.0
        self.x_hat = np.zeros(20)
        self.x_hat[2] = cfg.spawn_altitude_m
        self.u = np.concatenate([self.cascade.state.thrust, [0.0, 0.0]])
        self.ref = None
        self._traj = from_waypoints([[0.0, 0.0, cfg.spawn_altitude_m]], yaw="fixed", psi0=0.0)
        self.last_fix_t: float | None = None
        self.gps_raw: dict | None = None
        self.events: list = []            # (kind, value) for the services: current, reached, complete
        self.speed = cfg.mission_speed_m_s
        self.jitter_ms = 0.0
        self.load_pct = 0.0
        self.pending_fixes: list[Fix] = []
        self._desc_t0 = 0.0

    # ------------------------------------------------------------------ control law
    def _controller(self):
        law = LAW[self.mode]
        return self.cascade if law in CASCADE_MODES else self.linear[law]

    def _select_law(self, mode: CustomMode, initial: bool = False) -> None:
        law = LAW[mode]
        if law in LINEAR_MODES and law not in self.linear:
            path = self.cfg.dstable_gains if law == "dstable" else self.cfg.hinf_gains
            self.linear[law] = LinearController(self.model, law, path)
        if law in LINEAR_MODES and not initial and self.ref is not None:
            self.linear[law].bumpless_from(self.u, self.x_hat, self.ref)
        if law in CASCADE_MODES and not initial and LAW[self.mode] in LINEAR_MODES:
            self.cascade.state = replace(self.cascade.state, thrust=np.array(self.u[:2], float))
        self.mode = mode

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
        if ev.set_mode is not None and ev.set_mode in CustomMode._value2member_map_:
            self._select_law(CustomMode(ev.set_mode))
            self.say(mavlink.MAV_SEVERITY_INFO, f"mission: mode {CustomMode(ev.set_mode).name}")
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
    def add_fix(self, fix: Fix, raw_fields: dict | None) -> None:
        """A DGPS fix arrived (used at the next control step); ``raw_fields`` feed GPS_RAW_INT telemetry."""
        self.pending_fixes.append(fix)
        if raw_fields is not None:
            self.gps_raw = raw_fields

    def control_step(self, frame) -> np.ndarray:
        """Estimate, reference and control law for sensor frame ``frame`` (a SensorFrame)."""
        t = frame.t
        self.t = t
        fixes, self.pending_fixes = self.pending_fixes, []
        if fixes:
            self.last_fix_t = t
        self.x_hat = self.estimator.update(t, frame.eta, frame.omega_body, frame.alpha, frame.alpha_dot,
                                           frame.gamma, frame.gamma_dot, fixes, self.u[:2], truth=frame.truth)
        self._gps_failsafe(t)
        self._apply_pending(t)
        ref = self._reference(t)
        if self.failsafe == "descend":
            ref = replace(ref, pos=ref.pos - np.array([0.0, 0.0, self.cfg.descend_rate_m_s * (t - self._desc_t0)]),
                          vel=np.array([0.0, 0.0, -self.cfg.descend_rate_m_s]))
        self.ref = ref
        if not self.armed:
            self.u = np.zeros(4)
            return self.u
        try:
            ctl = self._controller()
            # the cascade flies the law it is told (its state's mode only remembers the last one)
            u = ctl.step(self.x_hat, ref, self.dt, LAW[self.mode]) if ctl is self.cascade else \
                ctl.step(self.x_hat, ref, self.dt)
        except (np.linalg.LinAlgError, ValueError, ZeroDivisionError) as exc:
            self.say(mavlink.MAV_SEVERITY_CRITICAL, f"control law failed: {exc}"[:50])
            u = self.u
        if not np.all(np.isfinite(u)):
            u = self.u
        self.u = np.asarray(u, float)
        return self.u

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
        mode = CustomMode(int(custom_mode))
        if mode != self.mode:
            self._select_law(mode)
            self.say(mavlink.MAV_SEVERITY_INFO, f"mode {mode.name}")
        return True

    def arm(self, force: bool):
        self.armed = True
        return True

    def disarm(self, force: bool):
        if not force:
            self.say(mavlink.MAV_SEVERITY_WARNING, "disarm refused in flight (use force)")
            return False
        self.armed = False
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
        pwm = [int(1000 + 1000 * min(max(u[i] / 17.0, 0.0), 1.0)) for i in (0, 1)] + \
              [int(1500 + 500 * min(max(u[i], -1.0), 1.0)) for i in (2, 3)]
        return Telemetry(time_boot_s=self.t, armed=self.armed, activity=self.activity, airborne=True,
                         failsafe=bool(self.failsafe), home=self.home, p_enu=tuple(map(float, x[:3])),
                         v_enu=tuple(map(float, x[10:13])), euler=tuple(map(float, x[3:6])),
                         rates_flu=tuple(map(float, x[13:16])), airspeed_m_s=float(np.linalg.norm(x[10:13])),
                         throttle_pct=float(100 * (u[0] + u[1]) / 34.0), load_pct=self.load_pct,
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
        reg.add("EST_Q_POS", p.q_diag[0], 1e-8, 10.0, "LKFUI process noise, position (m^2)",
                lambda v: self._set_est("q", 0, v))
        reg.add("EST_Q_VEL", p.q_diag[3], 1e-8, 10.0, "LKFUI process noise, velocity ((m/s)^2)",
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
        diag = list(getattr(p, key))
        diag[start:start + 3] = [float(v)] * 3
        new = p.with_overrides({key: diag})
        self.estimator.params = new
        f = self.estimator.filter
        if f is not None:
            f.params = new
            f._Q, f._R = np.diag(new.q_diag), np.diag(new.r_diag)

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
        self.cascade.gains = g
