"""The autopilot's brain, free of sockets: estimate, flight mode, reference, control law, failsafes.

:class:`Autopilot` implements the :class:`autopilot.gcs.vehicle.Vehicle` protocol
the ground-station services call, and :meth:`Autopilot.control_step` maps one
sensor frame (plus the DGPS fixes that arrived) to the actuator command.

Two independent choices (:mod:`mavlink_contract.modes`):

* the **flight mode** says what the vehicle does: STANDBY on the ground, TAKEOFF,
  HOLD (also DO_REPOSITION and a paused mission), MISSION
  (:class:`autopilot.mission_follower.MissionFollower`), RTL, LAND, or OFFBOARD (a
  scripted reference); the behaviours are the phases of :mod:`autopilot.flight_phases`;
* the **control law** (parameter ``CTL_LAW``) says how: NLPT, NLLS, PENDULUM,
  DSTABLE, HINF, NLSD or a plug-in following :class:`autopilot.control.law.ControlLaw`.
  It survives mode changes and switches bumplessly.

The cycle: landed and disarmed (STANDBY) -> armed once the pre-arm checks pass ->
TAKEOFF (or MISSION, which takes off first) -> ... -> LAND or RTL -> touchdown
(the land detector, from the estimate and the command) -> disarmed after
``disarm_land_s`` -> STANDBY. Losing the DGPS holds, then lands; losing the ground
station (``gcs_loss_s`` > 0) returns.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from autopilot.control.gains import GainSet, load_controllers
from autopilot.control.law import ControlLaw, build_law
from autopilot.estimation.state_estimate import StateEstimator
from autopilot.gcs.params import ParamRegistry
from autopilot.gcs.vehicle import Telemetry
from autopilot.mission_follower import MissionFollower, item_position_enu
from dynamics.compiled import saturate_finite_into
from dynamics.config import ParamError
from dynamics.equilibrium import hover_equilibrium
from dynamics.jit import entry_on_first_call
from dynamics.model import TiltrotorModel
from mavlink_contract import modes
from mavlink_contract.geodesy import Home, geodetic_to_enu
from mavlink_contract.mission import MissionItem
from mavlink_contract.modes import FlightMode, Law, LandedState
from mavlink_contract.sim_link import SensorFrame

from . import flight_phases as phases
from .config import AutopilotConfig

_S = mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO, mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL, mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG
#: SYS_STATUS sensors the vehicle has: the 9-axis attitude unit (gyro, accelerometer, magnetometer: ATTITUDE
#: gives yaw), the DGPS, the barometer, the control loops and the motor outputs. No airspeed, optical flow, RC
#: receiver or battery sensor.
SENSORS_AHRS = _S[0] | _S[1] | _S[2]
SENSORS_CONTROL = (mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
                   | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
                   | mavlink.MAV_SYS_STATUS_SENSOR_YAW_POSITION | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
                   | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS)
SENSOR_GPS = mavlink.MAV_SYS_STATUS_SENSOR_GPS
SENSOR_BARO = mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
SENSOR_PREARM = mavlink.MAV_SYS_STATUS_PREARM_CHECK
#: A slack cable further than this from the hover angles points at a load lying aside: the law is not shown it.
SLACK_ANGLE_RAD = math.radians(10.0)
#: Modes whose phases fly on the ground or through lift-off and touchdown (the load lies or is set down).
_GROUND_PHASES = (LandedState.ON_GROUND, LandedState.TAKEOFF, LandedState.LANDING)
#: saturate_finite_into at Autopilot.control_step's one call site: the law's command converted there, the held
#: command and the output its own 4-vectors, the limits VehicleParams' read-only ones
_saturate_finite_into = entry_on_first_call(saturate_finite_into, globals(), "_saturate_finite_into")


class Autopilot:
    """One vehicle's autopilot state; every call returns quickly and never raises on bad input.

    Parameters
    ----------
    cfg : AutopilotConfig
    model : TiltrotorModel
        The nominal model the laws, the estimator and the flight phases use.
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
        The law to start with instead of ``cfg.law``: a built-in name or a plug-in
        (``package.module:Class`` or ``file.py:Class``), which is then numbered after the
        built-in ones (:func:`mavlink_contract.modes.register_plugin_law`).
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
        self._specs: dict[int, str] = {int(m): m.name.lower() for m in Law}
        start = cfg.law
        if law is not None and law.strip().lower() not in self._specs.values():
            plugin = build_law(law, model)
            number = int(modes.register_plugin_law(plugin.name, f"plug-in law {law}").number)
            self._specs[number], self._laws[number] = law, plugin
            start = modes.law_name(number)
        elif law is not None:
            start = law
        hover = hover_equilibrium(model)
        self.u = hover.u.copy()
        self.x_hat = np.zeros(20)
        self.ref = None
        self.on_law_change = None         # callable(number): tells CTL_LAW of a switch made another way
        self.law_number = self._law_number(start)
        self._select_law(self.law_number, initial=True)
        self.estimator = StateEstimator(cfg.estimator, model.params.beta, estimator_params)
        self.force_noise = force_noise
        p = model.params
        gear_depth = max((-float(r[2]) for r in p.gear_points), default=0.0)
        self.phase_context = phases.PhaseContext(
            cfg, phases.load_clear_height(p.l, gear_depth, cfg.load_clearance_m), hover.q[8:10].copy(),
            float(np.sum(hover.u[:2])) * (p.mass - p.m4) / p.mass)
        self.armed = False                # until the first frame: armed if it shows the vehicle flying
        self._armed_known = False         # an arm/disarm command or the first frame settled it
        self.flight_mode = FlightMode.STANDBY
        self.phase: phases.Phase | None = None   # until the first frame
        self.landed_state = LandedState.UNDEFINED
        self._flying = False              # the law commands (else motors idle, servos held)
        self._ground_since: float | None = None   # armed and on the ground since (auto-disarm)
        self._touched_down = False        # idle on the ground after a landing: disarm after disarm_land_s
        self.failsafe = ""
        self.mission: tuple[MissionItem, ...] = ()
        self.mission_current = 0
        self.follower: MissionFollower | None = None
        self._paused_mission = False
        self._pending: tuple | None = None   # a command's change of phase, applied at the next frame
        self.t = 0.0
        self._have_frame = False
        self.last_fix_t: float | None = None
        self.gps_raw: dict | None = None
        self.events: list = []            # (kind, value) for the services: current, reached, complete
        self.cycle: list[tuple[float, str]] = []   # (t, what): armed, lift-off pause, touchdown, ...
        self.speed = cfg.mission_speed_m_s
        self.jitter_ms = 0.0
        self.load_pct = 0.0
        self._gcs_silence: float | None = None
        self._baro_seen = False
        self.law_error = ""               # why the law failed at the last step ("" while it works)
        self.touchdown: dict = {}         # the last landing: time, estimated position, error from the landing point
        self._mission_after_takeoff = 0

    # ------------------------------------------------------------------ control law
    def _law_number(self, name: str) -> int:
        info = modes.LAW_BY_NAME.get(str(name).upper())
        if info is None or int(info.number) not in self._specs:
            known = ", ".join(modes.law_name(n) for n in self._specs)
            raise ParamError("autopilot.law", str(name), f"unknown law (known: {known})")
        return int(info.number)

    def law(self, number: int | None = None) -> ControlLaw:
        """The law of a number (default: the current one), built on first use."""
        number = self.law_number if number is None else int(number)
        law = self._laws.get(number)
        if law is None:
            spec = self._specs[number]
            law = self._laws[number] = build_law(spec, self.model, gains=self.gainset, shared=self._shared,
                                                 gain_files={"dstable": self.cfg.dstable_gains,
                                                             "hinf": self.cfg.hinf_gains})
        return law

    @property
    def law_name(self) -> str:
        return self.law().name

    def _select_law(self, number: int, initial: bool = False) -> None:
        """Make ``number``'s law the active one; it enters bumplessly from the command applied last."""
        law = self.law(number)
        if initial:
            law.reset(self.x_hat, self.ref, None)
        elif self.ref is not None and number != self.law_number:
            law.reset(self.x_hat, self.ref, self.u)
        self.law_number = int(number)
        if self.on_law_change is not None:
            self.on_law_change(self.law_number)

    def law_problem(self, number: int | None = None) -> str:
        """Why a law cannot fly the current phase ("" if it can): PENDULUM lifts no load off the ground."""
        number = self.law_number if number is None else int(number)
        if number == Law.PENDULUM and self.landed_state in _GROUND_PHASES + (LandedState.UNDEFINED,):
            return "PENDULUM cannot fly on the ground"
        return ""

    def set_law(self, number: int) -> str:
        """Switch the control law (CTL_LAW, the ground CLI's ``law``); returns why not ("" on success)."""
        number = int(number)
        if number not in self._specs:
            return f"unknown law {number}"
        why = self.law_problem(number)
        if why:
            return why
        if number != self.law_number:
            self._select_law(number)
            self.say(mavlink.MAV_SEVERITY_INFO, f"law {modes.law_name(number)}")
        return ""

    # ------------------------------------------------------------------ phases
    def _pos_psi(self) -> tuple[np.ndarray, float]:
        """Where a new phase starts: the reference flown (the estimate before one)."""
        if self.ref is not None:
            return self.ref.pos.copy(), float(self.ref.psi)
        return self.x_hat[:3].copy(), float(self.x_hat[5])

    def _enter(self, mode: FlightMode, phase: phases.Phase | None) -> None:
        if mode != self.flight_mode:
            self.say(mavlink.MAV_SEVERITY_INFO, f"mode {modes.mode_name(mode)}")
            self.cycle.append((self.t, f"mode {modes.mode_name(mode)}"))
        self.flight_mode = mode
        if phase is not None:
            self.phase = phase

    def _hold(self, t: float, target: np.ndarray | None = None) -> phases.HoldPhase:
        pos, psi = self._pos_psi()
        return phases.HoldPhase(t, pos, psi, target, self.speed)

    def _on_the_ground(self, t: float) -> phases.HoldPhase:
        return phases.HoldPhase(t, self.x_hat[:3], float(self.x_hat[5]), on_ground=True)

    def follow_trajectory(self, traj) -> None:
        """Track a scripted reference (``traj.evaluate(t)``) from the next frame on (OFFBOARD), e.g. a scenario's."""
        self._pending = ("offboard", traj)

    def _apply_pending(self, t: float) -> None:
        """Enter the flight mode a command asked for (``_pending``, not None) since the last frame."""
        kind, arg = self._pending
        self._pending = None
        pos, psi = self._pos_psi()
        ctx = self.phase_context
        if kind == "hold":
            self._enter(FlightMode.HOLD, self._hold(t, arg))
        elif kind == "takeoff":
            self._enter(FlightMode.TAKEOFF, phases.TakeoffPhase(ctx, t, pos, psi, arg, self._say_info))
        elif kind == "land":
            self._enter(FlightMode.LAND, phases.LandPhase(ctx, t, pos, psi, arg, self.speed))
        elif kind == "rtl":
            self._enter(FlightMode.RTL, phases.ReturnPhase(ctx, t, pos, psi, self.speed))
        elif kind == "offboard":
            self._enter(FlightMode.OFFBOARD, _ScriptedPhase(arg, self.cfg.landed_height_m, lambda: self._flying))
        elif kind == "mission":
            self._start_follower(t, arg)

    def _say_info(self, text: str) -> None:
        self.say(mavlink.MAV_SEVERITY_INFO, text)

    def _start_follower(self, t: float, first: int) -> None:
        if not self.armed:
            self.say(mavlink.MAV_SEVERITY_WARNING, "MISSION: not armed at the first frame")
            return
        self.follower = MissionFollower(self.mission, self.home, self.speed, self.cfg.acceptance_radius_m,
                                        self.cfg.turn_time_s, self.cfg.rtl_altitude_m)
        self._paused_mission = False
        pos, psi = self._pos_psi()
        if self.landed_state == LandedState.ON_GROUND:          # take off first, then fly the items
            first, altitude = self._mission_takeoff(first)
            self._enter(FlightMode.MISSION, phases.TakeoffPhase(self.phase_context, t, pos, psi, altitude,
                                                                self._say_info))
            self._mission_after_takeoff = first
            return
        self._enter(FlightMode.MISSION, _FollowerPhase(self.follower))
        self._handle_follower_events(t, self.follower.start(t, pos, psi, first))

    def _mission_takeoff(self, first: int) -> tuple[int, float]:
        """Where a mission started on the ground resumes after its take-off, and the take-off altitude."""
        items = self.mission
        if first < len(items) and items[first].command == mavlink.MAV_CMD_NAV_TAKEOFF:
            return first + 1, float(item_position_enu(items[first], self.home)[2])
        return first, self.cfg.takeoff_altitude_m

    def _handle_follower_events(self, t: float, ev) -> None:
        if ev.set_mode is not None:
            info = modes.MODE_BY_NUMBER.get(int(ev.set_mode))
            if info is not None and info.mode != FlightMode.MISSION:
                self.say(mavlink.MAV_SEVERITY_INFO, f"mission: mode {info.name}")
                self.set_mode(int(info.mode))
        for seq in ev.reached:
            self.events.append(("reached", seq))
        if ev.current is not None:
            self.mission_current = ev.current
            self.events.append(("current", ev.current))
        if ev.rtl:
            self.say(mavlink.MAV_SEVERITY_INFO, "mission: return to launch")
            self.events.append(("complete", None))
            self._pending = ("rtl", None)
        elif ev.land is not None:
            self.say(mavlink.MAV_SEVERITY_INFO, "mission: landing")
            self.events.append(("complete", None))
            pos, psi = self._pos_psi()
            target = None if ev.land is True else ev.land
            self._enter(FlightMode.MISSION, phases.LandPhase(self.phase_context, t, pos, psi, target, self.speed))
        elif ev.complete:
            self.say(mavlink.MAV_SEVERITY_INFO, "mission complete: holding")
            self.events.append(("complete", None))
            self._pending = ("hold", None)

    def _advance_phase(self, t: float) -> None:
        """What follows a finished phase (``phase.done``): hold after a take-off (or the mission), the ground after a
        landing."""
        ph = self.phase
        if isinstance(ph, phases.TakeoffPhase):
            self.cycle.append((t, f"take-off done (swing settled in {ph.settle_time_s or 0.0:.1f} s)"))
            if self.flight_mode == FlightMode.MISSION:
                self._enter(FlightMode.MISSION, _FollowerPhase(self.follower))
                pos, psi = self._pos_psi()
                self._handle_follower_events(t, self.follower.start(t, pos, psi, self._mission_after_takeoff))
            else:
                self._enter(FlightMode.HOLD, self._hold(t))
        elif ph.landed_state == LandedState.ON_GROUND and self._flying:
            land = ph.land if isinstance(ph, phases.ReturnPhase) else ph
            td = land.touchdown or {}
            self.touchdown = td
            self.cycle.append((t, f"touchdown, {td.get('error_m', math.nan):.2f} m from the landing point"))
            self.say(mavlink.MAV_SEVERITY_INFO, f"landed {td.get('error_m', math.nan):.2f} m from target")
            self._flying = False
            self._ground_since = t
            self._touched_down = True
            self.phase = self._on_the_ground(t)

    # ------------------------------------------------------------------ one period
    def control_step(self, frame: SensorFrame) -> np.ndarray:
        """Estimate, flight phase, reference and control law for one sensor frame (with the fixes that arrived)."""
        t = frame.t
        self.t = t
        if frame.fixes:
            self.last_fix_t = t
        self._baro_seen = math.isfinite(frame.pressure_hpa)
        thrust = self.u[:2]
        self.x_hat = self.estimator.update(frame, thrust, force_noise=self.force_noise,
                                           baro_home=self.home if self.failsafe.startswith("gps") else None)
        if not self._have_frame:
            self._first_frame(t, frame)
        self._gps_failsafe(t)
        self._gcs_failsafe(t)
        if self._pending is not None:
            self._apply_pending(t)
        f_r, f_l = thrust.tolist()
        ref = self.phase.reference(t, self.x_hat, f_r + f_l)
        if isinstance(self.phase, _FollowerPhase) and self.phase.core_events is not None:
            events, self.phase.core_events = self.phase.core_events, None
            self._handle_follower_events(t, events)
        self.landed_state = self.phase.landed_state
        self.ref = ref
        if self.phase.done:
            self._advance_phase(t)
        ground_idle = self._ground_idle()
        if self.armed and ground_idle:
            self._auto_disarm(t)          # may disarm
        if not self.armed or ground_idle:
            self._flying = False
            self.u = self._idle_command()
            return self.u
        if not self._flying:              # motors were idle: the law starts from its trim, not from zero thrust
            self._flying = True
            self._ground_since = None
            self._touched_down = False
            self.law().reset(self._law_estimate(), ref, None)
            self.cycle.append((t, "motors up"))
        try:
            u = self.law().step(self._law_estimate(), ref, self.model, self.dt)
            u = np.ascontiguousarray(u, dtype=float).reshape(4)     # as _saturate_finite_into takes it
        except Exception as exc:          # a plug-in's bug too: hold the last command, say why
            self.law_error = f"{type(exc).__name__}: {exc}"
            self.say(mavlink.MAV_SEVERITY_CRITICAL, f"law {self.law_name} failed: {exc}"[:50])
            u = self.u
        limits, held = self.model.params, self.u
        self.u = np.empty(4)
        # VehicleParams.saturate, the held command where u has a NaN or an infinity: one compiled call
        _saturate_finite_into(u, held, limits.u_min, limits.u_max, self.u)
        return self.u

    def _law_estimate(self) -> np.ndarray:
        """The estimate the law flies on: near the ground, a slack cable pointing at a load lying aside is not a swing.

        Below the height where the cable comes taut at its measured angle (flight_phases.cable_tautness) and more
        than 10 deg from the hover angles, the law is told the load hangs at rest (flight_phases.load_as_hanging).
        """
        if self.landed_state not in _GROUND_PHASES or self.flight_mode == FlightMode.OFFBOARD:
            return self.x_hat
        if phases.swing_angle(self.x_hat, self.phase_context.gamma_eq) < SLACK_ANGLE_RAD:
            return self.x_hat              # lying under the hinge: its direction is what a hanging load's would be
        taut = phases.cable_tautness(self.x_hat[2], self.x_hat[8:10], self.model.params.l)
        return phases.load_as_hanging(self.x_hat, self.phase_context.gamma_eq, taut)

    def _first_frame(self, t: float, frame: SensorFrame) -> None:
        """Hold the surveyed spawn point if told, else the estimate; flying or landed, from where the vehicle is."""
        self._have_frame = True
        start = frame.truth if frame.truth is not None else self.x_hat
        airborne = bool(start[2] > self.cfg.landed_height_m)
        if not self._armed_known:
            self.armed = airborne
            self._armed_known = True
        self.phase = phases.HoldPhase(t, start[:3], float(start[5]), on_ground=not airborne)
        if airborne:
            self.flight_mode = FlightMode.HOLD
            self._flying = self.armed
        else:
            self.flight_mode = FlightMode.STANDBY
            self._ground_since = t if self.armed else None
        self.landed_state = self.phase.landed_state

    def _ground_idle(self) -> bool:
        """Armed but sitting on the ground outside a scripted flight: motors at idle."""
        return self.landed_state == LandedState.ON_GROUND and self.flight_mode != FlightMode.OFFBOARD

    def _idle_command(self) -> np.ndarray:
        """Motors off; the tilt servos, powered as on a real vehicle, hold alpha = 0 (a PD on the measured angle)."""
        u = np.zeros(4)
        u[2:] = -self.cfg.servo_hold_kp * self.x_hat[6:8] - self.cfg.servo_hold_kd * self.x_hat[16:18]
        return self.model.params.saturate(u)

    def _auto_disarm(self, t: float) -> None:
        """Disarm once armed and idle on the ground (``_ground_idle``) for the configured time."""
        if self._ground_since is None:
            self._ground_since = t
        limit = self.cfg.disarm_land_s if self._touched_down else self.cfg.disarm_preflight_s
        if t - self._ground_since >= limit - 1e-9:
            self.say(mavlink.MAV_SEVERITY_INFO, f"disarmed: {t - self._ground_since:.0f} s on the ground")
            self._disarm(t)

    def _disarm(self, t: float) -> None:
        self.armed = False
        self._armed_known = True
        self._ground_since = None
        self._touched_down = False
        self.cycle.append((t, "disarmed"))
        if self.phase is None:
            self.flight_mode = FlightMode.STANDBY
        elif self.landed_state == LandedState.ON_GROUND:
            self._enter(FlightMode.STANDBY, self._on_the_ground(t))

    # ------------------------------------------------------------------ failsafes
    def _gps_failsafe(self, t: float) -> None:
        if self.estimator.kind == "truth":
            return
        age = t - (self.last_fix_t if self.last_fix_t is not None else 0.0)
        if not self.failsafe and age <= self.cfg.gps_hold_s and age <= self.cfg.gps_land_s:   # fixes flowing
            return
        airborne = self.landed_state not in (LandedState.ON_GROUND, LandedState.UNDEFINED)
        if age > self.cfg.gps_land_s and self.failsafe != "gps_land":
            self.failsafe = "gps_land"
            if airborne and self.flight_mode != FlightMode.LAND:
                self._pending = ("land", None)
                self.say(mavlink.MAV_SEVERITY_CRITICAL, f"GPS lost {age:.1f} s: landing")
        elif self.cfg.gps_hold_s < age <= self.cfg.gps_land_s and self.failsafe == "":
            self.failsafe = "gps_hold"
            if airborne and self.flight_mode not in (FlightMode.LAND, FlightMode.OFFBOARD):
                self._pending = ("hold", None)
                self.say(mavlink.MAV_SEVERITY_WARNING, f"GPS lost {age:.1f} s: holding on the estimate")
        elif age <= self.cfg.gps_hold_s and self.failsafe in ("gps_hold", "gps_land"):
            self.failsafe = ""
            self.say(mavlink.MAV_SEVERITY_INFO, "GPS back")

    def gcs_silence(self, seconds: float | None) -> None:
        """Wall seconds since a ground station's last HEARTBEAT (None: none seen yet); the process calls this."""
        self._gcs_silence = seconds

    def _gcs_failsafe(self, t: float) -> None:
        silence = self._gcs_silence
        if self.failsafe == "gcs" and (silence is None or silence <= self.cfg.gcs_loss_s):
            self.failsafe = ""
            self.say(mavlink.MAV_SEVERITY_INFO, "ground station back")
        if self.cfg.gcs_loss_s <= 0.0 or silence is None or self.failsafe:
            return
        if silence > self.cfg.gcs_loss_s and self.landed_state == LandedState.IN_AIR \
                and self.flight_mode not in (FlightMode.RTL, FlightMode.LAND):
            self.failsafe = "gcs"
            self._pending = ("rtl", None)
            self.say(mavlink.MAV_SEVERITY_CRITICAL, f"ground station lost {silence:.0f} s: returning")

    # ------------------------------------------------------------------ pre-arm
    def prearm_failures(self) -> list[str]:
        """Why arming is refused now (empty: the vehicle may arm), :func:`autopilot.flight_phases.prearm_failures`."""
        est = self.estimator.last
        sigma = float(np.sqrt(np.max(np.diag(est.covariance)[:3]))) if est is not None else math.nan
        fix_age = None if self.last_fix_t is None else self.t - self.last_fix_t
        return phases.prearm_failures(
            have_frame=self._have_frame, fix_age_s=fix_age, gps_required=self.estimator.kind != "truth",
            sigma_m=sigma, euler=self.x_hat[3:6], rates=self.x_hat[13:16],
            on_ground=self.landed_state == LandedState.ON_GROUND,
            law_problem=self.law_problem() or (f"law failed: {self.law_error}"[:40] if self.law_error else ""),
            cfg=self.cfg)

    # ------------------------------------------------------------------ Vehicle protocol
    def get_mode(self) -> int:
        return int(self.flight_mode)

    def _airborne(self) -> bool:
        return self._have_frame and self.landed_state != LandedState.ON_GROUND

    def _refuse(self, why: str):
        self.say(mavlink.MAV_SEVERITY_WARNING, why)
        return False

    def set_mode(self, custom_mode: int):
        """Switch the flight mode (DO_SET_MODE, SET_MODE, DO_SET_STANDARD_MODE)."""
        mode = FlightMode(int(custom_mode))
        if mode == FlightMode.STANDBY:
            if self._airborne():
                return self._refuse("STANDBY: in the air (LAND first)")
            return True
        if mode == FlightMode.OFFBOARD:
            return self._refuse("OFFBOARD: only a scripted reference")
        return {FlightMode.TAKEOFF: lambda: self.takeoff(math.nan), FlightMode.HOLD: self.hold,
                FlightMode.MISSION: lambda: self.start_mission(self.mission_current, len(self.mission) - 1),
                FlightMode.RTL: self.return_to_launch, FlightMode.LAND: lambda: self.land(math.nan, math.nan)}[mode]()

    def arm(self, force: bool):
        if self.armed:
            return True
        if not force:
            failures = self.prearm_failures()
            if failures:
                return self._refuse(f"PREARM: {failures[0]}")
        self.armed = True
        self._armed_known = True
        self._ground_since = self.t if self.landed_state == LandedState.ON_GROUND else None
        self.cycle.append((self.t, "armed"))
        return True

    def disarm(self, force: bool):
        if not self.armed:
            self._armed_known = True      # before the first frame too: it stays disarmed
            return True
        if self._airborne() and not force:
            return self._refuse("disarm refused in flight (use force)")
        self._disarm(self.t)
        return True

    def takeoff(self, altitude_m: float):
        """Take off to ``altitude_m`` above home (NaN: ``takeoff_altitude_m``), pausing at lift-off for the swing."""
        alt = self.cfg.takeoff_altitude_m if not math.isfinite(altitude_m) else float(altitude_m)
        if not self.armed:
            return self._refuse("TAKEOFF: arm first")
        if alt < self.phase_context.clear_height:
            return self._refuse(f"TAKEOFF: {alt:.1f} m is below the load's {self.phase_context.clear_height:.2f} m")
        why = self.law_problem()
        if why:
            return self._refuse(f"TAKEOFF: {why}")
        self._pending = ("takeoff", alt)
        return True

    def land(self, lat_deg: float, lon_deg: float):
        """Land at a point (NaN: where the vehicle is): descend, set the load down, touch down, disarm."""
        if not self._airborne():
            return self._refuse("LAND: already on the ground")
        target = None
        if math.isfinite(lat_deg) and math.isfinite(lon_deg):
            e, n, _ = geodetic_to_enu(lat_deg, lon_deg, self.home.alt_m, self.home)
            target = np.array([float(e), float(n)])
        self._pending = ("land", target)
        return True

    def start_mission(self, first: int, last: int):
        if not self.mission:
            return self._refuse("no mission loaded")
        if not self._have_frame:          # before the clock starts: flown from the first frame if that is airborne
            self._pending = ("mission", int(first))
            return True
        if not self.armed:
            return self._refuse("MISSION: arm first")
        why = self.law_problem() if not self._airborne() else ""
        if why:
            return self._refuse(f"MISSION: {why}")
        self._pending = ("mission", int(first))
        return True

    def hold(self):
        if not self._airborne():
            return self._refuse("HOLD: on the ground (take off first)")
        self._pending = ("hold", None)
        return True

    def pause_continue(self, resume: bool):
        """DO_PAUSE_CONTINUE: pause a mission (hold where it is) or resume it from its current item."""
        if not resume:
            if self.flight_mode != FlightMode.MISSION:
                return self.hold()
            self._paused_mission = True
            self._pending = ("hold", None)
            return True
        if not (self._paused_mission and self.flight_mode == FlightMode.HOLD):
            return self._refuse("CONTINUE: no paused mission")
        self._pending = ("mission", self.mission_current)
        return True

    def return_to_launch(self):
        if not self._airborne():
            return self._refuse("RTL: on the ground")
        self._pending = ("rtl", None)
        return True

    def reposition(self, lat_deg: float, lon_deg: float, alt_m: float, ground_speed_m_s: float):
        if not self._airborne():
            return self._refuse("REPOSITION: on the ground (take off first)")
        cur = self.x_hat[:3]
        e, n, u = geodetic_to_enu(lat_deg if math.isfinite(lat_deg) else self.home.lat_deg,
                                  lon_deg if math.isfinite(lon_deg) else self.home.lon_deg,
                                  alt_m if math.isfinite(alt_m) else self.home.alt_m + cur[2], self.home)
        target = np.array([float(e) if math.isfinite(lat_deg) else cur[0],
                           float(n) if math.isfinite(lon_deg) else cur[1],
                           float(u) if math.isfinite(alt_m) else cur[2]])
        if math.isfinite(ground_speed_m_s) and ground_speed_m_s > 0:
            self.speed = float(ground_speed_m_s)
        self._pending = ("hold", target)
        return True

    def set_mission(self, items: tuple[MissionItem, ...]) -> None:
        self.mission = tuple(items)
        self.mission_current = 0
        self._paused_mission = False
        if self.flight_mode == FlightMode.MISSION:
            self._pending = ("hold", None)
            self.say(mavlink.MAV_SEVERITY_WARNING, "mission replaced in flight: holding")

    def set_mission_current(self, seq: int):
        self.mission_current = int(seq)
        if self.flight_mode == FlightMode.MISSION and isinstance(self.phase, _FollowerPhase):
            self._pending = ("mission", int(seq))
        return True

    def sensors(self) -> tuple[int, int, int]:
        """SYS_STATUS (present, enabled, health) bits: attitude unit, DGPS, control loops, pre-arm check."""
        present = SENSORS_AHRS | SENSORS_CONTROL | SENSOR_PREARM | (SENSOR_GPS if self.estimator.kind != "truth" else 0)
        present |= SENSOR_BARO if self._baro_seen else 0
        enabled = SENSORS_AHRS | SENSOR_PREARM | (present & (SENSOR_GPS | SENSOR_BARO)) | \
            (SENSORS_CONTROL if self.armed else 0)
        health = SENSORS_AHRS | SENSORS_CONTROL | (present & SENSOR_BARO) if self._have_frame else 0
        fresh = self.last_fix_t is not None and self.t - self.last_fix_t <= self.cfg.gps_hold_s
        if present & SENSOR_GPS and fresh:
            health |= SENSOR_GPS
        if self.armed or not self.prearm_failures():
            health |= SENSOR_PREARM
        return present, enabled, health

    def telemetry(self) -> Telemetry:
        x, u = self.x_hat, self.u
        ref = self.ref
        sigma = float("nan")
        est = self.estimator.last
        if est is not None:
            sigma = float(np.sqrt(np.max(np.diag(est.covariance)[:3])))
        named = {"gamma1": float(x[8]), "gamma2": float(x[9]), "alphaR": float(x[6]), "alphaL": float(x[7]),
                 "fR": float(u[0]), "fL": float(u[1]), "tauR": float(u[2]), "tauL": float(u[3]),
                 "est_sigma": sigma, "jitter_ms": float(self.jitter_ms), "law": float(self.law_number)}
        if ref is not None:
            named.update(ref_x=float(ref.pos[0]), ref_y=float(ref.pos[1]), ref_z=float(ref.pos[2]))
        f_max = self.model.params.thrust_max
        pwm = [int(1000 + 1000 * min(max(u[i] / f_max, 0.0), 1.0)) for i in (0, 1)] + \
              [int(1500 + 500 * min(max(u[i] / self.model.params.servo_torque_max, -1.0), 1.0)) for i in (2, 3)]
        present, enabled, health = self.sensors()
        return Telemetry(time_boot_s=self.t, armed=self.armed, mode=int(self.flight_mode),
                         landed_state=int(self.landed_state), failsafe=bool(self.failsafe), home=self.home,
                         p_enu=tuple(map(float, x[:3])), v_enu=tuple(map(float, x[10:13])),
                         euler=tuple(map(float, x[3:6])), rates_flu=tuple(map(float, x[13:16])),
                         airspeed_m_s=float(np.linalg.norm(x[10:13])),
                         throttle_pct=float(100 * (u[0] + u[1]) / (2 * f_max)), load_pct=self.load_pct,
                         sensors_present=present, sensors_enabled=enabled, sensors_health=health,
                         gps_raw=self.gps_raw, servo_pwm_us=pwm, named_values=named)


    # ------------------------------------------------------------------ parameters
    def register_parameters(self, reg: ParamRegistry) -> None:
        """Every tunable as a named float parameter; setters act on the running loop."""
        self.register_law_parameter(reg)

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
                ("FS_GPS_LAND_S", "gps_land_s", 0.5, 60.0, "GPS lost: land after (s)"),
                ("FS_GCS_LOSS_S", "gcs_loss_s", 0.0, 600.0, "no GCS heartbeat: RTL after (s, 0 off)"),
                ("FS_SITL_SILENT", "sitl_silent_s", 0.05, 5.0, "no sensor frame: stop after (s)"),
                ("MIS_SPEED", "mission_speed_m_s", 0.05, 5.0, "default mission speed (m/s)"),
                ("MIS_ACC_RAD", "acceptance_radius_m", 0.05, 20.0, "default acceptance radius (m)"),
                ("MIS_TURN_S", "turn_time_s", 0.1, 10.0, "yaw turn time at a corner (s)"),
                ("RTL_ALT", "rtl_altitude_m", 1.0, 100.0, "RTL altitude above home (m)"),
                ("MIS_TAKEOFF_ALT", "takeoff_altitude_m", 1.0, 100.0, "take-off altitude, NaN command (m)"),
                ("TKO_SPEED", "takeoff_speed_m_s", 0.05, 3.0, "take-off and RTL climb speed (m/s)"),
                ("TKO_SWING_DEG", "swing_settle_deg", 0.2, 30.0, "take-off pause: settled swing (deg)"),
                ("TKO_SETTLE_MAX", "swing_settle_timeout_s", 0.0, 120.0, "take-off pause: at most (s)"),
                ("LND_SPEED", "land_speed_m_s", 0.05, 3.0, "landing descent speed (m/s)"),
                ("LND_CRAWL_SPEED", "land_crawl_speed_m_s", 0.02, 1.0, "landing crawl speed (m/s)"),
                ("LND_DETECT_S", "land_detect_s", 0.1, 10.0, "land detector time (s)"),
                ("DISARM_LAND_S", "disarm_land_s", 0.1, 60.0, "disarm after touchdown (s)"),
                ("DISARM_PRFLT_S", "disarm_preflight_s", 0.1, 600.0, "armed, no take-off: disarm (s)")):
            reg.add(name, getattr(self.cfg, attr), lo, hi, desc, lambda v, a=attr: self._set_cfg(a, v))

    def register_law_parameter(self, reg: ParamRegistry):
        """``CTL_LAW``: the control law by number (:data:`mavlink_contract.modes.LAWS`); refused with a reason."""
        def set_law(v: float) -> None:
            if v != int(v) or int(v) not in self._specs:
                raise ValueError(f"no law {v:g}")
            why = self.set_law(int(v))
            if why:
                raise ValueError(why)

        names = ", ".join(f"{n} {modes.law_name(n)}" for n in self._specs)
        param = reg.add("CTL_LAW", float(self.law_number), min(self._specs), max(self._specs),
                        f"control law: {names}", set_law)
        self.on_law_change = lambda number: setattr(param, "value", float(number))
        return param

    def _set_cfg(self, attr: str, v: float) -> None:
        self.cfg = replace(self.cfg, **{attr: float(v)})
        self.phase_context.cfg = self.cfg           # the next phase flies with it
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


class _ScriptedPhase(phases.Phase):
    """OFFBOARD: a scripted reference (a scenario's), like an offboard setpoint stream.

    Its landed state is the estimate's: on the ground below ``landed_height`` with the motors idle
    (``flying()`` False), else in the air.
    """

    def __init__(self, traj, landed_height: float, flying):
        self.traj = traj
        self.landed_height = float(landed_height)
        self.flying = flying
        self.landed_state = LandedState.IN_AIR

    def reference(self, t, x_hat, thrust):
        grounded = not self.flying() and x_hat[2] < self.landed_height
        self.landed_state = LandedState.ON_GROUND if grounded else LandedState.IN_AIR
        return self.traj.evaluate(t)


class _FollowerPhase(phases.Phase):
    """MISSION between take-off and landing: the follower's reference (its events go to the core)."""

    def __init__(self, follower: MissionFollower):
        self.follower = follower
        self.core_events = None

    def reference(self, t, x_hat, thrust):
        ref, self.core_events = self.follower.update(t, x_hat[:3])
        return ref
