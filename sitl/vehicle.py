"""The simulated vehicle: one ``update(u, dt)`` advancing the plant and one ``sensors()``.

As ArduPilot's SIM_Aircraft: the plant (true, possibly perturbed parameters)
integrates under the held, saturated input and the scenario's disturbance
force; the sensors are the 10 Hz DGPS of :mod:`sitl.gps`, attitude and body
rates, tilt-servo angles and rates, load angles and rates, each with its own
configurable noise.
"""

from __future__ import annotations

import numpy as np

from dynamics.equilibrium import hover_equilibrium
from dynamics.integrate import Plant
from dynamics.kinematics import euler_rate_matrix
from dynamics.model import TiltrotorModel
from dynamics.params import VehicleParams
from dynamics.state import State

from mavlink_contract.sim_link import SensorFrame

from .config import SitlConfig
from .gps import DgpsEmulator, SensorParams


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
        eq = hover_equilibrium(self.model, inverted=inverted,
                               position=(0.0, 0.0, config.spawn_altitude_m))
        self.equilibrium = eq
        self.spawn_position = eq.q[:3].copy()
        x0 = eq.x.copy()
        for i, v in (initial or {}).items():
            x0[i] = self.spawn_position[i] + v if i < 3 else v
        self.plant = Plant(self.model, State(x0), substep=min(config.substep, 1.0 / config.rate_hz))
        self.gps = DgpsEmulator(sensors, seed=seed)
        self._rng = np.random.default_rng(np.random.SeedSequence([seed, 7]))
        self.disturbance = disturbance
        self.t = 0.0
        self.k = 0
        self.u = np.zeros(4)
        self.d = np.zeros(10)

    @property
    def dt(self) -> float:
        return 1.0 / self.config.rate_hz

    @property
    def state(self) -> State:
        return self.plant.state

    def crashed(self) -> bool:
        """z below the ground (home altitude): a crash."""
        return bool(self.plant.state.x[2] < 0.0)

    def update(self, u: np.ndarray) -> None:
        """Advance one control period under ``u`` (saturated) and the disturbance profile."""
        self.d = self.disturbance(self.t) if self.disturbance is not None else np.zeros(10)
        self.plant.update(u, self.dt, self.d)
        self.u = self.plant.last_input
        self.k += 1
        self.t = self.k * self.dt

    def sensors(self, truth: bool = True) -> SensorFrame:
        """Readings at the current time t_k (noise drawn per reading, seeded), with the true state if ``truth``."""
        x = self.plant.state.x
        c, r = self.config, self._rng

        def noisy(v, sigma):
            return v + r.normal(0.0, sigma, np.shape(v)) if sigma > 0 else np.array(v, dtype=float)

        omega = euler_rate_matrix(x[3], x[4]) @ x[13:16]
        fixes = self.gps.sample(self.t, x[0:3], x[10:13])
        return SensorFrame(t=self.t, eta=noisy(x[3:6], c.attitude_sigma_rad),
                            omega_body=noisy(omega, c.gyro_sigma_rad_s),
                            alpha=noisy(x[6:8], c.servo_sigma_rad), alpha_dot=noisy(x[16:18], c.servo_rate_sigma_rad_s),
                            gamma=noisy(x[8:10], c.load_sigma_rad), gamma_dot=noisy(x[18:20], c.load_rate_sigma_rad_s),
                            fixes=tuple(fixes), truth=x.copy() if truth else None)
