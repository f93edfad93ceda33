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

Implementation
--------------
The arithmetic of :meth:`Estimator.predict`, :meth:`Estimator.correct` and
:attr:`Estimator.estimate` is done by the compiled kernels of
:mod:`autopilot.estimation.filter_kernels` (numba, IEEE arithmetic, loaded
from the on-disk cache at the first call), on the filter's memory packed in
two arrays (:class:`FilterState`); the classes here keep the interface, the
checks' messages and the status. Prediction and estimate are the same
element-wise operations as before (the same bits); a correction's small
matrix products and solves (LU with partial pivoting) round differently from
numpy's BLAS and LAPACK, by about 1e-15 relative
(``tests/test_lkfui_compiled.py`` checks them against the former numpy code).
:class:`Estimate` views one array of values made per step, and assembles its
``status`` only when it is read.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from dynamics.kinematics import body_thrust
from dynamics.solution_cache import cached_arrays, exact_key

from . import filter_kernels as fk

FILTERS = ("lkfui", "lkf")
G_MATRICES = ("Ts", "tau_s")
Q_MODELS = ("white_force", "diag")
TIME_EPS_S = fk.TIME_EPS_S   # s, 1e-9, tolerance when comparing times computed in different ways

_KEYS = ("filter", "tau_s", "gps_period_s", "g_matrix", "mass_kg", "gravity_m_s2", "q_diag",
         "q_model", "force_sigma_n", "r_diag", "p0_diag", "d0", "gap_factor", "history_s", "gap_disturbance_window_s", "baro_r_m2")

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
    """:func:`_iterate_steady`, once per process and parameter set, and across processes on disk
    (:mod:`dynamics.solution_cache`, the same bits)."""
    return cached_arrays("steady-covariance", f"{exact_key(params)} {filter_name}", ("autopilot/estimation/*.py",),
                         lambda: _iterate_steady(params, filter_name),
                         valid=lambda P: P.shape == (6, 6) and _is_steady(params, filter_name, P))


def _iterate_steady(params: "LkfuiParams", filter_name: str) -> np.ndarray:
    period = _period_matrices(params, filter_name)
    P = np.diag(params.p0_diag)
    for _ in range(20000):
        Pn = _covariance_period(*period, P)
        if np.abs(Pn - P).max() <= 1e-12 * np.abs(Pn).max():
            return Pn
        P = Pn
    raise ValueError(f"steady_covariance: no steady state after 20000 periods ({params.source})")


def _period_matrices(params: "LkfuiParams", filter_name: str) -> tuple:
    """A, Q, R of one fix period and the constraint's G (None for the classic KF)."""
    T = params.gps_period_s
    G = input_matrix(T, params.mass_kg) if filter_name == "lkfui" else None
    return transition(T), process_noise(params, filter_name), np.diag(params.r_diag), G


def _covariance_period(A, Q, R, G, P: np.ndarray) -> np.ndarray:
    """``P_k|k`` one fix period after ``P``: prediction (5.25), the (constrained) gain, Joseph-form update (5.24)."""
    Pp = A @ P @ A.T + Q                                               # (5.25)
    L, _ = constrained_gain(Pp, Pp + R, G, G)
    IKC = _I6 - L
    Pn = IKC @ Pp @ IKC.T + L @ R @ L.T                                # (5.24), Joseph form
    return 0.5 * (Pn + Pn.T)


