"""The simulated vehicle: one ``update(u, dt)`` advancing the plant and one ``sensors()``.

As ArduPilot's SIM_Aircraft: the plant (true, possibly perturbed parameters)
integrates under the held, saturated input and the scenario's disturbance
force, over the ground of :mod:`dynamics.contact`; the sensors are the 10 Hz
DGPS of :mod:`sitl.gps`, attitude and body rates, tilt-servo angles and rates,
load angles and rates (the cable's direction while it is slack), each with its
own configurable noise. It spawns landed (``spawn: ground``: disarmed, the load
on the ground, the cable slack) or in hover (``spawn: air``, the thesis's start).
"""

from __future__ import annotations

import math

import numpy as np

from dynamics.config import ParamError
from dynamics.contact import GROUND_Z, check_contact_substep
from dynamics.equilibrium import hover_equilibrium
from dynamics.integrate import Plant
from dynamics.jit import entry_on_first_call
from dynamics.kinematics import readings_into
from dynamics.model import TiltrotorModel
from dynamics.params import VehicleParams
from dynamics.state import State
from dynamics.tether import FreeLoadVehicle

from mavlink_contract.geodesy import isa_pressure_hpa
from mavlink_contract.sim_link import N_READINGS, READING_PARTS, SensorFrame

from .config import SitlConfig
from .gps import DgpsEmulator, SensorParams

#: readings_into at SitlVehicle.sensors' one call site (the plant's state and a new vector)
_readings_into = entry_on_first_call(readings_into, globals(), "_readings_into")


def _noise_layout(c: SitlConfig) -> tuple[np.ndarray, np.ndarray | None]:
    """Which readings (:func:`dynamics.kinematics.readings_into`: eta, body rates, alpha, alpha_dot, gamma,
    gamma_dot) get white noise and their sigmas (None: no noise at all)."""
    sigmas = (c.attitude_sigma_rad, c.gyro_sigma_rad_s, c.servo_sigma_rad, c.servo_rate_sigma_rad_s,
              c.load_sigma_rad, c.load_rate_sigma_rad_s)          # in READING_PARTS' order
    groups = [(part, s) for part, s in zip(READING_PARTS, sigmas) if s > 0]
    at = [i for part, _ in groups for i in range(part.start, part.stop)]
    sig = [s for part, s in groups for _ in range(part.start, part.stop)]
    return np.array(at, dtype=int), (np.array(sig) if sig else None)


def _tether_columns(tension: float, p4, taut: bool, on_ground: bool) -> np.ndarray:
    """flightlog.log.TETHER_COLUMNS: tension, taut, load x y z (``_LOAD_COLUMNS``), on_ground."""
    row = np.empty(6)
    row[0], row[1], row[5] = tension, taut, on_ground
    row[_LOAD_COLUMNS] = p4
    return row


_LOAD_COLUMNS = slice(2, 5)


def _with_initial(x0: np.ndarray, spawn: np.ndarray, initial: dict[int, float] | None) -> np.ndarray:
    """``x0`` with ``initial`` values set: positions (indices 0-2) relative to ``spawn``, the rest absolute."""
    x = x0.copy()
    for i, v in (initial or {}).items():
        x[i] = spawn[i] + v if i < 3 else v
    return x


