"""The offline runner: the SITL's vehicle and the autopilot's core in one process, frames through the codec.

One control period is exactly what the lockstep pair does, without sockets or
threads (:func:`fly`): the SITL endpoint encodes its sensor frame, whose payloads
are parsed by the autopilot endpoint, whose answer (reference, estimate,
HIL_ACTUATOR_CONTROLS) is encoded and parsed back by the SITL endpoint, which
logs the row and advances the plant. The payloads go through
:class:`mavlink_contract.wire.PayloadLink`: the messages the pair's decoder
parses from the packets, without the header and CRC only a socket needs. So ``tiltrotor sim`` of a mission and
``tiltrotor launch --lockstep`` of the same mission, seed and duration write
the same flight log.

A scenario (``params/scenarios``) sets up both ends: the plant's parameters,
uncertainty draw, initial state, load equilibrium and disturbance profile on
the vehicle; the law, gain set, estimator, rate and reference trajectory on
the autopilot core. The runner stops a flight that diverges (position error,
attitude, velocity bounds, non-finite state, a failing law, a crash) and
reports why in an :class:`ExitStatus`, never a crash or a hang.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from autopilot.control.law import is_builtin
from autopilot.control.linear import LINEAR_MODES
from autopilot.core import Autopilot
from autopilot.endpoint import AutopilotEndpoint
from autopilot.estimation.force_noise import ForceNoise
from configuration import Configuration, data_path, load_config, split_set
from dynamics.config import ParamError, params_path
from dynamics.jit import entry_on_first_call
from dynamics.kinematics import COORDINATE_NAMES
from dynamics.model import TiltrotorModel
from dynamics.params import VehicleParams
from flightlog.log import FlightLog
from mavlink_contract.mission import MissionItem
from mavlink_contract.modes import FlightMode, LandedState
from mavlink_contract.sim_link import SITL_COMPID, SITL_SYSID, WireCodec
from mavlink_contract.wire import PayloadLink
from sitl.endpoint import SitlEndpoint
from sitl.vehicle import SitlVehicle

from . import metrics
from .bounds import POSITION_BOUND, RATE_BOUND, TILT_BOUND, inside_bounds
from .log_block import COLUMNS, DIST_AT, EST_AT, PSI_AT, REF_AT, TETHER_AT, U_AT, X_AT
from .scenario import Scenario, build_reference, load_scenario


class ExitStatus(enum.Enum):
    COMPLETED = "completed"
    DIVERGED = "diverged"
    NONFINITE = "nonfinite"


@dataclass
class RunResult:
    """A flight: its log (one row per control period, as the SITL writes it) and its scores."""

    scenario: str
    controller: str
    seed: int
    rate_hz: float
    status: ExitStatus
    reason: str
    log: FlightLog
    gamma_eq: np.ndarray
    estimator: str = "truth"
    scores: dict = field(default_factory=dict)
    law: object = field(default=None, repr=False)     # the law the autopilot flew (for inspection)

    @property
    def stable(self) -> bool:
        return self.status is ExitStatus.COMPLETED

    @property
    def t_end(self) -> float:
        return float(self.log.t[-1])

    def summary(self) -> dict:
        """The JSON object of ``tiltrotor sim --json``."""
        out = {"scenario": self.scenario, "controller": self.controller, "estimator": self.estimator,
               "seed": self.seed, "rate_hz": self.rate_hz, **self.scores, "stable": self.stable,
               "status": self.status.value, "t_end": round(self.t_end, 6)}
        if not self.stable:
            out["reason"] = self.reason
        return out


# ---------------------------------------------------------------------------- the loop

class LogRecorder:
    """Rows of the SITL's log kept in memory, in blocks (and optionally written on through ``tee``).

    A row is t, x (20), u (4), reference position (3) and yaw, disturbance (3), estimate position (3, NaN
    when none) and the tether columns (6, NaN when none): :data:`~sim.log_block.COLUMNS` values. A row's values
    are kept as given and copied into the table a block at a time, every :attr:`BLOCK_ROWS` rows and when the
    table is read: one numpy assignment per column group, the same bits as a copy per row at a fraction of its
    cost. So a row's arrays must not be written into after :meth:`write` (the runner's never are: the plant's
    step, the decoded answer and the tether row are new arrays every period).
    """

    BLOCK_ROWS = 1024

    def __init__(self, tee=None):
        self.tee = tee
        self._blocks: list[np.ndarray] = []
        self._rows: list[tuple] = []          # the rows not yet in a block
        self.has_tether = False

    def write(self, t, x, u, ref_pos, ref_psi, d, est_pos=None, tether=None) -> None:
        """Keep one row (ValueError for a value whose length does not fit its columns)."""
        if (len(x) != 20 or len(u) != 4 or len(ref_pos) != 3 or len(d) != 3
                or (est_pos is not None and len(est_pos) != 3) or (tether is not None and len(tether) != 6)):
            raise ValueError("a log row holds x (20), u (4), the reference position (3), the disturbance (3), the "
                             "estimate position (3) and the tether columns (6)")
        rows = self._rows
        rows.append((t, x, u, ref_pos, ref_psi, d, est_pos, tether))
        if tether is not None:
            self.has_tether = True
        if len(rows) == self.BLOCK_ROWS:
            self._store_block()
        if self.tee is not None:
            self.tee.write(t, x, u, ref_pos, ref_psi, d, est_pos=est_pos, tether=tether)

    def _store_block(self) -> None:
        """The kept rows as one block of the table."""
        rows, self._rows = self._rows, []
        block = np.full((len(rows), COLUMNS), np.nan)
        t, x, u, ref_pos, ref_psi, d, est_pos, tether = zip(*rows)
        block[:, 0], block[:, PSI_AT] = t, ref_psi
        for values, at, end in ((x, X_AT, U_AT), (u, U_AT, REF_AT), (ref_pos, REF_AT, PSI_AT), (d, DIST_AT, EST_AT)):
            block[:, at:end] = np.concatenate(values).reshape(len(rows), end - at)   # cheaper than the sequence
        _put_given(block[:, EST_AT:TETHER_AT], est_pos)
        _put_given(block[:, TETHER_AT:COLUMNS], tether)
        self._blocks.append(block)

    def table(self) -> np.ndarray:
        """Every row so far, shape (rows, :data:`~sim.log_block.COLUMNS`)."""
        if self._rows:
            self._store_block()
        if not self._blocks:
            return np.zeros((0, COLUMNS))
        return np.concatenate(self._blocks)

    def close(self) -> None:
        if self.tee is not None:
            self.tee.close()


_NONE = type(None)


def _put_given(columns: np.ndarray, values: tuple) -> None:
    """``columns[i] = values[i]`` for every value that is not None (those rows stay NaN), all of them in one copy of
    their values joined (cheaper than numpy's assignment of the sequence)."""
    if _NONE not in set(map(type, values)):
        columns[:] = np.concatenate(values).reshape(columns.shape)
        return
    given = [i for i, v in enumerate(values) if v is not None]
    if given:
        columns[given] = np.concatenate([values[i] for i in given]).reshape(len(given), columns.shape[1])


@dataclass
class Flight:
    """The two ends of one in-process flight and what the runner records beside the SITL's log."""

    sitl: SitlEndpoint
    autopilot: AutopilotEndpoint
    recorder: LogRecorder
    sitl_link: PayloadLink
    autopilot_link: PayloadLink
    est_dist: list = field(default_factory=list)
    est_dist_mean: list = field(default_factory=list)
    #: every message of the link as an object, as the pair's ends decode them; else (the default) the frame's and
    #: the answer's values as received (``SensorFrameDecoder.received``, ``sim_link.received_answer``), the same bits
    through_messages: bool = False
    #: whether the autopilot flies a filter (then its disturbance estimate is recorded each period)
    filtered: bool = field(init=False)

    def __post_init__(self):
        self.filtered = self.autopilot.ap.estimator.kind != "truth"


_NO_ESTIMATE = np.full(3, np.nan)       # the disturbance estimate of a period without a filter (never written to)


def control_period(flight: Flight) -> np.ndarray | None:
    """Frame k out, answer in, as the lockstep pair: returns the command for [t_k, t_k+1) (None: no answer).

    The DGPS fixes go as messages; the rest of the frame and the answer as their values at wire precision
    (``flight.through_messages``: every message, the same bits).
    """
    if flight.through_messages:
        return _period_through_messages(flight)
    ap_end, sitl_end = flight.autopilot, flight.sitl
    frame = sitl_end.sensor_frame()
    if frame.fixes:
        for msg in sitl_end.fix_messages(frame, flight.sitl_link.messages):
            ap_end.feed(msg)
    frame = ap_end.receive(frame)
    if frame is None:
        return None
    answer = ap_end.answer_values(frame)
    if flight.filtered:
        _record_estimate(flight)
    t, u = sitl_end.receive(answer)
    return u if abs(t - sitl_end.v.t) < 0.5e-6 else None


def _period_through_messages(flight: Flight) -> np.ndarray | None:
    """:func:`control_period` with every message of the frame and the answer delivered as an object."""
    ap_end, sitl_end = flight.autopilot, flight.sitl
    answer = None
    for msg in sitl_end.frame_messages(flight.sitl_link.messages):      # = sitl_link.deliver(frame_messages())
        frame = ap_end.feed(msg)
        if frame is not None:
            answer = ap_end.answer(frame, flight.autopilot_link.messages)
    if answer is None:
        return None
    if flight.filtered:
        _record_estimate(flight)
    u = None
    for msg in answer:
        r = sitl_end.absorb(msg)
        if r is not None and abs(r[0] - sitl_end.v.t) < 0.5e-6:
            u = r[1]
    return u


def _record_estimate(flight: Flight) -> None:
    """The runner's columns beside the log: the filter's disturbance estimate and its mean (NaN without one)."""
    est = flight.autopilot.ap.estimator.last
    flight.est_dist.append(est.disturbance if est is not None else _NO_ESTIMATE)
    flight.est_dist_mean.append(est.disturbance_mean if est is not None else _NO_ESTIMATE)


def divergence(x: np.ndarray, ref_pos: np.ndarray, t: float) -> tuple[ExitStatus, str] | None:
    """Why the flight at state ``x`` (reference ``ref_pos``) must stop, or None."""
    if type(x) is np.ndarray and type(ref_pos) is np.ndarray and inside_bounds(x, ref_pos):
        return None                        # the usual case, in one compiled call
    v = x.tolist() if type(x) is np.ndarray else list(x)
    r = ref_pos.tolist() if type(ref_pos) is np.ndarray else ref_pos
    err = max(abs(v[0] - r[0]), abs(v[1] - r[1]), abs(v[2] - r[2]))
    if (math.isfinite(sum(v)) and -RATE_BOUND < min(v) and max(v) < RATE_BOUND and err <= POSITION_BOUND
            and -TILT_BOUND <= v[3] <= TILT_BOUND and -TILT_BOUND <= v[4] <= TILT_BOUND):
        return None                        # a reference not yet finite, or a state that is not an array
    if not all(map(math.isfinite, v)):
        return ExitStatus.NONFINITE, f"non-finite state at t = {t:.2f} s"
    if err > POSITION_BOUND:               # NaN before the first reference: no error yet
        return ExitStatus.DIVERGED, f"position error {err:.1f} m at t = {t:.2f} s"
    if max(abs(v[3]), abs(v[4])) > TILT_BOUND:
        return ExitStatus.DIVERGED, f"attitude beyond {TILT_BOUND:.1f} rad at t = {t:.2f} s"
    if max(map(abs, v[10:])) > RATE_BOUND:
        return ExitStatus.DIVERGED, f"velocity beyond {RATE_BOUND:.0f} at t = {t:.2f} s"
    return None


#: inside_bounds at fly's one call site: the plant's state and the reference position the SITL decoded (float vectors
#: of their own), the usual period's check of divergence in one call
_inside_bounds = entry_on_first_call(inside_bounds, globals(), "_inside_bounds")


class Pilot:
    """The ground station's part of the flight cycle from a landed start, as ``tiltrotor launch`` flies it.

    Each period: arm once the pre-arm checks pass, then start the mission (it takes off first) or take
    off; return to launch once the mission is complete (the vehicle holds); done when the vehicle has
    landed and disarmed itself. The launch's :class:`tiltrotor.launch_cmd.Cycle` does the same over
    MAVLink, its commands arriving a few periods later.
    """

    def __init__(self, ap: Autopilot, has_mission: bool):
        self.ap, self.has_mission = ap, has_mission
        self.state = "arming"

    def __call__(self) -> bool:
        """One period's look; True when the cycle has ended."""
        ap = self.ap
        if self.state == "arming":
            if ap.landed_state == LandedState.ON_GROUND and not ap.prearm_failures() and ap.arm(False):
                ok = ap.start_mission(0, len(ap.mission) - 1) if self.has_mission else ap.takeoff(float("nan"))
                self.state = "flying" if ok else "refused"
        elif self.state == "flying" and self.has_mission and ap.flight_mode == FlightMode.HOLD:
            if ap.return_to_launch():
                self.state = "returning"
        elif self.state in ("flying", "returning") and not ap.armed:
            self.state = "done"
            return True
        return False


def fly(flight: Flight, duration: float, progress: Callable[[float], None] | None = None,
        arm_at: float | None = None, disarm_at: float | None = None,
        pilot: Callable[[], bool] | None = None) -> tuple[ExitStatus, str]:
    """Fly ``duration`` simulated seconds; the SITL's log gets one row per period and a final one.

    ``arm_at`` / ``disarm_at``: when the autopilot is armed and disarmed (motors off), as a pilot
    arms on the ground before a take-off and disarms after a landing. ``pilot()`` is called before
    each period; the flight ends early when it returns True (:class:`Pilot`: landed and disarmed).
    """
    v, ap = flight.sitl.v, flight.autopilot.ap
    n = int(round(duration / v.dt))
    status = (ExitStatus.COMPLETED, "")
    for k in range(n):
        if pilot is not None and pilot():
            break
        if arm_at is not None and v.t >= arm_at - 1e-9:
            ap.arm(force=False)
            arm_at = None
        if disarm_at is not None and v.t >= disarm_at - 1e-9 and ap.armed:
            ap.disarm(force=True)
        u = control_period(flight)
        if ap.law_error:
            status = (ExitStatus.NONFINITE, f"controller failed at t = {v.t:.2f} s: {ap.law_error}")
            break
        if u is None:
            status = (ExitStatus.NONFINITE, f"no answer to the frame at t = {v.t:.2f} s")
            break
        x = v.state.x
        stop = None if _inside_bounds(x, flight.sitl.ref_pos) else divergence(x, flight.sitl.ref_pos, v.t)
        if stop is not None:
            status = stop
            break
        flight.sitl.advance(u)
        if v.crashed():
            status = (ExitStatus.DIVERGED, f"crashed: {v.crash_reason}")
            break
        if progress is not None and k % 50 == 0:
            progress(v.t)
    flight.sitl.log_row()
    flight.recorder.close()
    if progress is not None:
        progress(duration)
    return status


# ---------------------------------------------------------------------------- setting up both ends

def default_gain_file(law: str) -> str:
    """The gain file a linear law flies offline by default: its thesis-region design for the 100 Hz sampled loop."""
    return str(params_path(f"gains_{law}.yaml"))


@dataclass
class FlightPlan:
    """Everything both ends are built from (the inputs of one offline flight).

    ``config`` is the effective configuration (``--set`` namespaced as everywhere);
    the plant flies ``true_params``, the autopilot the nominal ``config.vehicle``.
    """

    config: Configuration
    true_params: VehicleParams
    seed: int = 0
    law: str | None = None
    disturbance: Callable | None = None
    initial: dict[int, float] = field(default_factory=dict)
    inverted: bool = False
    force_noise: bool = False


def plan_config(overrides, scenario=None, **settings) -> Configuration:
    """The configuration of an offline flight: ``--set`` items plus the runner's own ``settings``.

    ``settings`` are namespaced keys (``autopilot.law``, ``sitl.rate_hz``, ...) that the
    runner's arguments set; an explicit ``--set`` of the same key wins. The control rate
    sets both ``autopilot.rate_hz`` and the SITL's frame rate.
    """
    per = split_set(overrides, command="sim")
    for dotted, value in settings.items():
        ns, key = dotted.split(".", 1)
        if value is not None:
            per[ns].setdefault(key, value)
    if "rate_hz" in per["autopilot"]:
        per["sitl"].setdefault("rate_hz", per["autopilot"]["rate_hz"])
    return load_config(per, command="sim", scenario=scenario)


def draw_plant(config: Configuration, seed: int) -> VehicleParams:
    """The true parameters: nominal, or drawn within +-``sitl.uncertainty`` with the run's seed."""
    u = config.sitl.uncertainty
    return config.vehicle.perturbed(u, np.random.default_rng(seed)) if u > 0 else config.vehicle


def build_flight(plan: FlightPlan) -> Flight:
    """The SITL endpoint (true plant, sensors) and the autopilot endpoint (nominal model) of ``plan``."""
    conf = plan.config
    vehicle = SitlVehicle(plan.true_params, conf.sitl, conf.gps, seed=plan.seed, disturbance=plan.disturbance,
                          initial=plan.initial, inverted=plan.inverted)
    recorder = LogRecorder()
    sitl_link = PayloadLink(SITL_SYSID, SITL_COMPID)
    ap_link = PayloadLink(conf.autopilot.sysid, conf.autopilot.compid)
    noise = ForceNoise(conf.gps.force_sigma3_n, seed=plan.seed).sample if plan.force_noise else None
    ap = Autopilot(conf.autopilot, TiltrotorModel(conf.vehicle), conf.gps.home, force_noise=noise,
                   estimator_params=conf.estimator, controllers=conf.controllers, law=plan.law)
    return Flight(SitlEndpoint(vehicle, recorder), AutopilotEndpoint(ap), recorder,
                  sitl_link, ap_link)


def flight_log(flight: Flight, meta: dict) -> FlightLog:
    """The recorded rows as a :class:`FlightLog` (with the autopilot's disturbance estimate beside them)."""
    rows = flight.recorder.table()
    m = len(rows)
    d_est = np.full((m, 3), np.nan)
    k = min(m, len(flight.est_dist))
    if k:
        d_est[:k] = np.array(flight.est_dist[:k])
    filtered = flight.filtered
    return FlightLog(t=rows[:, 0].copy(), x=rows[:, X_AT:U_AT].copy(), u=rows[:, U_AT:REF_AT].copy(),
                     ref_pos=rows[:, REF_AT:PSI_AT].copy(), ref_psi=rows[:, PSI_AT].copy(),
                     dist=rows[:, DIST_AT:EST_AT].copy(),
                     est_pos=rows[:, EST_AT:TETHER_AT].copy() if filtered else None,
                     est_dist=d_est if filtered else None,
                     tether=rows[:, TETHER_AT:COLUMNS].copy() if flight.recorder.has_tether else None, meta=meta)


def _initial_state(sc: Scenario) -> dict[int, float]:
    out = {}
    for k, v in sc.initial.items():
        out[10 + COORDINATE_NAMES.index(k[:-4]) if k.endswith("_dot") else COORDINATE_NAMES.index(k)] = float(v)
    return out


def gain_key(law: str) -> str:
    """The autopilot key of ``law``'s gain set: a gain file per linear mode, the cascade set otherwise."""
    return f"autopilot.{law.lower()}_gains" if law.lower() in LINEAR_MODES else "autopilot.gains"


def scenario_plan(sc: Scenario, law: str, *, seed: int, rate_hz: float | None, gains: str | None, overrides,
                  uncertainty: float | None, substep: float | None, estimator: str | None) -> FlightPlan:
    """Both ends set up for scenario ``sc``: plant draw, disturbances, initial state; law, gains, estimator."""
    estimator = estimator or sc.estimator
    builtin = is_builtin(law)
    settings = {"autopilot.rate_hz": rate_hz, "autopilot.estimator": estimator,
                "autopilot.law": law.upper() if builtin else None, "sitl.uncertainty": uncertainty,
                "sitl.substep": substep, "sitl.send_truth": estimator == "truth"}
    if law.lower() in LINEAR_MODES:
        settings[gain_key(law)] = gains or default_gain_file(law.lower())
    elif gains or sc.gains:
        settings[gain_key(law)] = gains or sc.gains
    conf = plan_config(overrides, scenario=sc, **settings)
    scale = sc.extra.get("disturbance_scale")
    disturbance = (lambda t: sc.disturbance(t, scale)) if sc.disturbances else None
    return FlightPlan(config=conf, true_params=draw_plant(conf, seed), seed=seed, law=None if builtin else law,
                      disturbance=disturbance, initial=_initial_state(sc), inverted=sc.load == "upright",
                      force_noise=conf.autopilot.estimator != "truth" and sc.force_noise)


def run_scenario(scenario: Scenario | str, controller: str | None = None, *, seed: int = 0,
                 rate_hz: float | None = None, gains: str | None = None, overrides=None,
                 uncertainty: float | None = None, substep: float | None = None, estimator: str | None = None,
                 progress: Callable[[float], None] | None = None, log_path: str | None = None,
                 view: Callable | None = None) -> RunResult:
    """Fly ``scenario`` with ``controller`` through the SITL vehicle and the autopilot core, and score it.

    Parameters
    ----------
    scenario : Scenario or name
    controller : str, optional
        A built-in law (``nlpt``, ``nlls``, ``pendulum``, ``dstable``, ``hinf``) or a plug-in
        (``package.module:Class``, ``file.py:Class``). Default: the scenario's.
    seed : int
        Seeds the parameter perturbation, the DGPS and every noise.
    rate_hz : float, optional
        Control rate (default ``autopilot.rate_hz``); the SITL's frame rate follows it.
    gains : str, optional
        Cascade gain set (``default``, ``thesis``, ``gps``) or, for a linear law, a gain file
        (default ``params/gains_<law>.yaml``, the thesis-region design).
    overrides : list of "key=value" or mapping
        ``--set`` items, namespaced as in every command (``vehicle.l=2``, ``uncertainty=0.3``).
    uncertainty : float, optional
        Fraction by which the *plant's* masses and inertias are drawn around nominal
        (``sitl.uncertainty``).
    substep : float, optional
        Plant RK4 substep, capped at the control period (``sitl.substep``).
    estimator : {"truth", "lkfui", "kf"}, optional
        Where the law's position and velocity come from (default: the scenario's). With a
        filter, the SITL's 10 Hz DGPS feeds it, and the scenario's ``force_noise`` adds the
        1 N (3 sigma) noise on the known force of section 5.5.
    log_path : str, optional
        Also write the SITL's CSV flight log here, as it is flown.
    view : callable, optional
        ``view(flight, meta, tee)`` returns a log writer that gets every row as it is flown and passes
        it on to ``tee`` (the CSV writer or None): the live 3-D view of ``--view``.
    """
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    law = controller or sc.controller
    if is_builtin(law):
        law = law.lower()
    plan = scenario_plan(sc, law, seed=seed, rate_hz=rate_hz, gains=gains, overrides=overrides,
                         uncertainty=uncertainty, substep=substep, estimator=estimator)
    conf = plan.config
    flight = build_flight(plan)
    law_name = flight.autopilot.ap.law_name
    meta = {"scenario": sc.name, "controller": law_name, "estimator": conf.autopilot.estimator, "seed": seed,
            "rate_hz": conf.autopilot.rate_hz}
    if log_path:
        flight.recorder.tee = _csv_writer(log_path, {"source": "sim", **meta})
    if view is not None:
        flight.recorder.tee = view(flight, {"source": "sim", **meta}, flight.recorder.tee)
    reference = build_reference(sc, flight.sitl.v.spawn_position)
    flight.autopilot.ap.follow_trajectory(reference)
    arm_at = sc.reference.get("arm_at")
    if arm_at is None:
        flight.autopilot.ap.arm(force=True)      # armed before the clock (a research run; airborne it would be anyway)
    disarm_at = reference.end_time if sc.reference.get("disarm_at_end") else None
    status, reason = fly(flight, sc.duration, progress, arm_at=arm_at, disarm_at=disarm_at)
    log = flight_log(flight, {**meta, "status": status.value})
    res = RunResult(scenario=sc.name, controller=law_name, seed=seed, rate_hz=conf.autopilot.rate_hz, status=status,
                    reason=reason, log=log, gamma_eq=flight.sitl.v.equilibrium.q[8:10].copy(),
                    estimator=conf.autopilot.estimator, law=flight.autopilot.ap.law())
    res.scores = score(log, flight, res.gamma_eq, sc.swing_after, plan.true_params, 1.0 / conf.autopilot.rate_hz)
    return res


def _csv_writer(path: str, meta: dict):
    from flightlog.log import CsvLogWriter

    return CsvLogWriter(path, meta=meta, est_pos=True, tether=True)


def score(log: FlightLog, flight: Flight, gamma_eq: np.ndarray, swing_after: float, true_params: VehicleParams,
          dt: float) -> dict:
    """MSE, IAVU, swing and saturation time; with a filter, its error quantiles and disturbance RMS."""
    t, x, u = log.t, log.x, log.u
    u_run = u[:-1] if len(u) > 1 else u
    out = {
        "mse": metrics.mse(t, x[:, :10], log.ref_pos, log.ref_psi),
        "iavu": metrics.iavu(u_run),
        "max_swing": metrics.max_swing(t, x[:, :10], gamma_eq, swing_after,
                                       log.load_hanging if flight.sitl.v.config.spawn == "ground" else None),
        "saturation_s": metrics.saturation_time(u_run, true_params.u_min, true_params.u_max, dt),
        "thrust_inside_limits": metrics.thrust_inside_fraction(u_run, true_params.u_min, true_params.u_max),
    }
    if log.est_pos is not None:
        d_mean = np.full((len(t), 3), np.nan)
        k = min(len(t), len(flight.est_dist_mean))
        if k:
            d_mean[:k] = np.array(flight.est_dist_mean[:k])
        out["est_err"] = metrics.estimation_quantiles(t, x[:, :3], log.est_pos, after=2.0)
        out["dist_rms"] = metrics.disturbance_rms(t, log.dist, log.est_dist, after=2.0)
        out["dist_rms_1s_mean"] = metrics.disturbance_rms(t, log.dist, d_mean, after=2.0)
        out["track_within_30cm"] = metrics.fraction_within(t, x[:, :3], log.ref_pos, 0.30, after=2.0)
    v = flight.sitl.v
    if v.config.spawn == "ground" and log.tether is not None:
        out.update(metrics.ground_cycle(t, x[:, :10], log.tether, gamma_eq, v.landings, v.touchdowns,
                                        v.plant.energy_gain_max,
                                        landed_at_end=v.at_rest_on_ground() and not flight.autopilot.ap.armed))
        out["cycle"] = metrics.flight_cycle(t, x[:, :10], x[:, 10:20], log.tether, log.ref_pos, gamma_eq,
                                            flight.autopilot.ap.cycle)
        out["cycle"]["landing_error_estimate_m"] = flight.autopilot.ap.touchdown.get("error_m", float("nan"))
    return out


# ---------------------------------------------------------------------------- missions

MISSION_EXTENSIONS = (".plan", ".waypoints", ".txt")


def is_mission_file(name: str) -> bool:
    """A mission file (QGC .plan, WPL 110, or a YAML with ``format: tiltrotor-mission``), not a scenario."""
    path = Path(name)
    if not path.is_file():
        return False
    if path.suffix.lower() in MISSION_EXTENSIONS:
        return True
    if path.suffix.lower() in (".yaml", ".yml"):
        head = path.read_text(encoding="utf-8", errors="replace")[:4000]
        return any(line.strip().startswith("format:") and "tiltrotor-mission" in line for line in head.splitlines())
    return False


def mission_items_on_wire(items, target: tuple[int, int]) -> tuple[MissionItem, ...]:
    """The items as the autopilot receives them from a ground station (MISSION_ITEM_INT, wire precision)."""
    gcs = WireCodec(255, 190)
    return tuple(MissionItem.from_msg(m) for m in gcs.unpack(gcs.pack([it.to_msg(gcs.mav, *target) for it in items])))


#: Simulated seconds a mission is flown when not told: airborne it flies until then; from the ground the cycle
#: ends when the vehicle has landed and disarmed, this being only the cap.
MISSION_DURATION_AIR_S, MISSION_DURATION_GROUND_S = 30.0, 300.0


def mission_gain_key(law: str) -> str:
    """:func:`gain_key` of a built-in ``law``; a plug-in law takes its gains from its own module."""
    if not is_builtin(law):
        raise ParamError("--gains", law, "a plug-in law takes its gains from its own module, not --gains")
    return gain_key(law)


def run_mission(mission_path: str | Path, law: str = "nlls", *, duration: float | None = None, seed: int = 0,
                estimator: str = "lkfui", overrides=None, log_path: str | None = None,
                progress: Callable[[float], None] | None = None, view: Callable | None = None,
                gains: str | None = None, rate_hz: float | None = None) -> RunResult:
    """Fly a mission file as ``tiltrotor launch --lockstep`` does.

    Airborne (``sitl.spawn: air``): uploaded and started before t = 0, so the log is the lockstep pair's,
    row for row. Landed (the default): the whole cycle of :class:`Pilot` -- armed once the pre-arm checks
    pass, the mission (taking off first), RTL, landing, disarmed -- ending when the vehicle has disarmed
    or at ``duration`` (default :data:`MISSION_DURATION_GROUND_S`; airborne :data:`MISSION_DURATION_AIR_S`).

    Both ends take their files (``params/*.yaml``) as the pair does, with the law,
    estimator and ``--set`` overrides on top; ``view`` as in :func:`run_scenario`. ``gains`` is the
    law's gain set (:func:`mission_gain_key`), ``rate_hz`` the control rate; a ``--set`` of the same
    key wins.
    """
    from ground.missionfile import load_mission

    mission = load_mission(str(data_path(mission_path)))
    builtin = is_builtin(law)
    settings = {"autopilot.law": law.upper() if builtin else None, "autopilot.estimator": estimator,
                "autopilot.rate_hz": rate_hz}
    if gains is not None:
        settings[mission_gain_key(law)] = gains
    conf = plan_config(overrides, **settings)
    plan = FlightPlan(config=conf, true_params=draw_plant(conf, seed), seed=seed, law=None if builtin else law)
    flight = build_flight(plan)
    ap = flight.autopilot.ap
    ap_cfg = conf.autopilot
    meta = {"source": "sim", "mission": str(mission_path), "controller": ap.law_name, "estimator": ap_cfg.estimator,
            "seed": seed, "rate_hz": ap_cfg.rate_hz}
    if log_path:
        flight.recorder.tee = _csv_writer(log_path, meta)
    if view is not None:
        flight.recorder.tee = view(flight, meta, flight.recorder.tee)
    ap.set_mission(mission_items_on_wire(
        [it.with_seq(i) for i, it in enumerate(mission.items)], (ap_cfg.sysid, ap_cfg.compid)))
    pilot = None
    if duration is None:
        duration = MISSION_DURATION_GROUND_S if conf.sitl.spawn == "ground" else MISSION_DURATION_AIR_S
    if conf.sitl.spawn == "ground":         # the whole cycle, as launch flies it: arm, take off, mission, RTL, land
        pilot = Pilot(ap, has_mission=True)
    elif not ap.start_mission(0, len(mission.items) - 1):   # airborne: started before t = 0, flown from the first frame
        raise ParamError(str(mission_path), None, "the autopilot refused to start the mission")
    status, reason = fly(flight, duration, progress, pilot=pilot)
    if pilot is not None and pilot.state == "refused":
        status, reason = ExitStatus.NONFINITE, "the autopilot refused to take off"
    log = flight_log(flight, {**meta, "status": status.value})
    res = RunResult(scenario=Path(mission_path).stem, controller=ap.law_name, seed=seed, rate_hz=ap_cfg.rate_hz,
                    status=status, reason=reason, log=log, gamma_eq=flight.sitl.v.equilibrium.q[8:10].copy(),
                    estimator=ap_cfg.estimator)
    res.scores = score(log, flight, res.gamma_eq, 5.0, plan.true_params, 1.0 / ap_cfg.rate_hz)
    return res
