"""The flight cycle's behaviours, free of sockets: take-off, landing, return, the land detector, pre-arm checks.

Each phase turns the time and the estimate into the reference the control law
tracks, and says when it is done; the autopilot core (:mod:`autopilot.core`)
chains them into flight modes. Heights come from the nominal model: the load
hangs ``l`` below the hinge, the gear ends ``gear_depth`` below B
(``vehicle.gear_points``), so the load clears the ground when B is above
``l + gear_depth`` and is ``load_clearance_m`` above it at
:func:`load_clear_height`.

=========== ========================================================== ===============
 phase       reference                                                  ends
=========== ========================================================== ===============
 take-off    climb at ``takeoff_speed_m_s`` to the load-clear height,   at the target
             hold there until the load's swing settles (or a time-out),  altitude
             climb on to the target altitude
 landing     (fly to the landing point at the altitude flown), descend  landed (land
             at ``land_speed_m_s`` to the load-clear height, then crawl  detector)
             at ``land_crawl_speed_m_s``: the load is set down, then the
             vehicle
 return      climb to ``rtl_altitude_m`` if below it, fly home, land    landed
=========== ========================================================== ===============
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.control.reference import Reference, Trajectory, from_waypoints, vertical_line
from mavlink_contract.modes import LandedState

from .config import AutopilotConfig

#: Below the ground the landing crawl aims at (m): the gear stops at the ground, the law's thrust falls.
CRAWL_FLOOR_M = -0.5


def load_clear_height(cable_length: float, gear_depth: float, clearance: float) -> float:
    """Height of B (m above home) at which the hanging load is ``clearance`` above the ground.

    >>> load_clear_height(0.5, 0.15, 0.5)
    1.15
    """
    return round(float(cable_length) + float(gear_depth) + float(clearance), 12)


def swing_angle(x_hat: np.ndarray, gamma_eq: np.ndarray) -> float:
    """max |gamma_i - gamma_eq,i| over the two load angles of the estimate ``x_hat`` (rad); NaN when either is.

    ``np.max(np.abs(x_hat[8:10] - gamma_eq))`` in scalars (the same value; a numpy reduction costs microseconds).

    >>> swing_angle(np.r_[np.zeros(8), 0.1, -0.3, np.zeros(10)], np.zeros(2))
    0.3
    """
    return _max_of_two(abs(x_hat.item(8) - gamma_eq.item(0)), abs(x_hat.item(9) - gamma_eq.item(1)))


def _max_of_two(a: float, b: float) -> float:
    """``np.max([a, b])`` of two floats: NaN when either is."""
    return a if a >= b or a != a else b


def cable_tautness(height: float, gamma: np.ndarray, cable_length: float, band: float = 0.05) -> float:
    """How far the cable is from slack, 0 (the load lies on the ground) .. 1 (taut), from height and load angle.

    A straight cable at the measured angle theta from the vertical (cos theta = cos gamma_1 cos gamma_2)
    from the hinge (B, at ``height`` above the ground) to the ground is ``height / cos theta`` long: shorter
    than the cable, the cable is slack. The result ramps from 0 at ``l - band`` to 1 at ``l`` (5 cm), so that the
    law's view of the load changes smoothly through the noise of the height estimate.

    >>> cable_tautness(0.15, np.zeros(2), 0.5), cable_tautness(0.6, np.zeros(2), 0.5)
    (0.0, 1.0)
    >>> cable_tautness(0.15, np.radians([0.0, 69.6]), 0.5)   # lying 0.4 m aside: 0.43 m from the hinge
    0.0
    """
    cos_theta = max(math.cos(float(gamma[0])) * math.cos(float(gamma[1])), 1e-3)
    reach = float(height) / cos_theta
    return float(min(max((reach - (cable_length - band)) / band, 0.0), 1.0))


def load_as_hanging(x_hat: np.ndarray, gamma_eq: np.ndarray, tautness: float) -> np.ndarray:
    """The estimate with the load blended towards hanging at rest (gamma_eq, no rate) as the cable slackens.

    What a law is given near the ground: with a slack cable the load-angle sensor reads the direction of a
    cable lying towards the load, which a law that feeds the load back (NLLS, PENDULUM, the linear laws)
    would chase. ``tautness`` 1 gives the estimate unchanged, 0 the load at rest at its hover angles.
    """
    if tautness >= 1.0:
        return x_hat
    x = np.array(x_hat, dtype=float, copy=True)
    x[8:10] = gamma_eq + tautness * (x[8:10] - gamma_eq)
    x[18:20] *= tautness
    return x


def _hold_at(t: float, pos: np.ndarray, psi: float) -> Trajectory:
    return from_waypoints([np.asarray(pos, float).copy()], yaw="fixed", psi0=psi, start_time=t)


def _level_leg(t: float, start: np.ndarray, target: np.ndarray, speed: float, psi: float) -> Trajectory:
    """A rest-to-rest leg from ``start`` to ``target`` (a hold if they coincide)."""
    if np.linalg.norm(target - start) < 1e-3:
        return _hold_at(t, start, psi)
    return from_waypoints([start, target], speed=speed, yaw="fixed", psi0=psi, start_time=t, min_duration=0.5)


class SwingMonitor:
    """Is the load's swing settled? |gamma - gamma_eq| and the low-passed |gamma_dot| small for ``settle_s`` running.

    The rate is low-passed (time constant ``RATE_FILTER_S``) because a load-angle rate sensor is noisy
    (the ``realistic`` preset's AS5048: 0.148 rad/s, more than the 9 deg/s bound); the angle bound held
    for over half a pendulum period already bounds the swing's amplitude.

    Parameters
    ----------
    gamma_eq : (2,) floats
        Load angles at hover (rad), the swing's centre.
    settle_deg : float
        Largest settled deviation (deg); the rates must stay below 3x this per second.
    settle_s : float
        How long both must hold (s).
    """

    RATE_FILTER_S = 0.3

    def __init__(self, gamma_eq, settle_deg: float, settle_s: float):
        self.gamma_eq = np.asarray(gamma_eq, float)
        self.limit = math.radians(settle_deg)
        self.settle_s = float(settle_s)
        self.since: float | None = None
        self._rate: tuple[float, float] | None = None     # the low-passed gamma_dot
        self._t: float | None = None

    def update(self, t: float, x_hat: np.ndarray) -> bool:
        swing = swing_angle(x_hat, self.gamma_eq)
        raw1, raw2 = float(x_hat[18]), float(x_hat[19])
        if self._rate is None:
            self._rate = (raw1, raw2)
        else:
            k = min(1.0, max(t - self._t, 0.0) / self.RATE_FILTER_S)
            r1, r2 = self._rate
            self._rate = (r1 + k * (raw1 - r1), r2 + k * (raw2 - r2))
        self._t = t
        rate = _max_of_two(abs(self._rate[0]), abs(self._rate[1]))
        if swing <= self.limit and rate <= 3.0 * self.limit:
            self.since = t if self.since is None else self.since
        else:
            self.since = None
        return self.since is not None and t - self.since >= self.settle_s - 1e-9


class LandDetector:
    """Touchdown from the estimate and the command (never from the SITL), as PX4's land detector.

    Landed when, for ``land_detect_s`` running: the vehicle is below the load-clear
    height, its vertical speed is under ``land_max_speed_m_s`` and its horizontal
    speed under twice that, the reference lies below it (it is pressed down but does
    not move) and the commanded thrust is under ``land_thrust_frac`` of the
    vehicle's hover thrust without the load.
    """

    def __init__(self, cfg: AutopilotConfig, clear_height: float, hover_thrust_no_load: float):
        self.cfg = cfg
        self.clear_height = float(clear_height)
        self.thrust_limit = cfg.land_thrust_frac * float(hover_thrust_no_load)
        self.since: float | None = None

    def update(self, t: float, x_hat: np.ndarray, thrust: float, ref_z: float) -> bool:
        vz, vh = abs(float(x_hat[12])), math.hypot(float(x_hat[10]), float(x_hat[11]))
        z = float(x_hat[2])
        still = vz < self.cfg.land_max_speed_m_s and vh < 2.0 * self.cfg.land_max_speed_m_s
        pressed = ref_z < z - 0.05 and thrust < self.thrust_limit
        if z < self.clear_height and still and pressed:
            self.since = t if self.since is None else self.since
        else:
            self.since = None
        return self.since is not None and t - self.since >= self.cfg.land_detect_s - 1e-9


@dataclass
class PhaseContext:
    """What the phases need to know of the vehicle: settings, heights, the hover figures."""

    cfg: AutopilotConfig
    clear_height: float            # m, B's height with the load clear of the ground by load_clearance_m
    gamma_eq: np.ndarray           # rad, load angles at hover
    hover_thrust_no_load: float    # N, total thrust holding the vehicle without its load


class Phase:
    """A behaviour of the flight cycle: ``reference(t, x_hat, thrust)`` each period, ``done`` when it ends."""

    landed_state = LandedState.IN_AIR
    done = False

    def reference(self, t: float, x_hat: np.ndarray, thrust: float) -> Reference:
        raise NotImplementedError


class HoldPhase(Phase):
    """Hold a point, or fly there and hold (DO_REPOSITION, a paused mission, the end of a take-off).

    ``on_ground``: the point is where the vehicle stands (STANDBY, after a touchdown).
    """

    def __init__(self, t: float, start: np.ndarray, psi: float, target: np.ndarray | None = None,
                 speed: float = 0.5, on_ground: bool = False):
        start = np.asarray(start, float)
        if on_ground:
            self.landed_state = LandedState.ON_GROUND
        self.traj = _hold_at(t, start, psi) if target is None else _level_leg(t, start, np.asarray(target, float),
                                                                             speed, psi)

    def reference(self, t, x_hat, thrust):
        return self.traj.evaluate(t)


class TakeoffPhase(Phase):
    """Climb to the load-clear height, wait for the swing to settle, climb to ``altitude``; then done (hold there)."""

    landed_state = LandedState.TAKEOFF

    def __init__(self, ctx: PhaseContext, t: float, start: np.ndarray, psi: float, altitude: float, say=None):
        self.ctx, self.psi, self.say = ctx, psi, say or (lambda text: None)
        cfg = ctx.cfg
        self.target = np.asarray(start, float).copy()
        self.target[2] = float(altitude)
        start = np.asarray(start, float)
        pause = ctx.clear_height if start[2] < ctx.clear_height < altitude else None
        self.stage = "climb" if pause is not None else "final"
        first = pause if pause is not None else altitude
        self.traj = vertical_line(start, first, cfg.takeoff_speed_m_s, start_time=t, psi0=psi)
        self.swing = SwingMonitor(ctx.gamma_eq, cfg.swing_settle_deg, cfg.swing_settle_s)
        self.pause_t0: float | None = None
        self.settle_time_s: float | None = None     # how long the swing took to settle at the pause
        self.done = False

    def reference(self, t, x_hat, thrust):
        cfg = self.ctx.cfg
        if self.stage == "climb" and t >= self.traj.end_time:
            self.stage, self.pause_t0 = "settle", t
        if self.stage == "settle":
            settled = self.swing.update(t, x_hat)
            if settled or t - self.pause_t0 >= cfg.swing_settle_timeout_s:
                self.settle_time_s = t - self.pause_t0
                if not settled:
                    self.say(f"take-off: swing not settled after {self.settle_time_s:.0f} s, climbing on")
                start = self.traj.evaluate(t).pos
                self.traj = vertical_line(start, self.target[2], cfg.takeoff_speed_m_s, start_time=t, psi0=self.psi)
                self.stage = "final"
        ref = self.traj.evaluate(t)
        if self.stage == "final" and t >= self.traj.end_time:
            self.done = True
            self.landed_state = LandedState.IN_AIR
        return ref


class LandPhase(Phase):
    """Fly to ``target`` (x, y) at the altitude flown, descend to the load-clear height, crawl down until landed."""

    landed_state = LandedState.LANDING

    def __init__(self, ctx: PhaseContext, t: float, start: np.ndarray, psi: float, target_xy=None, speed: float = 0.5):
        self.ctx, self.psi = ctx, psi
        start = np.asarray(start, float)
        above = start.copy()
        if target_xy is not None:
            above[:2] = np.asarray(target_xy, float)
        self.point = above[:2].copy()
        self.stage = "approach" if np.linalg.norm(above[:2] - start[:2]) > ctx.cfg.acceptance_radius_m else "descend"
        self.traj = _level_leg(t, start, above, speed, psi) if self.stage == "approach" else None
        if self.traj is None:
            self._descend(t, start)
        self.detector = LandDetector(ctx.cfg, ctx.clear_height, ctx.hover_thrust_no_load)
        self.touchdown: dict | None = None
        self.done = False

    def _descend(self, t: float, pos: np.ndarray) -> None:
        cfg = self.ctx.cfg
        self.stage = "descend"
        if pos[2] > self.ctx.clear_height:
            self.traj = vertical_line(pos, self.ctx.clear_height, cfg.land_speed_m_s, start_time=t, psi0=self.psi)
        else:
            self._crawl(t, pos)

    def _crawl(self, t: float, pos: np.ndarray) -> None:
        self.stage = "crawl"
        self.traj = vertical_line(pos, CRAWL_FLOOR_M, self.ctx.cfg.land_crawl_speed_m_s, start_time=t, psi0=self.psi)

    def reference(self, t, x_hat, thrust):
        if self.stage in ("approach", "descend") and t >= self.traj.end_time:
            pos = self.traj.evaluate(t).pos
            self._descend(t, pos) if self.stage == "approach" else self._crawl(t, pos)
        ref = self.traj.evaluate(t)
        if self.stage == "crawl" and not self.done and self.detector.update(t, x_hat, thrust, float(ref.pos[2])):
            self.done = True
            self.landed_state = LandedState.ON_GROUND
            self.touchdown = {"t": t, "position": x_hat[:3].copy(),
                              "error_m": float(np.linalg.norm(x_hat[:2] - self.point))}
        return ref


class ReturnPhase(Phase):
    """Climb to ``rtl_altitude_m`` if below it, fly home at that altitude, then land there."""

    def __init__(self, ctx: PhaseContext, t: float, start: np.ndarray, psi: float, speed: float):
        self.ctx, self.psi, self.speed = ctx, psi, speed
        start = np.asarray(start, float)
        alt = max(float(start[2]), ctx.cfg.rtl_altitude_m)
        self.stage = "climb"
        self.traj = vertical_line(start, alt, ctx.cfg.takeoff_speed_m_s, start_time=t, psi0=psi)
        self.land: LandPhase | None = None
        self.done = False

    @property
    def landed_state(self):
        return self.land.landed_state if self.land is not None else LandedState.IN_AIR


    def reference(self, t, x_hat, thrust):
        if self.land is not None:
            ref = self.land.reference(t, x_hat, thrust)
            self.done = self.land.done
            return ref
        if t >= self.traj.end_time:
            pos = self.traj.evaluate(t).pos
            if self.stage == "climb":
                self.stage = "home"
                self.traj = _level_leg(t, pos, np.array([0.0, 0.0, pos[2]]), self.speed, self.psi)
            else:
                self.land = LandPhase(self.ctx, t, pos, self.psi)
                return self.land.reference(t, x_hat, thrust)
        return self.traj.evaluate(t)


# ---------------------------------------------------------------------------- pre-arm checks

def prearm_failures(*, have_frame: bool, fix_age_s: float | None, gps_required: bool, sigma_m: float,
                    euler: np.ndarray, rates: np.ndarray, on_ground: bool, law_problem: str,
                    cfg: AutopilotConfig) -> list[str]:
    """Why the vehicle must not arm now (empty: it may), each reason short enough for one STATUSTEXT.

    Checks: a sensor frame arrived; a fresh DGPS fix (unless the estimator is the
    truth); the position estimate converged (largest position sigma under
    ``prearm_max_sigma_m``); the attitude sane (tilt under ``prearm_max_tilt_deg``,
    rates under 0.5 rad/s); landed; and the control law able to take off.
    """
    if not have_frame:
        return ["no sensor frame yet"]
    out = []
    if gps_required and (fix_age_s is None or fix_age_s > cfg.gps_hold_s):
        out.append("no DGPS fix" if fix_age_s is None else f"DGPS fix {fix_age_s:.1f} s old")
    if gps_required and not (math.isfinite(sigma_m) and sigma_m <= cfg.prearm_max_sigma_m):
        out.append(f"estimate not converged ({sigma_m:.2f} m)")
    tilt = math.degrees(max(abs(float(euler[0])), abs(float(euler[1]))))
    if tilt > cfg.prearm_max_tilt_deg:
        out.append(f"tilted {tilt:.0f} deg")
    if float(np.max(np.abs(rates))) > 0.5:
        out.append("rotating")
    if not on_ground:
        out.append("not landed")
    if law_problem:
        out.append(law_problem)
    return out