class SitlVehicle:
    """Plant + sensors + disturbance profile.

    Parameters
    ----------
    params : VehicleParams
        True parameters of the plant.
    config : SitlConfig
    sensors : SensorParams
        DGPS figures and home (``params/sensors.yaml``).
    seed : int
        Seeds the DGPS and every sensor noise.
    disturbance : callable t -> 10-vector, optional
        Generalized disturbance force (e.g. a scenario's step profile).
    initial : mapping of state index -> value, optional
        Initial values on top of the spawn hover; positions (indices 0-2) are
        relative to the spawn point, everything else absolute.
    inverted : bool
        Spawn with the load balanced above the vehicle (the PENDULUM case, 4.85).
    """

    def __init__(self, params: VehicleParams, config: SitlConfig, sensors: SensorParams, seed: int = 0,
                 disturbance=None, initial: dict[int, float] | None = None, inverted: bool = False):
        self.params = params
        self.config = config
        self.model = TiltrotorModel(params)
        substep = min(config.substep, 1.0 / config.rate_hz)
        if config.spawn == "air":
            eq = hover_equilibrium(self.model, inverted=inverted, position=(0.0, 0.0, config.spawn_altitude_m))
            self.equilibrium = eq
            self.spawn_position = eq.q[:3].copy()
            self.initial_input = eq.u.copy()
            self.plant = Plant(self.model, State(_with_initial(eq.x, self.spawn_position, initial)),
                               substep=substep, ground=True)
        else:
            self.equilibrium = hover_equilibrium(self.model, position=(0.0, 0.0, 0.0))
            self.plant = self._landed_plant(substep, initial)
            self.spawn_position = self.plant.state.x[:3].copy()
            self.initial_input = np.zeros(4)
        vehicle_only = (self.plant.free or FreeLoadVehicle(params)).mass_matrix(np.zeros(8))[:6, :6]
        self.contact_substep_limit = check_contact_substep(params, vehicle_only, substep,
                                                           "params/vehicle.yaml (with sitl.substep)")
        self.plant.reset_actuators(self.initial_input)
        self.gps = DgpsEmulator(sensors, seed=seed)
        self._rng = np.random.default_rng(np.random.SeedSequence([seed, 7]))
        self._baro_rng = np.random.default_rng(np.random.SeedSequence([seed, 11]))   # its own: the others unchanged
        self._baro_sigma = sensors.baro_sigma3_m / 3.0
        self._baro_block: list[float] = []       # the next draws, last first
        self._noise_at, self._noise_sigma = _noise_layout(config)
        self._noise_block: list[np.ndarray] = []     # the next frames' reading noise, last first
        self._home_alt = sensors.home_alt_m
        self.disturbance = disturbance
        self.t = 0.0
        self.k = 0
        self.u = np.zeros(4)
        self._dt = 1.0 / config.rate_hz          # config is frozen
        self._no_disturbance = np.zeros(10)      # the generalized disturbance without a profile (never written)
        self.d = self._no_disturbance
        self.crash_reason = ""
        self.touchdowns: list[tuple[float, float]] = []    # (t, downward speed m/s) of each gear point's touchdown
        self.landings: list[tuple[float, float]] = []      # (t, the body's downward speed m/s) at each first touch

    def _landed_plant(self, substep: float, initial) -> Plant:
        """At rest on the gear at home (static sink included), the load on the ground beside the hinge, slack."""
        p = self.params
        if p.tether != "cable":
            raise ParamError("params/sitl.yaml", "spawn", "spawn: ground needs vehicle.tether: cable "
                                                         "(a rigid rod cannot lie slack; use spawn: air with the rod)")
        gear = np.array(p.gear_points)
        sink = (p.m1 + p.m2 + p.m3) * p.g / (len(gear) * p.ground_stiffness)
        x = np.zeros(20)
        x[2] = GROUND_Z - float(gear[:, 2].min()) - sink
        x = _with_initial(x, np.array([0.0, 0.0, x[2]]), initial)
        ox, oy = self.config.spawn_load_offset_m
        p4 = np.array([x[0] + ox, x[1] + oy, GROUND_Z - p.m4 * p.g / p.load_ground_stiffness])
        if np.linalg.norm(p4 - x[:3]) >= p.l:
            raise ParamError("params/sitl.yaml", "spawn_load_offset_m",
                             f"the load {np.linalg.norm(p4 - x[:3]):.3f} m from the hinge is beyond the cable "
                             f"(l = {p.l:g} m)")
        plant = Plant(self.model, State(x), substep=substep, ground=True)
        plant.set_slack(x[:8], x[10:18], p4, np.zeros(3))
        plant.rest_on_ground()
        return plant

    @property
    def dt(self) -> float:
        """The control period (s), 1 / ``rate_hz``."""
        return self._dt

    @property
    def state(self) -> State:
        return self.plant.state

    def crashed(self) -> bool:
        """A crash: a gear point touched down faster than ``crash_touchdown_speed_m_s``, the vehicle tipped beyond
        ``crash_tilt_deg`` on the ground, or its body went below the ground. ``crash_reason`` says which."""
        return bool(self.crash_reason)

    def update(self, u: np.ndarray, tether_row: bool = False) -> np.ndarray | None:
        """Advance one control period under ``u`` (saturated) and the disturbance profile.

        With ``tether_row``, returns :meth:`tether_row` ``(u)`` at the period's start (the plant computes it with
        its step: :meth:`dynamics.integrate.Plant.update_with_tension`), else None.
        """
        plant, dt, contact = self.plant, self._dt, self.plant.contact
        self.d = self.disturbance(self.t) if self.disturbance is not None else self._no_disturbance
        sink_before = -plant.state.x.item(12)
        touching_before = contact is not None and contact.gear.touching        # on_ground(), as below
        row = None
        if tether_row:                # _tether_columns, the load's position written by the plant's step
            row = np.empty(6)
            row[1], row[5] = plant.taut, touching_before
            row[0] = plant.update_with_tension(u, dt, self.d, load=row[_LOAD_COLUMNS])[0]
        else:
            plant.update(u, dt, self.d)
        touching = contact is not None and contact.gear.touching
        if touching and not touching_before:
            self.landings.append((self.k * dt + dt, max(0.0, sink_before, -float(plant.state.x[12]))))
        self.u = plant.last_input
        self.k += 1
        self.t = self.k * dt
        if contact is not None and not self.crash_reason and (touching or contact.gear.new_touchdowns
                                                              or plant.state.x.item(2) < GROUND_Z):
            self._check_crash(touching)
        return row

    def _check_crash(self, touching: bool) -> None:
        """Set ``crash_reason`` after a period that ended ``touching`` the ground (any gear point) or not: only
        then, after new touchdowns or with the body below the ground can it be set."""
        c, x, gear = self.config, self.plant.state.x, self.plant.contact.gear
        for speed in (gear.take_touchdowns() if gear.new_touchdowns else ()):
            self.touchdowns.append((self.t, speed))
            if speed > c.crash_touchdown_speed_m_s:
                self.crash_reason = (f"touchdown at {speed:.2f} m/s (limit {c.crash_touchdown_speed_m_s:g}) "
                                     f"at t = {self.t:.2f} s, roll {math.degrees(x[3]):.1f} deg, "
                                     f"pitch {math.degrees(x[4]):.1f} deg")
                return
        if touching:
            tilt = math.degrees(math.acos(max(-1.0, min(1.0, math.cos(x[3]) * math.cos(x[4])))))
            if tilt > c.crash_tilt_deg:
                self.crash_reason = (f"tipped over: tilt {tilt:.1f} deg on the ground (limit {c.crash_tilt_deg:g}) "
                                     f"at t = {self.t:.2f} s")
                return
        if x[2] < GROUND_Z:
            self.crash_reason = f"body below the ground (z = {x[2]:.3f} m) at t = {self.t:.2f} s"

    def tether_row(self, u: np.ndarray) -> np.ndarray:
        """The log's cable and ground columns (flightlog.log.TETHER_COLUMNS) at t_k under the input ``u`` held next:
        tension, taut, load x y z, on_ground."""
        return _tether_columns(*self.plant.tension_and_load(u), self.plant.taut, self.on_ground())

    def at_rest_on_ground(self, speed: float = 0.01) -> bool:
        """On the gear with every gear point touching and the body slower than ``speed`` (m/s)."""
        c = self.plant.contact
        return (c is not None and all(a is not None for a in c.gear.anchor)
                and float(np.linalg.norm(self.plant.state.x[10:13])) < speed)

    def on_ground(self) -> bool:
        """Whether any gear point touches the ground (the SITL's truth; never sent as a flag)."""
        return self.plant.contact is not None and self.plant.contact.any_gear_touching()

    _DRAW_BLOCK = 256     # frames whose noise is drawn at once: a stream's draws do not depend on how many are asked

    def _baro_draw(self) -> float:
        """The barometer's next noise draw: the stream of one ``normal`` per reading, drawn in blocks."""
        if not self._baro_block:
            self._baro_block = self._baro_rng.normal(0.0, self._baro_sigma, self._DRAW_BLOCK).tolist()[::-1]
        return self._baro_block.pop()

    def _noise_draw(self) -> np.ndarray:
        """The next frame's reading noise: the stream of one ``normal(0, sigmas)`` per frame, drawn in blocks."""
        if not self._noise_block:
            block = self._rng.normal(0.0, self._noise_sigma, (self._DRAW_BLOCK, len(self._noise_sigma)))
            self._noise_block = list(block[::-1])
        return self._noise_block.pop()

    def sensors(self, truth: bool = True) -> SensorFrame:
        """Readings at the current time t_k (noise drawn per reading, seeded), with the true state if ``truth``."""
        x = self.plant.state.x
        v = np.empty(N_READINGS)
        _readings_into(x, v)            # eta, body rates omega_B = W_eta eta_dot (2.39), alpha, alpha_dot, gamma, gamma_dot
        fixes = self.gps.sample_state(self.t, x)
        if self._noise_sigma is not None:                     # one draw, in reading order (as one per reading)
            v[self._noise_at] += self._noise_draw()
        alt = self._home_alt + x.item(2) + (self._baro_draw() if self._baro_sigma > 0 else 0.0)
        # the true state itself: the plant's step replaces it, never writes into it
        return SensorFrame(self.t, v, fixes, x if truth else None, isa_pressure_hpa(alt))
