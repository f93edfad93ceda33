"""Position and velocity estimation with unknown inputs (thesis chapter 5).

Two filters on the translational point-mass model (5.5)-(5.8):

* :class:`Lkfui`, the gain-constrained Kalman filter of Teixeira et al. (2008)
  as used in the thesis: prediction (5.11)-(5.12), correction (5.13) with the
  constrained gain (5.29)-(5.33), covariance (5.24)-(5.27), disturbance
  estimate (5.36) and inter-sample prediction at the controller rate (5.37);
* :class:`ClassicKf`, the classic Kalman filter on the same model: the same
  gain formula without a constraint, ``L_k = K_k`` (5.32), and no disturbance.

Model
-----
State ``x = [p; v]`` (world ENU, m and m/s), ``C = I_6``. The translational
dynamics is ``m xi_dd = T^I + d - m g e_z``: ``T^I = R_IB (F_R^B + F_L^B)``
(2.55) is the known thrust (see :func:`known_force_enu`), ``d`` the unknown
disturbance force and gravity is part of the known input, so the filter's
known input is ``u = T^I - m g e_z`` (section 5.3: "the gravity force can be
grouped with the UAV vertical thrust"). ``m`` is the total mass
``m1 + ... + m4``.

Matrices used, and why
----------------------
For an interval ``Delta`` (``tau_s`` between controller steps, ``T_s`` between
fixes) the exact zero-order-hold discretisation of (5.5) is

    A(Delta) = [[I, Delta I], [0, I]],   B(Delta) = G(Delta) = [[Delta^2/(2m) I], [Delta/m I]],

which is (5.7) for ``Delta = tau_s``; ``A(h tau_s) = A^h = A_Ts`` and
``sum_j A^j G = G(T_s) = Gbar`` (5.8)-(5.10).

* Prediction (5.11) and (5.37) are propagated step by step with ``A(tau_s)``,
  ``B(tau_s)``, ``G(tau_s)`` (any step length works: the closed form is used
  with the actual ``Delta``). The prior chain (5.11) carries no disturbance;
  the reported estimate is (5.37), which by linearity equals the prior chain
  plus ``Gbar(t - t_k) d_hat`` (through gaps see below).
* Covariance (5.25): ``P_k|k-1 = A(Delta) P_k-1|k-1 A(Delta)^T + (Delta/T_s) Q``
  with ``Delta`` the time since the last correction; for ``Delta = T_s`` this is
  (5.25) exactly, ``Q`` being added once per GPS period as in the thesis.
* Process noise ``Q`` (:func:`process_noise`). The unknown force's mean over a
  GPS period is the ``d`` that the constraint removes; only its variation
  within the period is process noise. Modelled as a white force of 1-sigma
  ``force_sigma_n`` per ``tau_s`` step (the known-force noise of section 5.5
  plus the model error, measured), it adds :func:`white_force_q` per period
  (``q_model: white_force``, the default). Of that ``Q`` the LKFUI sees only
  the part outside the range of ``Gbar`` (``Q + Gbar S Gbar^T`` gives the same
  gain and ``P_k|k``, because ``(I - L C) Gbar = 0``): ``diag(8.1e-8 m^2, 0)``
  per axis for 0.5 N, against the thesis's ``diag(1e-3 m^2, 2e-3 (m/s)^2)``
  (5.38) (``q_model: diag``). With that small ``Q`` the position is, in effect,
  the trapezoidal integral of the GPS velocity fixes, anchored by the position
  fixes: steady sigma 0.041 m instead of 0.124 m (:func:`steady_covariance`).
  The classic KF has no ``d``, so its ``Q`` must cover the whole unknown force:
  it always uses ``diag(q_diag)``.
* Constraint (5.15)-(5.16) and disturbance estimate (5.36): over one GPS
  interval the unknown input enters the prior error through
  ``sum_j A^j G = Gbar`` (5.8), not through the one-step ``G`` of (5.7), so
  ``E_k = C Gbar(Delta)``, ``F_k = Gbar(Delta)`` and (5.36) uses ``Gbar(Delta)``.
  Then ``(I - L_k C) Gbar = 0`` and the corrected error does not depend on
  ``d``: the estimate is unbiased under a constant (or stepwise constant)
  disturbance. The literal ``G(tau_s)`` (``g_matrix: tau_s``) is kept for
  comparison only: its column space differs from that of ``Gbar``, so it
  leaves a bias and a disturbance estimate about ``h`` times too large.
* Covariance update: (5.24) is algebraically the Joseph form
  ``(I - L C) P (I - L C)^T + L R L^T``, valid for any gain; it is evaluated in
  that form and symmetrised, which keeps ``P`` symmetric positive definite.

Timing and faulty fixes
-----------------------
:meth:`Estimator.predict` is called once per controller step with the force
applied over the step that just ended (the ``u_i-1,k`` of (5.37)), and
:meth:`Estimator.correct` whenever a fix arrives. A fix is handled by its
validity time ``t_v``:

* ``t_v`` after the last assimilated fix and not after the current time: used.
  A fix valid at the initial time itself is used with the plain Kalman gain
  (no time for the unknown input to act, the constraint is void).
  If ``t_v`` is earlier than the current time (a *late* fix), the prior at
  ``t_v`` is taken from the stored history of the prior chain, the correction
  is made at ``t_v`` and the chain is re-propagated to now (exact, by
  linearity), as if the fix had arrived on time.
* same validity time (or sequence number) as the last one: rejected
  (``"repeated"``); older than it: rejected (``"out_of_order"``); later than
  the current time: rejected (``"future"``); older than the stored history
  (``history_s``): rejected (``"too_old"``).
* a non-finite position (velocity) drops the position (velocity) rows of
  ``C``; if both are non-finite the fix is rejected (``"nan"``).

Between fixes the estimate is predicted with (5.37). Through a gap, beyond
the first ``T_s`` after the last fix, the single-fix ``d_hat`` (noisy: about
0.75 N per axis with the thesis's sensors) is replaced by its mean over the
last ``gap_disturbance_window_s`` (about 0.1 N): held over a 3 s outage the
former alone drifts about 2 m per sigma. That mean is the least-squares
constant force over the window (:func:`window_weights`): the ``n`` single-fix
``d_hat`` weighted ``6 k (n + 1 - k) / (n (n + 1) (n + 2))``, oldest first,
which is the slope of a line fitted to the running sum of the unknown-input
velocity increments. Their errors are differences of consecutive velocity-fix
errors, so a flat mean keeps only the two end fixes' noise; the fit has
``sqrt(6 n / ((n + 1)(n + 2)))`` times it (0.67 for ``n = 10``) and the same
centroid, half a window back. The status says how old the last fix
is and whether the filter is predicting through a gap. The reported
covariance does not include the uncertainty of the disturbance estimate used
in the prediction.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from dynamics.kinematics import body_thrust

FILTERS = ("lkfui", "lkf")
G_MATRICES = ("Ts", "tau_s")
Q_MODELS = ("white_force", "diag")
TIME_EPS_S = 1e-9   # s, tolerance when comparing times computed in different ways

_KEYS = ("filter", "tau_s", "gps_period_s", "g_matrix", "mass_kg", "gravity_m_s2", "q_diag",
         "q_model", "force_sigma_n", "r_diag", "p0_diag", "d0", "gap_factor", "history_s", "gap_disturbance_window_s", "baro_r_m2")

_E3 = np.array([0.0, 0.0, 1.0])
_I6 = np.eye(6)


# ---------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class LkfuiParams:
    """Validated contents of ``params/estimator.yaml`` (SI units, see that file).

    Keys, units and ranges are declared in :data:`configuration.schema.ESTIMATOR`.
    Derived values are always resolved: ``tau_s = 1 / autopilot.rate_hz``
    (never set here), and unless the file or an override sets them
    ``gps_period_s = 1 / gps.rate_hz``, ``r_diag`` from the 3-sigma figures of
    ``sensors.yaml`` (5.26), ``mass_kg`` and ``gravity_m_s2`` from ``vehicle.yaml``.
    """

    filter: str
    tau_s: float
    gps_period_s: float
    g_matrix: str
    mass_kg: float
    gravity_m_s2: float
    q_diag: tuple[float, ...]
    q_model: str
    force_sigma_n: float
    r_diag: tuple[float, ...]
    p0_diag: tuple[float, ...]
    d0: tuple[float, float, float]
    gap_factor: float
    history_s: float
    gap_disturbance_window_s: float
    baro_r_m2: float = 0.01
    source: str = dataclasses.field(default="<code>", compare=False)

    @property
    def h(self) -> int:
        """Steps per GPS period, h = T_s / tau_s (section 5.3)."""
        return int(round(self.gps_period_s / self.tau_s))

    @property
    def q_matrix(self) -> np.ndarray:
        """``Q`` (6, 6) of the filter named by ``filter``: see :func:`process_noise`."""
        return process_noise(self, self.filter)

    def as_dict(self) -> dict[str, Any]:
        """Plain mapping of every parameter (lists for vectors), without ``source``."""
        out = {k: getattr(self, k) for k in _KEYS}
        for k in ("q_diag", "r_diag", "p0_diag", "d0"):
            out[k] = list(out[k])
        return out

    def with_overrides(self, overrides: Iterable[str] | Mapping[str, Any] | None,
                       source: str = "--set") -> "LkfuiParams":
        """A copy with some keys replaced, validated like the file (``tau_s`` is not settable)."""
        from configuration.loader import revalidate

        data = revalidate("estimator", self.as_dict(), overrides, self.source, source)
        return self if data is None else LkfuiParams(**data, source=f"{self.source} + {source}")


def load_estimator(path: str | Path | None = None,
                   overrides: Iterable[str] | Mapping[str, Any] | None = None, *,
                   vehicle=None, sensors=None, autopilot=None) -> LkfuiParams:
    """Load and validate ``params/estimator.yaml`` (or ``path``), then apply overrides.

    Parameters
    ----------
    path : str or Path, optional
        YAML file; default ``params/estimator.yaml``.
    overrides : list of "key=value" or mapping, optional
        Per-run replacements, validated like the file.
    vehicle, sensors, autopilot : VehicleParams, SensorParams, AutopilotConfig, optional
        The files the derived values come from (default: the shipped ones).

    Returns
    -------
    LkfuiParams

    Raises
    ------
    ParamError
        Naming the file, the key and the problem: unknown or missing key,
        unknown filter or ``g_matrix``, non-positive period, ``T_s / tau_s``
        not an integer, negative ``Q``, non-positive ``R`` or ``P0``, or a
        ``tau_s`` (derived from ``autopilot.rate_hz``, not settable).
    """
    from configuration.loader import load_file

    ctx = {}
    if vehicle is not None:
        ctx["vehicle"] = vehicle.as_dict()
    if sensors is not None:
        ctx["gps"] = sensors.as_dict()
    if autopilot is not None:
        ctx["autopilot"] = {"rate_hz": autopilot.rate_hz}
    ld = load_file("estimator", path, overrides, context=ctx)
    return LkfuiParams(**ld.values, source=ld.source)


# ---------------------------------------------------------------------------- known input
def known_force_enu(R_IB: np.ndarray, alpha_R: float, alpha_L: float, f_R: float, f_L: float,
                    beta: float) -> np.ndarray:
    """Total rotor thrust in the world frame, ``T^I = R_IB (F_R^B + F_L^B)`` (2.53)-(2.55).

    ``F_R^B + F_L^B`` is :func:`dynamics.kinematics.body_thrust`. Equal to
    ``TiltrotorModel.generalized_input(q, u)[:3]`` to rounding. Gravity is not
    included: the estimator removes ``m g e_z`` itself.

    Parameters
    ----------
    R_IB : array_like, shape (3, 3)
        Attitude estimate, body (FLU) to world (ENU), ``Rz(psi) Ry(theta) Rx(phi)``.
    alpha_R, alpha_L : float
        Rotor tilt angles, rad.
    f_R, f_L : float
        Commanded rotor thrusts, N.
    beta : float
        Fixed rotor cant, rad.

    Returns
    -------
    numpy.ndarray, shape (3,)
        ``T^I`` in N, world ENU.
    """
    return np.asarray(R_IB, dtype=float) @ body_thrust(alpha_R, alpha_L, f_R, f_L, beta)


# ---------------------------------------------------------------------------- matrices
def white_force_q(sigma_n: float, tau_s: float, h: int, mass: float) -> np.ndarray:
    """Covariance that a white force adds to ``x = [p; v]`` over one GPS period.

    A force ``w_j`` (1-sigma ``sigma_n`` per axis, independent per step),
    held over each of the ``h`` steps of ``tau_s``, moves the state by
    ``sum_j A^(h-1-j) G w_j`` ((5.6)-(5.8) with ``w`` in place of ``u``), whose
    covariance per axis is, with ``s = sigma_n^2 / m^2``,

        Q_pp = s tau^4 h (4 h^2 - 1) / 12,   Q_pv = s tau^3 h^2 / 2,   Q_vv = s tau^2 h.

    For the LKFUI only the part of ``Q`` outside the range of ``Gbar`` matters
    (``(I - L C) Gbar = 0``, so ``Q + Gbar S Gbar^T`` gives the same gain and
    ``P_k|k``); that part is ``diag(s tau^4 h (h^2 - 1) / 12, 0)`` per axis,
    the force's variation within the period.

    Parameters
    ----------
    sigma_n : float
        1-sigma force per axis and step, N.
    tau_s : float
        Step, s.
    h : int
        Steps per GPS period.
    mass : float
        Mass, kg.

    Returns
    -------
    numpy.ndarray, shape (6, 6)
    """
    s = sigma_n * sigma_n / (mass * mass)
    Q = np.zeros((6, 6))
    i3 = np.eye(3)
    Q[:3, :3] = s * tau_s ** 4 * h * (4 * h * h - 1) / 12.0 * i3
    Q[:3, 3:] = Q[3:, :3] = s * tau_s ** 3 * h * h / 2.0 * i3
    Q[3:, 3:] = s * tau_s ** 2 * h * i3
    return Q


def window_weights(n: int) -> np.ndarray:
    """Weights ``6 k (n + 1 - k) / (n (n + 1) (n + 2))``, ``k = 1 .. n`` (oldest first), summing to 1.

    ``sum_k w_k d_k`` is the least-squares slope, times ``m / T_s``, of a line
    through the running sum ``c_i = sum_(k <= i) delta_k`` (``c_0 = 0``) of the
    ``n`` velocity increments ``delta_k = T_s d_k / m``: the constant force that
    best fits the window.
    """
    k = np.arange(1, n + 1, dtype=float)
    return 6.0 * k * (n + 1 - k) / (n * (n + 1) * (n + 2))


def process_noise(params: "LkfuiParams", filter_name: str) -> np.ndarray:
    """``Q`` of (5.25) per GPS period for ``filter_name`` (``lkfui`` or ``lkf``).

    The LKFUI with ``q_model: white_force`` uses :func:`white_force_q` of
    ``force_sigma_n``: the unknown force's mean over a period is the ``d`` the
    constraint removes, its variation within the period is process noise. The
    classic KF, which has no ``d``, and the LKFUI with ``q_model: diag`` use
    ``diag(q_diag)`` (the thesis's (5.38)).
    """
    if filter_name == "lkfui" and params.q_model == "white_force":
        return white_force_q(params.force_sigma_n, params.tau_s, params.h, params.mass_kg)
    return np.diag(params.q_diag)


@functools.lru_cache(maxsize=32)
def _steady(params: "LkfuiParams", filter_name: str) -> np.ndarray:
    T = params.gps_period_s
    A, G = transition(T), input_matrix(T, params.mass_kg)
    Q, R = process_noise(params, filter_name), np.diag(params.r_diag)
    P = np.diag(params.p0_diag)
    for _ in range(20000):
        Pp = A @ P @ A.T + Q                                               # (5.25)
        L, _ = constrained_gain(Pp, Pp + R, *((G, G) if filter_name == "lkfui" else (None, None)))
        IKC = _I6 - L
        Pn = IKC @ Pp @ IKC.T + L @ R @ L.T                                # (5.24), Joseph form
        Pn = 0.5 * (Pn + Pn.T)
        if np.abs(Pn - P).max() <= 1e-12 * np.abs(Pn).max():
            return Pn
        P = Pn
    raise ValueError(f"steady_covariance: no steady state after 20000 periods ({params.source})")


def steady_covariance(params: "LkfuiParams", filter_name: str | None = None) -> np.ndarray:
    """Steady ``P_k|k`` with a full fix every ``T_s`` (the fixed point of (5.24)-(5.25)).

    ``filter_name`` defaults to ``params.filter``. With the thesis's tuning the
    LKFUI's is ``diag(0.124^2, 0.0333^2)`` per axis, with ``q_model:
    white_force`` ``diag(0.041^2, 0.0333^2)``. Cached per parameter set.
    """
    return _steady(params, filter_name or params.filter).copy()


def transition(dt: float) -> np.ndarray:
    """``A(dt)`` of (5.7); ``A(h tau_s) = A^h = A_Ts``."""
    A = np.eye(6)
    A[0, 3] = A[1, 4] = A[2, 5] = dt
    return A


def input_matrix(dt: float, mass: float) -> np.ndarray:
    """``G(dt) = B(dt)`` of (5.7); ``G(T_s) = Gbar = sum_j A^j G`` (5.8)."""
    G = np.zeros((6, 3))
    G[:3, :3] = np.eye(3) * (dt * dt / (2.0 * mass))
    G[3:, :3] = np.eye(3) * (dt / mass)
    return G


def constrained_gain(P_xy: np.ndarray, P_yy: np.ndarray, E: np.ndarray | None,
                     F: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-trace gain subject to ``L E = F`` (5.15), (5.29)-(5.33).

    Parameters
    ----------
    P_xy : ndarray, shape (n, m)
        Cross covariance (5.27).
    P_yy : ndarray, shape (m, m)
        Innovation covariance (5.26).
    E, F : ndarray, shape (m, s) and (n, s), or None
        Constraint (5.16); ``None`` or ``s = 0`` means no constraint.

    Returns
    -------
    L : ndarray, shape (n, m)
        ``K Omega_perp + F E^L Omega`` (5.33), or ``K`` without a constraint.
    K : ndarray, shape (n, m)
        Classic Kalman gain ``P_xy P_yy^-1`` (5.32).
    """
    Si = np.linalg.inv(P_yy)
    K = P_xy @ Si
    if E is None or E.shape[1] == 0:
        return K, K
    E_L = np.linalg.solve(E.T @ E, E.T)                       # (5.29)
    EtSi = E.T @ Si
    Omega = E @ np.linalg.solve(EtSi @ E, EtSi)                # (5.30)
    Omega_perp = np.eye(E.shape[0]) - Omega                   # (5.31)
    return K @ Omega_perp + F @ (E_L @ Omega), K              # (5.33)


# ---------------------------------------------------------------------------- state, output
@dataclass
class FilterState:
    """Everything the filter remembers (no hidden state elsewhere).

    Attributes
    ----------
    t : float
        Time of the current estimate, s.
    t_anchor : float
        Time of the last correction (or of the initialisation), s.
    x_post, P_post : ndarray
        ``x_k|k`` and ``P_k|k`` at ``t_anchor``.
    x_prior : ndarray, shape (6,)
        Prior chain (5.11) propagated from ``x_post`` to ``t``, without ``d``.
    d_hat : ndarray, shape (3,)
        Disturbance estimate (5.36) used in (5.37), N.
    d_recent : deque of ndarray
        The last ``d_hat`` values (``gap_disturbance_window_s``).
    d_mean : ndarray, shape (3,)
        Their least-squares mean (:func:`window_weights`), used beyond the first ``T_s`` of a gap.
    history : deque of (t, x_prior, force)
        Prior chain at each step since ``t_anchor`` (at most ``history_s``
        back) and the known force ``u`` over the step ending at ``t``, for
        late fixes.
    last_fix_t, last_fix_seq
        Validity time and sequence number of the last assimilated fix.
    """

    t: float
    t_anchor: float
    x_post: np.ndarray
    P_post: np.ndarray
    x_prior: np.ndarray
    d_hat: np.ndarray
    d_recent: deque
    d_mean: np.ndarray
    history: deque
    last_fix_t: float = -math.inf
    last_fix_seq: int | None = None
    fixes_used: int = 0
    fixes_rejected: int = 0
    last_fix_rejected_reason: str | None = None
    last_fix_late_s: float = 0.0
    last_fix_partial: str | None = None
    last_innovation: np.ndarray | None = None


@dataclass(frozen=True)
class EstimatorStatus:
    """Health of the estimate.

    Attributes
    ----------
    filter : str
        ``"lkfui"`` or ``"lkf"``.
    t : float
        Time of the estimate, s.
    gps_age_s : float
        ``t`` minus the validity time of the last assimilated fix (inf if none).
    steps_since_fix : int
        Controller steps since the last correction (or initialisation).
    predicting_through_gap : bool
        True when the last fix is older than ``gap_factor * T_s``: at least one
        expected fix is missing and the estimate is pure prediction (5.37).
    fixes_used, fixes_rejected : int
        Counters since the start.
    last_fix_rejected_reason : str or None
        Why the most recent fix offered to :meth:`Estimator.correct` was not used
        (``repeated``, ``out_of_order``, ``future``, ``too_old``, ``nan``), None if used.
    last_fix_late_s : float
        How late the last assimilated fix was (current time minus validity time
        when it was assimilated), s.
    last_fix_partial : str or None
        ``"position_only"`` / ``"velocity_only"`` when a group had non-finite values.
    """

    filter: str
    t: float
    gps_age_s: float
    steps_since_fix: int
    predicting_through_gap: bool
    fixes_used: int
    fixes_rejected: int
    last_fix_rejected_reason: str | None
    last_fix_late_s: float
    last_fix_partial: str | None


@dataclass(frozen=True)
class Estimate:
    """Output of the estimator at one controller step (world ENU, SI).

    Attributes
    ----------
    t : float
        Time, s.
    position, velocity : ndarray, shape (3,)
        ``x_hat_i,k`` of (5.37), m and m/s.
    disturbance : ndarray, shape (3,)
        ``d_hat_k-1|k`` of (5.36), N (zeros for the classic KF).
    disturbance_mean : ndarray, shape (3,)
        Least-squares mean of ``d_hat`` over the last ``gap_disturbance_window_s``
        (:func:`window_weights`), N; held through gaps (smoother, but lags a
        step by about half the window).
    covariance : ndarray, shape (6, 6)
        ``A P_k|k A^T + (Delta/T_s) Q`` since the last correction (5.25).
    status : EstimatorStatus
    """

    t: float
    position: np.ndarray
    velocity: np.ndarray
    disturbance: np.ndarray
    disturbance_mean: np.ndarray
    covariance: np.ndarray
    status: EstimatorStatus

    @property
    def x(self) -> np.ndarray:
        """State ``[p; v]``, shape (6,)."""
        return np.concatenate([self.position, self.velocity])


# ---------------------------------------------------------------------------- filters
class Estimator:
    """Shared machinery of :class:`Lkfui` and :class:`ClassicKf`.

    Parameters
    ----------
    params : LkfuiParams, optional
        Default :func:`load_estimator`.
    t0 : float
        Initial time, s.
    position, velocity : array_like, shape (3,), optional
        Initial estimate ``x_0|0`` (default zero); ``P_0|0 = diag(p0_diag)``
        and ``d_0|0 = d0`` from the parameters.
    """

    name = "base"

    def __init__(self, params: LkfuiParams | None = None, t0: float = 0.0,
                 position=None, velocity=None):
        self.params = params if params is not None else load_estimator()
        p = self.params
        self._m = p.mass_kg
        self._g = p.gravity_m_s2
        self._ts = p.gps_period_s
        self._Q = process_noise(p, self.name)
        self._R = np.diag(p.r_diag)
        self._G_tau = input_matrix(p.tau_s, self._m)
        self._hist_len = int(math.ceil(p.history_s / p.tau_s)) + 2
        self._d_len = max(1, int(round(p.gap_disturbance_window_s / p.gps_period_s)))
        self._d_w = [window_weights(n) for n in range(self._d_len + 1)]
        self.reset(t0, position, velocity)

    # ------------------------------------------------------------------ public API
    def reset(self, t0: float = 0.0, position=None, velocity=None, disturbance=None,
              covariance=None) -> None:
        """Restart the filter at ``t0`` from the given (or default) estimate."""
        x0 = np.zeros(6)
        if position is not None:
            x0[:3] = np.asarray(position, dtype=float).reshape(3)
        if velocity is not None:
            x0[3:] = np.asarray(velocity, dtype=float).reshape(3)
        P0 = (np.diag(self.params.p0_diag) if covariance is None
              else np.array(covariance, dtype=float).reshape(6, 6))
        d0 = np.array(self.params.d0 if disturbance is None else disturbance, dtype=float).reshape(3)
        if not self._uses_disturbance:
            d0 = np.zeros(3)
        t0 = float(t0)
        hist: deque = deque(maxlen=self._hist_len)
        hist.append((t0, x0.copy(), np.zeros(3)))
        self.state = FilterState(t=t0, t_anchor=t0, x_post=x0.copy(), P_post=P0, x_prior=x0.copy(),
                                 d_hat=d0, d_recent=deque([d0], maxlen=self._d_len), d_mean=d0.copy(),
                                 history=hist)

    def predict(self, t: float, known_force_enu) -> None:
        """Advance the estimate to time ``t`` at the controller rate (5.37).

        Parameters
        ----------
        t : float
            New time, s (normally the previous one plus ``tau_s``; any
            non-negative step is propagated exactly). A repeated ``t`` is a no-op.
        known_force_enu : array_like, shape (3,)
            ``T^I`` (2.55), N, world ENU, applied over the step that ends at
            ``t`` (the ``u_i-1,k`` of (5.37)); gravity is removed here.

        Raises
        ------
        ValueError
            If ``t`` is earlier than the current time or the force is not finite.
        """
        s = self.state
        t = float(t)
        dt = t - s.t
        if dt < -TIME_EPS_S:
            raise ValueError(f"{type(self).__name__}.predict: time went backwards ({t} < {s.t})")
        if dt <= TIME_EPS_S:
            return
        fx, fy, fz = (float(c) for c in known_force_enu)
        if not (math.isfinite(fx) and math.isfinite(fy) and math.isfinite(fz)):
            raise ValueError(f"{type(self).__name__}.predict: known force is not finite: {(fx, fy, fz)}")
        f = np.array((fx, fy, fz - self._m * self._g))
        s.x_prior = _propagate(s.x_prior, f, dt, self._m)          # (5.11), one step of (5.37)
        s.t = t
        s.history.append((t, s.x_prior, f))

    def correct(self, fix) -> bool:
        """Assimilate one GPS fix (5.13) if it is usable.

        Parameters
        ----------
        fix : GpsFix or any object with ``t_validity``, ``p_enu``, ``v_enu``
            (and optionally ``seq``).

        Returns
        -------
        bool
            True if the fix was used; otherwise the reason is in
            ``status.last_fix_rejected_reason`` and the estimate is unchanged.
        """
        s = self.state
        tv = float(fix.t_validity)
        seq = getattr(fix, "seq", None)
        p = np.asarray(fix.p_enu, dtype=float).reshape(3)
        v = np.asarray(fix.v_enu, dtype=float).reshape(3)
        p_ok, v_ok = bool(np.all(np.isfinite(p))), bool(np.all(np.isfinite(v)))
        reason = None
        if not math.isfinite(tv) or not (p_ok or v_ok):
            reason = "nan"
        elif abs(tv - s.last_fix_t) <= TIME_EPS_S or (seq is not None and seq == s.last_fix_seq):
            reason = "repeated"
        elif tv < s.t_anchor - TIME_EPS_S:
            reason = "out_of_order"
        elif tv > s.t + TIME_EPS_S:
            reason = "future"
        x_tv = None if reason else self._prior_at(tv)
        if reason is None and x_tv is None:
            reason = "too_old"
        if reason:
            s.fixes_rejected += 1
            s.last_fix_rejected_reason = reason
            return False
        rows = (([0, 1, 2] if p_ok else []) + ([3, 4, 5] if v_ok else []))
        y = np.concatenate([p, v])[rows]
        self._assimilate(tv, x_tv, y, rows)
        s.last_fix_t, s.last_fix_seq = tv, seq
        s.fixes_used += 1
        s.last_fix_rejected_reason = None
        s.last_fix_late_s = s.t - tv
        s.last_fix_partial = None if (p_ok and v_ok) else ("position_only" if p_ok else "velocity_only")
        return True

    @property
    def estimate(self) -> Estimate:
        """Current estimate, covariance and status (see :class:`Estimate`)."""
        s = self.state
        dt = s.t - s.t_anchor
        x = s.x_prior.copy()
        if self._uses_disturbance:
            # (5.37) with d_hat for the first T_s after the fix, then d_mean (gap)
            dt1, dt2 = min(dt, self._ts), max(dt - self._ts, 0.0)
            if dt2 == 0.0:
                x[:3] += (0.5 * dt1 * dt1 / self._m) * s.d_hat
                x[3:] += (dt1 / self._m) * s.d_hat
            else:
                x[:3] += (0.5 * dt1 * dt1 + dt1 * dt2) / self._m * s.d_hat + (0.5 * dt2 * dt2 / self._m) * s.d_mean
                x[3:] += (dt1 / self._m) * s.d_hat + (dt2 / self._m) * s.d_mean
        P = _covariance_after(s.P_post, dt) + (dt / self._ts) * self._Q
        age = s.t - s.last_fix_t
        status = EstimatorStatus(
            filter=self.name, t=s.t, gps_age_s=age,
            steps_since_fix=int(round(dt / self.params.tau_s)),
            predicting_through_gap=bool(age > self.params.gap_factor * self._ts + TIME_EPS_S),
            fixes_used=s.fixes_used, fixes_rejected=s.fixes_rejected,
            last_fix_rejected_reason=s.last_fix_rejected_reason,
            last_fix_late_s=s.last_fix_late_s, last_fix_partial=s.last_fix_partial)
        return Estimate(t=s.t, position=x[:3].copy(), velocity=x[3:].copy(),
                        disturbance=s.d_hat.copy(), disturbance_mean=s.d_mean.copy(), covariance=P,
                        status=status)

    # ------------------------------------------------------------------ internals
    _uses_disturbance = True

    def _gbar(self, dt: float) -> np.ndarray:
        """``sum_j A^j G`` over ``dt``: ``Gbar`` (5.8) for ``dt = T_s``."""
        return input_matrix(dt, self._m)

    def _constraint(self, gbar: np.ndarray, C: np.ndarray, P_xy, P_yy):
        """``(E_k, F_k)`` of (5.16), or None for no constraint."""
        raise NotImplementedError

    def _prior_at(self, tv: float) -> np.ndarray | None:
        """Prior chain (5.11) at ``tv`` from the stored history (None if not covered)."""
        hist = self.state.history
        if tv < hist[0][0] - TIME_EPS_S:
            return None
        for i in range(len(hist) - 1, -1, -1):
            ti, xi, _ = hist[i]
            if abs(ti - tv) <= TIME_EPS_S:
                return xi
            if ti < tv:
                # tv inside step i -> i+1: hold that step's force over the partial step
                return _propagate(xi, hist[i + 1][2], tv - ti, self._m)
        return None

    def _assimilate(self, tv: float, x_prior_tv: np.ndarray, y: np.ndarray, rows: list[int]) -> None:
        s = self.state
        dt = tv - s.t_anchor
        P_prior = _covariance_after(s.P_post, dt) + (dt / self._ts) * self._Q   # (5.25)
        C = _I6[rows]
        R = self._R[np.ix_(rows, rows)]
        P_xy = P_prior @ C.T                                                # (5.27)
        P_yy = C @ P_xy + R                                                 # (5.26)
        gbar = self._gbar(dt)
        # no time for an unknown input to act (fix at the initial time): no constraint
        ef = self._constraint(gbar, C, P_xy, P_yy) if dt > TIME_EPS_S else None
        L, _ = constrained_gain(P_xy, P_yy, *(ef if ef is not None else (None, None)))
        nu = y - C @ x_prior_tv                                             # (5.12), (5.18)
        x_post = x_prior_tv + L @ nu                                        # (5.13)
        IKC = _I6 - L @ C
        P_post = IKC @ P_prior @ IKC.T + L @ R @ L.T                        # (5.24), Joseph form
        P_post = 0.5 * (P_post + P_post.T)
        if ef is not None:
            G_d = self._disturbance_matrix(gbar)
            s.d_hat = np.linalg.solve(G_d.T @ G_d, G_d.T @ (L @ nu))       # (5.36)
            s.d_recent.append(s.d_hat)
            s.d_mean = self._d_w[len(s.d_recent)] @ np.array(s.d_recent)
        # re-propagate the prior chain from tv to now (exact: the model is linear)
        shift_hist = deque(maxlen=self._hist_len)
        shift_hist.append((tv, x_post.copy(), np.zeros(3)))
        delta0 = x_post - x_prior_tv
        for ti, xi, fi in s.history:
            if ti > tv + TIME_EPS_S:
                shifted = xi + delta0
                shifted[:3] += (ti - tv) * delta0[3:]
                shift_hist.append((ti, shifted, fi))
        s.x_prior = shift_hist[-1][1].copy() if len(shift_hist) > 1 else x_post.copy()
        s.history = shift_hist
        s.x_post, s.P_post, s.t_anchor = x_post, P_post, tv
        s.last_innovation = nu

    def _disturbance_matrix(self, gbar: np.ndarray) -> np.ndarray:
        return gbar


def _covariance_after(P: np.ndarray, dt: float) -> np.ndarray:
    """``A(dt) P A(dt)^T`` by blocks (A = [[I, dt I], [0, I]])."""
    out = P.copy()
    pv = P[:3, 3:] + dt * P[3:, 3:]
    out[:3, :3] += dt * (P[:3, 3:] + P[3:, :3]) + (dt * dt) * P[3:, 3:]
    out[:3, 3:] = pv
    out[3:, :3] = pv.T
    return out


def _propagate(x: np.ndarray, u: np.ndarray, dt: float, m: float) -> np.ndarray:
    """``A(dt) x + B(dt) u`` (5.6), exact for a force held over ``dt``."""
    out = np.empty(6)
    a = u / m
    out[:3] = x[:3] + dt * x[3:] + (0.5 * dt * dt) * a
    out[3:] = x[3:] + dt * a
    return out


class Lkfui(Estimator):
    """Linear Kalman filter with unknown inputs (section 5.4, Teixeira et al. 2008).

    Gain (5.33) with ``E_k = C Gbar``, ``F_k = Gbar`` (5.16), ``Gbar`` the
    ``T_s``-discretised unknown-input matrix (5.8) over the actual interval since
    the last correction; disturbance estimate (5.36) with the same ``Gbar``.
    With ``g_matrix: tau_s`` the literal one-step ``G`` of (5.7) is used in
    ``E_k``, ``F_k`` and (5.36) instead (biased; for comparison only).
    See the module docstring for the full list of matrices.
    """

    name = "lkfui"

    def _constraint(self, gbar, C, P_xy, P_yy):
        Gc = self._G_tau if self.params.g_matrix == "tau_s" else gbar
        return C @ Gc, Gc

    def _disturbance_matrix(self, gbar):
        return self._G_tau if self.params.g_matrix == "tau_s" else gbar


class ClassicKf(Estimator):
    """Classic linear Kalman filter on the same model: ``L_k = K_k`` (5.32).

    The particular case of (5.33) without constraint. The disturbance is not
    modelled: ``d_hat = 0`` and (5.37) reduces to ``A x + B u``.
    """

    name = "lkf"
    _uses_disturbance = False

    def _constraint(self, gbar, C, P_xy, P_yy):
        return None


def make_estimator(params: LkfuiParams | None = None, t0: float = 0.0, position=None,
                   velocity=None) -> Estimator:
    """The filter named by ``params.filter`` (``lkfui`` or ``lkf``)."""
    params = params if params is not None else load_estimator()
    cls = Lkfui if params.filter == "lkfui" else ClassicKf
    return cls(params, t0=t0, position=position, velocity=velocity)


__all__ = ["LkfuiParams", "load_estimator", "known_force_enu", "transition", "input_matrix",
           "constrained_gain", "FilterState", "EstimatorStatus", "Estimate", "Estimator", "Lkfui",
           "ClassicKf", "make_estimator", "FILTERS", "G_MATRICES", "white_force_q", "process_noise",
           "steady_covariance", "window_weights", "Q_MODELS"]
