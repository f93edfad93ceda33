"""One explicit closed-loop simulate loop: plant at its substep, controller at its rate (ZOH).

The loop ends in an :class:`ExitStatus`; a diverging run is detected and reported
(time and reason), never a crash or a hang.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from autopilot.control.cascade import MODES as CASCADE_MODES
from autopilot.control.cascade import CascadeController
from autopilot.control.gains import load_controllers
from autopilot.control.linear import LINEAR_MODES, LinearController
from dynamics.config import ParamError, parse_overrides
from dynamics.equilibrium import hover_equilibrium
from dynamics.integrate import Plant
from dynamics.kinematics import COORDINATE_NAMES, euler_rate_matrix
from dynamics.model import TiltrotorModel
from dynamics.params import VehicleParams, load_vehicle
from dynamics.state import State

from autopilot.estimation.state_estimate import StateEstimator
from sitl.gps import DgpsEmulator, ForceNoise, load_sensors

from . import metrics
from .scenario import Scenario, build_reference, load_scenario

CONTROLLERS = CASCADE_MODES + LINEAR_MODES
POSITION_BOUND = 50.0     # m from the reference: beyond it the run has diverged
TILT_BOUND = 1.5          # rad |phi| or |theta|: the vehicle has flipped
RATE_BOUND = 1e3          # rad/s or m/s on any velocity


class ExitStatus(enum.Enum):
    COMPLETED = "completed"
    DIVERGED = "diverged"
    NONFINITE = "nonfinite"


@dataclass
class RunResult:
    """A flight: samples at the control rate and its scores."""

    scenario: str
    controller: str
    seed: int
    rate_hz: float
    status: ExitStatus
    reason: str
    t_end: float
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    ref_pos: np.ndarray
    ref_psi: np.ndarray
    dist: np.ndarray
    gamma_eq: np.ndarray
    est_pos: np.ndarray | None = None
    est_dist: np.ndarray | None = None
    estimator: str = "truth"
    scores: dict = field(default_factory=dict)

    @property
    def stable(self) -> bool:
        return self.status is ExitStatus.COMPLETED

    def summary(self) -> dict:
        """The JSON object of ``tiltrotor sim --json``."""
        out = {"scenario": self.scenario, "controller": self.controller, "estimator": self.estimator,
               "seed": self.seed,
               "rate_hz": self.rate_hz, **self.scores, "stable": self.stable, "status": self.status.value,
               "t_end": round(self.t_end, 6)}
        if not self.stable:
            out["reason"] = self.reason
        return out

    def to_flightlog(self):
        """The flight as a :class:`flightlog.log.FlightLog` (CSV/NPZ, plots)."""
        from flightlog.log import FlightLog

        return FlightLog(t=self.t, x=self.x, u=self.u, ref_pos=self.ref_pos, ref_psi=self.ref_psi,
                         dist=self.dist, est_pos=self.est_pos, est_dist=self.est_dist,
                         meta={"scenario": self.scenario, "controller": self.controller, "estimator": self.estimator,
                               "seed": self.seed, "rate_hz": self.rate_hz, "status": self.status.value})


def make_controller(name: str, model: TiltrotorModel, gains_name: str | None, controller_overrides=None):
    """A controller for ``name`` built on the nominal model."""
    if name in CASCADE_MODES:
        cp = load_controllers(overrides=controller_overrides)
        return CascadeController(model, cp.gains(gains_name), name)
    if name in LINEAR_MODES:
        # for a linear law, --gains names a gain file (default params/gains_<kind>.yaml)
        return LinearController(model, name, gains_name)
    raise ParamError("--controller", name, f"unknown controller (known: {', '.join(CONTROLLERS)})")


def split_overrides(items) -> tuple[dict, dict]:
    """Split ``--set`` items into vehicle overrides and run options (``uncertainty``, ``rate``, ...)."""
    ov = parse_overrides(items)
    run_keys = {"uncertainty", "rate_hz", "substep", "gains"}
    return {k: v for k, v in ov.items() if k not in run_keys}, {k: v for k, v in ov.items() if k in run_keys}


def run_scenario(scenario: Scenario | str, controller: str | None = None, *, seed: int = 0,
                 rate_hz: float | None = None, gains: str | None = None, overrides=None,
                 uncertainty: float = 0.0, substep: float = 0.01, estimator: str | None = None,
                 progress: Callable[[float], None] | None = None) -> RunResult:
    """Fly ``scenario`` with ``controller`` against the plant and score it.

    Parameters
    ----------
    scenario : Scenario or name
    controller : {"nlpt", "nlls", "pendulum"}, optional
        Default: the scenario's.
    seed : int
        Seeds the parameter perturbation (and any noise).
    rate_hz : float, optional
        Controller rate (default: ``params/controllers.yaml``).
    gains : str, optional
        Gain set name (``default`` or ``thesis``).
    overrides : list of "key=value" or mapping
        Vehicle overrides; ``uncertainty=0.3`` is accepted here too.
    uncertainty : float
        Fraction by which the *plant's* masses and inertias are drawn around nominal.
    substep : float
        Plant RK4 substep (capped at the control period).
    estimator : {"truth", "lkfui", "kf"}, optional
        Where the controller's position and velocity come from (default: the
        scenario's). With a filter, the 10 Hz DGPS of :mod:`sitl.gps` and the
        1 N (3 sigma) noise on the known force of section 5.5 are emulated.
    """
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    vehicle_ov, run_ov = split_overrides(overrides)
    uncertainty = float(run_ov.get("uncertainty", uncertainty))
    gains = run_ov.get("gains", gains)
    rate_hz = float(run_ov.get("rate_hz", rate_hz or load_controllers().rate_hz))
    substep = float(run_ov.get("substep", substep))
    name = controller or sc.controller
    nominal: VehicleParams = load_vehicle(overrides={**sc.vehicle, **vehicle_ov})
    rng = np.random.default_rng(seed)
    true_params = nominal.perturbed(uncertainty, rng) if uncertainty > 0 else nominal
    model = TiltrotorModel(nominal)
    true_model = model if true_params is nominal else TiltrotorModel(true_params)

    upright = sc.load == "upright"
    eq_true = hover_equilibrium(true_model, inverted=upright)
    x0 = eq_true.x.copy()
    for k, v in sc.initial.items():
        if k.endswith("_dot"):
            x0[10 + COORDINATE_NAMES.index(k[:-4])] = v
        else:
            x0[COORDINATE_NAMES.index(k)] = v
    origin = eq_true.q[:3].copy() if not any(k in sc.initial for k in ("x", "y", "z")) else np.zeros(3)
    traj = build_reference(sc, origin)
    ctl = make_controller(name, model, gains or sc.gains)
    est_kind = estimator or sc.estimator
    est = StateEstimator(est_kind, nominal.beta)
    if est_kind != "truth":
        sensors = load_sensors()
        gps = DgpsEmulator(sensors, seed=seed)
        force_noise = ForceNoise.from_params(sensors, seed=seed)
        est.initialise(0.0, x0[:3], x0[10:13])     # the vehicle spawns at a known point
    dt = 1.0 / rate_hz
    plant = Plant(true_model, State(x0), substep=min(substep, dt))
    n = int(round(sc.duration * rate_hz))
    t = np.zeros(n + 1)
    X = np.zeros((n + 1, 20))
    U = np.zeros((n + 1, 4))
    RP = np.zeros((n + 1, 3))
    RPSI = np.zeros(n + 1)
    D = np.zeros((n + 1, 3))
    EST = np.full((n + 1, 3), np.nan)
    DEST = np.full((n + 1, 3), np.nan)
    DMEAN = np.full((n + 1, 3), np.nan)
    status, reason = ExitStatus.COMPLETED, ""
    k_end = n
    dist_scale = sc.extra.get("disturbance_scale")
    for k in range(n + 1):
        tk = k * dt
        ref = traj.evaluate(tk)
        x = plant.state.x
        t[k], X[k], RP[k], RPSI[k] = tk, x, ref.pos, ref.psi
        if not np.all(np.isfinite(x)):
            status, reason, k_end = ExitStatus.NONFINITE, f"non-finite state at t = {tk:.2f} s", k
            break
        err = float(np.max(np.abs(x[:3] - ref.pos)))
        if err > POSITION_BOUND or abs(x[3]) > TILT_BOUND or abs(x[4]) > TILT_BOUND \
                or np.max(np.abs(x[10:])) > RATE_BOUND:
            what = ("position error %.1f m" % err if err > POSITION_BOUND else
                    "attitude beyond %.1f rad" % TILT_BOUND if max(abs(x[3]), abs(x[4])) > TILT_BOUND else
                    "velocity beyond %.0f" % RATE_BOUND)
            status, reason, k_end = ExitStatus.DIVERGED, f"{what} at t = {tk:.2f} s", k
            break
        if k == n:
            break
        if est_kind == "truth":
            x_hat = x
        else:
            omega = euler_rate_matrix(x[3], x[4]) @ x[13:16]
            fixes = gps.sample(tk, x[:3], x[10:13])
            thrust = U[k - 1, :2] if k > 0 else ctl.state.thrust
            x_hat = est.update(tk, x[3:6], omega, x[6:8], x[16:18], x[8:10], x[18:20], fixes, thrust,
                               force_noise=force_noise.sample if sc.force_noise else None)
            EST[k], DEST[k], DMEAN[k] = x_hat[:3], est.last.disturbance, est.last.disturbance_mean
        try:
            u = ctl.step(x_hat, ref, dt)
        except (np.linalg.LinAlgError, ValueError, ZeroDivisionError) as exc:
            status, reason, k_end = ExitStatus.NONFINITE, f"controller failed at t = {tk:.2f} s: {exc}", k
            break
        U[k] = plant.model.params.saturate(u)
        d = sc.disturbance(tk, dist_scale)
        D[k] = d[:3]
        plant.update(u, dt, d)
        if progress is not None and k % 50 == 0:
            progress(tk)
    m = k_end + 1
    t, X, U, RP, RPSI, D, EST, DEST = t[:m], X[:m], U[:m], RP[:m], RPSI[:m], D[:m], EST[:m], DEST[:m]
    if m > 1:
        U[-1] = U[-2]
    res = RunResult(scenario=sc.name, controller=name, seed=seed, rate_hz=rate_hz, status=status, reason=reason,
                    t_end=float(t[-1]), t=t, x=X, u=U, ref_pos=RP, ref_psi=RPSI, dist=D,
                    gamma_eq=eq_true.q[8:10].copy(), est_pos=None if est_kind == "truth" else EST,
                    est_dist=None if est_kind == "truth" else DEST, estimator=est_kind)
    res.scores = {
        "mse": metrics.mse(t, X[:, :10], RP, RPSI),
        "iavu": metrics.iavu(U[:-1] if m > 1 else U),
        "max_swing": metrics.max_swing(t, X[:, :10], res.gamma_eq, sc.swing_after),
        "saturation_s": metrics.saturation_time(U[:-1] if m > 1 else U, true_params.u_min, true_params.u_max, dt),
    }
    if est_kind != "truth":
        res.scores["est_err"] = metrics.estimation_quantiles(t, X[:, :3], EST, after=2.0)
        res.scores["dist_rms"] = metrics.disturbance_rms(t, D, DEST, after=2.0)
        res.scores["dist_rms_1s_mean"] = metrics.disturbance_rms(t, D, DMEAN[:m], after=2.0)
        res.scores["track_within_30cm"] = metrics.fraction_within(t, X[:, :3], RP, 0.30, after=2.0)
    if progress is not None:
        progress(sc.duration)
    return res