def _is_steady(params: "LkfuiParams", filter_name: str, P: np.ndarray) -> bool:
    """``P`` a fixed point of one period, within what the iteration stops at (a covariance read back)."""
    Pn = _covariance_period(*_period_matrices(params, filter_name), P)
    return bool(np.abs(Pn - P).max() <= 1e-12 * np.abs(P).max())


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
class FilterState:
    """Everything the filter remembers (no hidden state elsewhere).

    The numbers live in two packed arrays, ``z`` (float64) and ``zi`` (int64),
    that the compiled kernels of :mod:`~autopilot.estimation.filter_kernels`
    update in place (layout there); the array attributes below are views of
    ``z``, the scalars read from it.

    Attributes
    ----------
    t : float
        Time of the current estimate, s.
    t_anchor : float
        Time of the last correction (or of the initialisation), s.
    x_post, P_post : ndarray
        ``x_k|k`` (6,) and ``P_k|k`` (6, 6) at ``t_anchor``.
    x_prior : ndarray, shape (6,)
        Prior chain (5.11) propagated from ``x_post`` to ``t``, without ``d``.
    d_hat : ndarray, shape (3,)
        Disturbance estimate (5.36) used in (5.37), N.
    d_recent : tuple of ndarray
        The last ``d_hat`` values (``gap_disturbance_window_s``), oldest first (copies).
    d_mean : ndarray, shape (3,)
        Their least-squares mean (:func:`window_weights`), used beyond the first ``T_s`` of a gap.
    history : tuple of (t, x_prior, force)
        Prior chain at each step since ``t_anchor`` (at most ``history_s``
        back) and the known force ``u`` over the step ending at ``t``, for
        late fixes, oldest first (copies).
    last_fix_t, last_fix_seq
        Validity time and sequence number of the last assimilated fix.
    last_innovation : ndarray or None
        Innovation (5.12) of the last assimilated fix, the observed rows only.
    """

    __slots__ = ("z", "zi", "d_len", "hist_len", "last_fix_seq", "fixes_used", "fixes_rejected",
                 "last_fix_rejected_reason", "last_fix_late_s", "last_fix_partial")

    def __init__(self, t0: float, x0: np.ndarray, P0: np.ndarray, d0: np.ndarray, d_len: int, hist_len: int):
        self.d_len, self.hist_len = d_len, hist_len
        z = np.zeros(fk.state_size(d_len, hist_len))
        z[fk.Z_T] = z[fk.Z_T_ANCHOR] = t0
        z[fk.Z_LAST_FIX_T] = -math.inf
        z[fk.Z_X_POST:fk.Z_X_POST + 6] = x0
        z[fk.Z_P_POST:fk.Z_P_POST + 36] = P0.reshape(36)
        z[fk.Z_X_PRIOR:fk.Z_X_PRIOR + 6] = x0
        z[fk.Z_D_HAT:fk.Z_D_HAT + 3] = d0
        z[fk.Z_D_MEAN:fk.Z_D_MEAN + 3] = d0
        z[fk.Z_INNOVATION:fk.Z_INNOVATION + 6] = math.nan
        z[fk.Z_D_RECENT:fk.Z_D_RECENT + 3] = d0
        h0 = fk.history_offset(d_len)
        z[h0] = t0
        z[h0 + 1:h0 + 7] = x0                    # first history entry: (t0, x0, no force)
        zi = np.zeros(fk.ZI_SIZE, dtype=np.int64)
        zi[fk.ZI_HIST_LEN] = zi[fk.ZI_DREC_LEN] = 1
        self.z, self.zi = z, zi
        self.last_fix_seq = None
        self.fixes_used = self.fixes_rejected = 0
        self.last_fix_rejected_reason = None
        self.last_fix_late_s = 0.0
        self.last_fix_partial = None

    t = property(lambda self: float(self.z[fk.Z_T]), doc="Time of the current estimate, s.")
    t_anchor = property(lambda self: float(self.z[fk.Z_T_ANCHOR]), doc="Time of the last correction, s.")
    last_fix_t = property(lambda self: float(self.z[fk.Z_LAST_FIX_T]),
                          doc="Validity time of the last assimilated fix (-inf if none), s.")
    x_post = property(lambda self: self.z[fk.Z_X_POST:fk.Z_X_POST + 6], doc="x_k|k (view).")
    P_post = property(lambda self: self.z[fk.Z_P_POST:fk.Z_P_POST + 36].reshape(6, 6), doc="P_k|k (view).")
    x_prior = property(lambda self: self.z[fk.Z_X_PRIOR:fk.Z_X_PRIOR + 6], doc="Prior chain at t (view).")
    d_hat = property(lambda self: self.z[fk.Z_D_HAT:fk.Z_D_HAT + 3], doc="d_hat (5.36), N (view).")
    d_mean = property(lambda self: self.z[fk.Z_D_MEAN:fk.Z_D_MEAN + 3], doc="Window mean of d_hat, N (view).")

    @property
    def d_recent(self) -> tuple:
        head, n = int(self.zi[fk.ZI_DREC_HEAD]), int(self.zi[fk.ZI_DREC_LEN])
        at = [fk.Z_D_RECENT + 3 * ((head + k) % self.d_len) for k in range(n)]
        return tuple(self.z[a:a + 3].copy() for a in at)

    @property
    def history(self) -> tuple:
        head, n = int(self.zi[fk.ZI_HIST_HEAD]), int(self.zi[fk.ZI_HIST_LEN])
        h0 = fk.history_offset(self.d_len)
        at = [h0 + fk.HISTORY_STRIDE * ((head + k) % self.hist_len) for k in range(n)]
        return tuple((float(self.z[a]), self.z[a + 1:a + 7].copy(), self.z[a + 7:a + 10].copy()) for a in at)

    @property
    def last_innovation(self) -> np.ndarray | None:
        if self.fixes_used == 0:
            return None
        nu = self.z[fk.Z_INNOVATION:fk.Z_INNOVATION + 6]
        return nu[np.isfinite(nu)].copy()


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


#: Estimate's vectors in the E_* layout (slice objects made once: the runner reads two every period).
_E_POSITION, _E_VELOCITY, _E_DISTURBANCE, _E_DISTURBANCE_MEAN = (
    slice(at, at + 3) for at in (fk.E_POSITION, fk.E_VELOCITY, fk.E_DISTURBANCE, fk.E_DISTURBANCE_MEAN))


class Estimate:
    """Output of the estimator at one controller step (world ENU, SI); read-only.

    Built by :attr:`Estimator.estimate` from one array of values (the
    ``E_*`` layout of :mod:`~autopilot.estimation.filter_kernels`), which the
    array attributes view; ``status`` is assembled when read.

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

    __slots__ = ("values", "_fix_info")

    def __init__(self, values: np.ndarray, fix_info: tuple):
        self.values = values            # E_* layout
        self._fix_info = fix_info       # (filter, tau_s, gap_s, used, rejected, reason, late_s, partial)

    t = property(lambda self: float(self.values[fk.E_T]), doc="Time, s.")
    position = property(lambda self: self.values[_E_POSITION], doc="m, ENU.")
    velocity = property(lambda self: self.values[_E_VELOCITY], doc="m/s, ENU.")
    disturbance = property(lambda self: self.values[_E_DISTURBANCE], doc="d_hat (5.36), N.")
    disturbance_mean = property(lambda self: self.values[_E_DISTURBANCE_MEAN], doc="Window mean of d_hat, N.")
    covariance = property(lambda self: self.values[fk.E_COVARIANCE:fk.E_COVARIANCE + 36].reshape(6, 6),
                          doc="Covariance of [p; v] (5.25).")

    @property
    def x(self) -> np.ndarray:
        """State ``[p; v]``, shape (6,)."""
        return self.values[fk.E_POSITION:fk.E_POSITION + 6].copy()

    @property
    def status(self) -> EstimatorStatus:
        name, tau_s, gap_s, used, rejected, reason, late_s, partial = self._fix_info
        v = self.values
        t = float(v[fk.E_T])
        age = t - float(v[fk.E_LAST_FIX_T])
        return EstimatorStatus(
            filter=name, t=t, gps_age_s=age, steps_since_fix=int(round((t - float(v[fk.E_T_ANCHOR])) / tau_s)),
            predicting_through_gap=bool(age > gap_s + TIME_EPS_S), fixes_used=used, fixes_rejected=rejected,
            last_fix_rejected_reason=reason, last_fix_late_s=late_s, last_fix_partial=partial)


# ---------------------------------------------------------------------------- filters
_FIX_REASONS = {fk.FIX_NAN: "nan", fk.FIX_REPEATED: "repeated", fk.FIX_OUT_OF_ORDER: "out_of_order",
                fk.FIX_FUTURE: "future", fk.FIX_TOO_OLD: "too_old"}


def _unpack3(v) -> tuple[float, float, float]:
    """Three floats of a position or velocity group (tuple, list or array of 3)."""
    if type(v) is not tuple or len(v) != 3:
        v = np.asarray(v, dtype=float).reshape(3)
    return float(v[0]), float(v[1]), float(v[2])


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

    The numerical work is done by the compiled kernels of
    :mod:`~autopilot.estimation.filter_kernels`; ``_Q`` and ``_R`` are read at
    every correction (the autopilot's ``EST_*`` parameters replace them).
    """

    name = "base"
    _uses_disturbance = True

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
        self._hist0 = fk.history_offset(self._d_len)
        self._d_w = np.zeros((self._d_len + 1, self._d_len))
        for n in range(1, self._d_len + 1):
            self._d_w[n, :n] = window_weights(n)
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
        self.state = FilterState(float(t0), x0, P0, d0, self._d_len, self._hist_len)
        self._fix_info_update()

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
        f = known_force_enu
        if type(f) is not np.ndarray or f.dtype != np.float64:
            f = np.asarray(f, dtype=float).reshape(3)
        s = self.state
        code = fk.predict(s.z, s.zi, self._hist0, self._hist_len, float(t), f, self._m, self._g)
        if code >= fk.PREDICT_BACKWARDS:
            self._predict_failed(code, t, f)

    def _predict_failed(self, code: int, t: float, force) -> None:
        """Raise the error of a rejected :meth:`predict` (``filter_kernels.PREDICT_*`` code)."""
        if code == fk.PREDICT_BACKWARDS:
            raise ValueError(f"{type(self).__name__}.predict: time went backwards ({float(t)} < {self.state.t})")
        raise ValueError(f"{type(self).__name__}.predict: known force is not finite: "
                         f"{tuple(float(c) for c in force)}")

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
        px, py, pz = _unpack3(fix.p_enu)
        vx, vy, vz = _unpack3(fix.v_enu)
        code = fk.correct(s.z, s.zi, self._hist0, self._hist_len, self._Q, self._R, self._d_w, self._G_tau,
                          tv, px, py, pz, vx, vy, vz, seq is not None and seq == s.last_fix_seq,
                          self._constraint_kind(), self._m, self._ts)
        if code != fk.FIX_USED:
            s.fixes_rejected += 1
            s.last_fix_rejected_reason = _FIX_REASONS[code]
        else:
            rows = int(s.zi[fk.ZI_ROWS])
            s.last_fix_seq = seq
            s.fixes_used += 1
            s.last_fix_rejected_reason = None
            s.last_fix_late_s = s.t - tv
            s.last_fix_partial = (None if rows == fk.ROWS_POSITION | fk.ROWS_VELOCITY
                                  else "position_only" if rows == fk.ROWS_POSITION else "velocity_only")
        self._fix_info_update()
        return code == fk.FIX_USED

    @property
    def estimate(self) -> Estimate:
        """Current estimate, covariance and status (see :class:`Estimate`)."""
        values = np.empty(fk.E_SIZE)
        fk.estimate(self.state.z, self._Q, self._m, self._ts, self._uses_disturbance, values)
        return Estimate(values, self._fix_info)

    def predict_frame(self, t: float, readings, thrust, beta: float, force_noise, estimate_now: bool):
        """One control period from a sensor frame's ``readings`` (``SensorFrame.readings``) in one compiled call
        (for :class:`StateEstimator`).

        Builds x_hat's attitude, servo and load part and the known force ``T^I`` (2.55) with
        :func:`~autopilot.estimation.filter_kernels.frame_state`, adds ``force_noise`` (array of 3,
        or an empty array), predicts to ``t`` as :meth:`predict` and, if ``estimate_now`` (no fix
        to assimilate first), puts the :attr:`estimate` into x_hat.

        Returns
        -------
        x : ndarray, shape (20,)
            x_hat (position and velocity only with ``estimate_now``).
        force : ndarray, shape (3,)
            ``T^I`` plus the noise, N.
        estimate : Estimate or None
            The estimate at ``t`` with ``estimate_now``.
        """
        s = self.state
        x, force = np.empty(20), np.empty(3)
        values = np.empty(fk.E_SIZE if estimate_now else 0)
        code = fk.frame_predict(
            s.z, s.zi, self._hist0, self._hist_len, self._Q, self._m, self._g, self._ts, self._uses_disturbance,
            float(t), readings, thrust, beta, force_noise, x, force, values)
        if code >= fk.PREDICT_BACKWARDS:
            self._predict_failed(code, t, force)
        return x, force, (Estimate(values, self._fix_info) if estimate_now else None)

    def estimate_into(self, x: np.ndarray) -> Estimate:
        """:attr:`estimate`, with its position and velocity also written into x_hat ``x[0:3]``, ``x[10:13]``."""
        values = np.empty(fk.E_SIZE)
        fk.estimate_into(self.state.z, self._Q, self._m, self._ts, self._uses_disturbance, values, x)
        return Estimate(values, self._fix_info)

    # ------------------------------------------------------------------ internals
    def _constraint_kind(self) -> int:
        """The constraint (5.16) of the gain: a ``filter_kernels.CONSTRAINT_*`` value."""
        raise NotImplementedError

    def _fix_info_update(self) -> None:
        """The status fields that change only when a fix is offered (for :attr:`Estimate.status`)."""
        s, p = self.state, self.params
        self._fix_info = (self.name, p.tau_s, p.gap_factor * self._ts, s.fixes_used, s.fixes_rejected,
                          s.last_fix_rejected_reason, s.last_fix_late_s, s.last_fix_partial)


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

    def _constraint_kind(self) -> int:
        return fk.CONSTRAINT_G_TAU if self.params.g_matrix == "tau_s" else fk.CONSTRAINT_GBAR


class ClassicKf(Estimator):
    """Classic linear Kalman filter on the same model: ``L_k = K_k`` (5.32).

    The particular case of (5.33) without constraint. The disturbance is not
    modelled: ``d_hat = 0`` and (5.37) reduces to ``A x + B u``.
    """

    name = "lkf"
    _uses_disturbance = False

    def _constraint_kind(self) -> int:
        return fk.CONSTRAINT_NONE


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
