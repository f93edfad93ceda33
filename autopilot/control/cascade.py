"""The three-level input-output feedback-linearisation cascade of chapter 4.

Level 3 (4.53)-(4.80): x, y (and the load) -> phi_ref, theta_ref
Level 2 (4.39)-(4.52): theta, psi          -> alpha_R,ref, alpha_L,ref
Level 1 (4.27)-(4.37): z, phi, alpha_R, alpha_L -> u = [f_R, f_L, tau_aR, tau_aL]

Modes differ only in level 3: NLPT (4.79)-(4.80), NLLS (4.83)-(4.84), the
inverted pendulum PENDULUM (4.85)-(4.90) and NLSD, this project's NLPT with
load-swing damping about the swing the reference itself drives
(:func:`reference_load_offset`; design in :mod:`autopilot.control.swing_damping`).

The law is a pure function, :func:`cascade_step`, of the state estimate, the
reference, the nominal model, the gains and an explicit :class:`CascadeState`
(integrators and the last applied thrusts); it runs as a discrete-time law at
the control rate with a zero-order hold. Conventions of the implementation:

- Derivatives of the inner references (theta_ref, phi_ref, alpha_ref) are taken
  as zero in the inner PD laws: differentiating them numerically destabilises
  the loop at 100 Hz.
- The thrusts that appear as divisors and in the body-frame force f^B of level 3
  are the last applied thrusts, low-passed with time constant
  ``thrust_filter_tau`` (0: unfiltered) and floored at ``thrust_floor`` (a
  saturated rotor gives f = 0). Unfiltered, that one-step thrust memory closes a
  loop that rings at the Nyquist frequency under a 100 Hz hold.
- ``level2_inertia``: the thesis's level-2 model (4.39) uses the attitude inertia
  with the load rigidly attached (J of 2.35, ``locked``). Above the pendulum
  frequency the hinged load does not follow the body, so the ``default`` set
  uses the inertia with the load hinge free, M_ee - M_eg M_gg^-1 M_ge
  (``free_load``); with l = 2 m the locked inertia is 25x the body's.
- Anti-windup: an integrator is clamped to +-``integrator_limit`` and frozen
  (conditional integration) in any step where a limit in its own chain is
  active: the actuators for z and psi, the arcsin saturation (4.47) or the tilt
  limit for x, y and the load.
- Bumpless transfer: on a mode change the new law's position integrators are
  set so that its acceleration demand equals the old law's at the switch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from dynamics.compiled import G as _K_GRAVITY
from dynamics.compiled import bias_force, input_matrix, mass_matrix_and_bias_forces
from dynamics.jit import entry_on_first_call, kernel
from dynamics.kinematics import (body_thrust_kernel, drag_torque_ratio, euler_rate_matrix_kernel,
                                 load_offset_jacobian_kernel, load_offset_kernel, rotation_body_to_world_kernel,
                                 wrap_angle_kernel)
from dynamics.linalg import lu_solve, lu_solve_vector, matmul, matvec
from dynamics.model import TiltrotorModel

from .gains import PID, GainSet, InnerGains, OuterGains
from .reference import (PACKED_ACC, PACKED_JERK, PACKED_LEN, PACKED_POS, PACKED_PSI, PACKED_PSI_DDOT, PACKED_PSI_DOT,
                        PACKED_SNAP, PACKED_VEL, Reference)

MODES = ("nlpt", "nlls", "pendulum", "nlsd")


@dataclass(slots=True)
class CascadeState:
    """Explicit controller memory (no hidden state).

    Integrals of the errors e = x - x_ref (``z``, ``psi``, ``x``, ``y``), of the load
    velocity relative to the vehicle (``load_x``, ``load_y``, NLLS), of the load-offset
    error (``d_x``, ``d_y``, PENDULUM), and the last applied thrusts.
    """

    mode: str = "nlpt"
    z: float = 0.0
    psi: float = 0.0
    x: float = 0.0
    y: float = 0.0
    load_x: float = 0.0
    load_y: float = 0.0
    d_x: float = 0.0
    d_y: float = 0.0
    thrust: np.ndarray = field(default_factory=lambda: np.zeros(2))


@dataclass(slots=True)
class CascadeOutput:
    """One control step: the actuator command and what the levels asked for (a value: never changed once built)."""

    u: np.ndarray
    phi_ref: float
    theta_ref: float
    alpha_ref: tuple[float, float]
    accel_xy: tuple[float, float]
    saturated: bool
    state: CascadeState


@dataclass(frozen=True)
class RefPoint:
    """A reference point: position and its derivatives (ENU, m, m/s, ...) and yaw with its rates.

    Any object with these attributes works (e.g. :class:`autopilot.control.reference.Reference`,
    which every flight activity produces). The cascade reads ``pos``, ``vel``, ``acc`` and the
    yaw; ``jerk`` and ``snap`` are there for laws that feed higher derivatives forward.
    """

    pos: np.ndarray
    vel: np.ndarray = field(default_factory=lambda: np.zeros(3))
    acc: np.ndarray = field(default_factory=lambda: np.zeros(3))
    psi: float = 0.0
    psi_dot: float = 0.0
    psi_ddot: float = 0.0
    jerk: np.ndarray = field(default_factory=lambda: np.zeros(3))
    snap: np.ndarray = field(default_factory=lambda: np.zeros(3))


# ---------------------------------------------------------------------------- packed inputs of the kernels
# The compiled levels take flat float arrays; these are their layouts.

# Reference point: position, velocity, acceleration, jerk, snap (ENU), yaw and its rates: Reference.packed's.
R_POS, R_VEL, R_ACC, R_JERK, R_SNAP = PACKED_POS, PACKED_VEL, PACKED_ACC, PACKED_JERK, PACKED_SNAP
R_PSI, R_PSI_DOT, R_PSI_DDOT, R_LEN = PACKED_PSI, PACKED_PSI_DOT, PACKED_PSI_DDOT, PACKED_LEN
# Controller state: the integrators (CascadeState order) and the thrust memory.
STATE_FIELDS = ("z", "psi", "x", "y", "load_x", "load_y", "d_x", "d_y")
S_THRUST, S_LEN = 8, 10
# One mode's gains (its inner loops resolved): level 1/2 PIDs, then level 3.
(G_Z_KP, G_Z_KI, G_Z_KD, G_PHI_KP, G_PHI_KD, G_TH_KP, G_TH_KD, G_PSI_KP, G_PSI_KI, G_PSI_KD, G_AL_KP, G_AL_KD,
 G_X_KP, G_X_KI, G_X_KD, G_Y_KP, G_Y_KI, G_Y_KD, G_LOAD_KP, G_LOAD_KI, G_D_KP, G_D_KI, G_D_KD, G_SW_KP, G_SW_KD,
 G_ACCEL_LIMIT, G_LEN) = range(27)
# Options shared by the modes of a gain set.
O_MAX_TILT, O_FLOOR, O_INTEGRATOR_LIMIT, O_SOLUTION, O_THRUST_TAU, O_FREE_LOAD, O_LEN = range(7)
# Nominal model: cable length, gravity, rotor cant, k_tau/b, arms d_y d_z, friction mu, actuator limits.
P_L, P_G, P_BETA, P_KB, P_DY, P_DZ, P_MU, P_UMIN, P_UMAX, P_LEN = 0, 1, 2, 3, 4, 5, 6, 16, 20, 24
# The kernel's output: u, u_raw, attitude and tilt references, demands, flags, errors, next state,
# state after any bumpless transfer, level-3 integrand rates (NaN: not integrated this step).
(O_U, O_U_RAW, O_PHI_REF, O_THETA_REF, O_ALPHA_REF, O_ACCEL, O_FORCE, O_TORQUE, O_SAT3, O_SAT2, O_SAT_THRUST,
 O_SAT_SERVO, O_E_Z, O_E_PSI, O_NEXT, O_TRANSFERRED, O_RATES, O_OUT_LEN) = (0, 4, 8, 9, 10, 12, 14, 16, 18, 19, 20, 21,
                                                                          22, 23, 24, 34, 44, 52)
NLPT, NLLS, PENDULUM, NLSD = range(4)


_NO_DERIVATIVE = np.zeros(3)


def reference_vector(ref) -> np.ndarray:
    """The reference point as the kernels take it (R_* layout: a copy of a
    :class:`~autopilot.control.reference.Reference` 's ``packed``, writable as every other, so the kernels keep one
    compiled signature); missing ``jerk``/``snap`` count as zero."""
    if type(ref) is Reference and ref.packed is not None:
        return ref.packed.copy()
    jerk, snap = getattr(ref, "jerk", None), getattr(ref, "snap", None)
    return np.concatenate((ref.pos, ref.vel, ref.acc, _NO_DERIVATIVE if jerk is None else jerk,
                           _NO_DERIVATIVE if snap is None else snap, (ref.psi, ref.psi_dot, ref.psi_ddot)),
                          dtype=float)


def state_vector(cs: CascadeState) -> np.ndarray:
    """The controller state as the kernels take it (S_* layout)."""
    thrust = cs.thrust.tolist() if type(cs.thrust) is np.ndarray else list(cs.thrust)
    if len(thrust) != S_LEN - S_THRUST:
        raise ValueError(f"CascadeState.thrust must hold 2 thrusts, got {len(thrust)}")
    return np.array([cs.z, cs.psi, cs.x, cs.y, cs.load_x, cs.load_y, cs.d_x, cs.d_y, *thrust], dtype=float)


def state_from_vector(mode: str, s: np.ndarray) -> CascadeState:
    v = s.tolist()
    return CascadeState(mode, v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], s[S_THRUST:].copy())


def _gain_row(outer: OuterGains, inner) -> np.ndarray:
    return np.array([inner.z.kp, inner.z.ki, inner.z.kd, inner.phi.kp, inner.phi.kd, inner.theta.kp, inner.theta.kd,
                     inner.psi.kp, inner.psi.ki, inner.psi.kd, inner.alpha.kp, inner.alpha.kd,
                     outer.x.kp, outer.x.ki, outer.x.kd, outer.y.kp, outer.y.ki, outer.y.kd, outer.load.kp,
                     outer.load.ki, outer.d.kp, outer.d.ki, outer.d.kd, outer.swing.kp, outer.swing.kd,
                     outer.accel_limit], dtype=float)


_PACKED: dict[int, tuple] = {}


def packed_gains(gains: GainSet) -> tuple[np.ndarray, np.ndarray]:
    """(table, options): one G_* row per mode of :data:`MODES` (NaN where the set has no gains) and the O_* options.

    Packed once per gain set (kept while the set lives).
    """
    hit = _PACKED.get(id(gains))
    if hit is not None and hit[0] is gains:
        return hit[1], hit[2]
    table = np.full((len(MODES), G_LEN), np.nan)
    for i, mode in enumerate(MODES):
        if mode in gains.modes:
            table[i] = _gain_row(gains.outer(mode), gains.inner_for(mode))
    opts = np.array([gains.max_tilt, gains.thrust_floor, gains.integrator_limit, gains.level3_solution,
                     gains.thrust_filter_tau, 1.0 if gains.level2_inertia == "free_load" else 0.0])
    _PACKED[id(gains)] = (gains, table, opts)
    return table, opts


_MODEL_VECTORS: dict[int, tuple] = {}


def model_vector(model: TiltrotorModel) -> np.ndarray:
    """The nominal model's figures the levels use (P_* layout), packed once per model."""
    hit = _MODEL_VECTORS.get(id(model))
    if hit is not None and hit[0] is model:
        return hit[1]
    p = model.params
    v = np.concatenate([[p.l, p.g, p.beta, drag_torque_ratio(p), p.d_y, p.d_z], np.asarray(p.mu, float),
                        np.asarray(p.u_min, float), np.asarray(p.u_max, float)])
    _MODEL_VECTORS[id(model)] = (model, v)
    return v


_MODE_INDEX = {m: i for i, m in enumerate(MODES)}


def _mode_index(mode: str) -> int:
    try:
        return _MODE_INDEX[mode]
    except KeyError:
        raise ValueError(f"unknown cascade mode {mode!r} (known: {', '.join(MODES)})") from None


# ---------------------------------------------------------------------------- the levels, compiled

@kernel
def sigma(p):
    """Saturation of (4.47), keeping arcsin defined."""
    return 1.0 if p > 1.0 else (-1.0 if p < -1.0 else p)


@kernel
def _clamp(v, lim):
    """max(-lim, min(lim, v)) with Python's argument order (a NaN clamps to +lim)."""
    m = v if v < lim else lim
    return m if m > -lim else -lim


@kernel
def _floored(v, floor):
    """max(v, floor) with Python's argument order: the thrust memory floored (a saturated rotor gives 0)."""
    return v if not floor > v else floor


@kernel
def solution2_attitude(c1, c2, psi):
    """Exact inverse of (4.64) for any yaw: (phi, theta, saturated).

    From s_psi s_phi + c_psi s_theta c_phi = c1 and s_psi s_theta c_phi - c_psi s_phi = c2
    follow sin(phi) = c1 s_psi - c2 c_psi and sin(theta) cos(phi) = c1 c_psi + c2 s_psi
    (model notes; replaces the garbled 4.65-4.67). Arguments outside [-1, 1] are
    saturated by sigma (4.47) and reported.
    """
    sp, cp = math.sin(psi), math.cos(psi)
    s_phi = c1 * sp - c2 * cp
    phi = math.asin(sigma(s_phi))
    c = math.cos(phi)
    arg = (c1 * cp + c2 * sp) / (c if not 1e-6 > c else 1e-6)
    return phi, math.asin(sigma(arg)), abs(s_phi) > 1.0 or abs(arg) > 1.0


@kernel
def solution1_attitude(ups1_h1, ups2_h2, phi, psi, fz, floor):
    """(4.61): theta = asin(sigma((U1 + h1) / (c_psi c_phi f_z))), phi = asin(sigma((U2 + h2) / (-c_psi f_z))).

    Valid for psi near 0 only (section 4.3.3, Solution 1).
    """
    cp, cf = math.cos(psi), math.cos(phi)
    den_t = cp * cf * fz
    den_p = -cp * fz
    den_t = den_t if abs(den_t) > floor else math.copysign(floor, den_t if den_t != 0.0 else 1.0)
    den_p = den_p if abs(den_p) > floor else math.copysign(floor, den_p if den_p != 0.0 else -1.0)
    arg_t, arg_p = ups1_h1 / den_t, ups2_h2 / den_p
    return math.asin(sigma(arg_p)), math.asin(sigma(arg_t)), abs(arg_t) > 1.0 or abs(arg_p) > 1.0


@kernel
def load_relative_kernel(q, qd, l, R, W):
    """d = R_IB d4 (4.82) and its time derivative d_dot = R_IB (omega x d4 + L gamma_dot)."""
    d4 = load_offset_kernel(q[8], q[9], l)
    w = matvec(W, qd[3:6])
    d4_dot = matvec(load_offset_jacobian_kernel(q[8], q[9], l), qd[8:10])
    v = np.empty(3)
    v[0] = w[1] * d4[2] - w[2] * d4[1] + d4_dot[0]
    v[1] = w[2] * d4[0] - w[0] * d4[2] + d4_dot[1]
    v[2] = w[0] * d4[1] - w[1] * d4[0] + d4_dot[2]
    return matvec(R, d4), matvec(R, v)


@kernel
def reference_load_offset_kernel(ref, l, gravity):
    """:func:`reference_load_offset` on a packed reference (R_* layout)."""
    acc, jerk, snap = ref[R_ACC:R_ACC + 3], ref[R_JERK:R_JERK + 3], ref[R_SNAP:R_SNAP + 3]
    w0, w1, w2 = acc[0], acc[1], acc[2] + gravity
    nw = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    wj = w0 * jerk[0] + w1 * jerk[1] + w2 * jerk[2]
    lg = l / nw
    d_ref = np.empty(2)
    d_dot = np.empty(2)
    for i, wi in ((0, w0), (1, w1)):
        d_ref[i] = -l * wi / nw + lg * lg * snap[i]
        d_dot[i] = -l * (jerk[i] / nw - wi * wj / nw ** 3)
    return d_ref, d_dot


@kernel
def outer_acceleration_kernel(mode, g, q, qd, ref, s, d, d_dot, l, gravity):
    """Level-3 demand v = [v_x, v_y] of ``mode`` and its integrand rates (S_* layout, NaN: none).

    NLPT (4.79)-(4.80), NLLS (4.83)-(4.84), PENDULUM (4.85)-(4.90) with d_ref = a l^2 / (g d_z)
    (4.89). NLSD: the NLPT demand plus the ``swing`` gains on the load offset and its rate about
    :func:`reference_load_offset`, the feedback part bounded in norm by ``accel_limit`` (no
    integrand rates while bounded: conditional integration).
    """
    rates = np.full(8, np.nan)
    v = np.empty(2)
    e = (q[0] - ref[R_POS], q[1] - ref[R_POS + 1])
    e_dot = (qd[0] - ref[R_VEL], qd[1] - ref[R_VEL + 1])
    acc = (ref[R_ACC], ref[R_ACC + 1])
    kp = (g[G_X_KP], g[G_Y_KP])
    ki = (g[G_X_KI], g[G_Y_KI])
    kd = (g[G_X_KD], g[G_Y_KD])
    if mode == PENDULUM:
        d_z = d[2] if abs(d[2]) > 1e-3 else math.copysign(1e-3, d[2] if d[2] != 0.0 else 1.0)
        for i in range(2):
            a = acc[i] + kp[i] * e[i] + kd[i] * e_dot[i]
            d_ref = a * l * l / (gravity * d_z)
            e_d = d[i] - d_ref
            v[i] = g[G_D_KD] * d_dot[i] + g[G_D_KP] * e_d + g[G_D_KI] * s[6 + i]
            rates[6 + i] = e_d
        return v, rates
    if mode == NLSD:
        d_ref, d_dot_ref = reference_load_offset_kernel(ref, l, gravity)
        fb = np.empty(2)
        for i in range(2):
            fb[i] = (kd[i] * e_dot[i] + kp[i] * e[i] + ki[i] * s[2 + i] + g[G_SW_KP] * (d[i] - d_ref[i])
                     + g[G_SW_KD] * (d_dot[i] - d_dot_ref[i]))
        n = math.hypot(fb[0], fb[1])
        if n > g[G_ACCEL_LIMIT]:
            for i in range(2):
                v[i] = acc[i] + fb[i] * (g[G_ACCEL_LIMIT] / n)
            return v, rates
        for i in range(2):
            v[i] = acc[i] + fb[i]
            rates[2 + i] = e[i]
        return v, rates
    for i in range(2):
        v[i] = acc[i] + kd[i] * e_dot[i] + kp[i] * e[i] + ki[i] * s[2 + i]
        rates[2 + i] = e[i]
    if mode == NLLS:
        for i in range(2):
            v[i] = v[i] + g[G_LOAD_KP] * d_dot[i] + g[G_LOAD_KI] * s[4 + i]
            rates[4 + i] = d_dot[i]
    return v, rates


@kernel
def bumpless_transfer_kernel(old_mode, new_mode, table, lim, q, qd, ref, s, d, d_dot, l, gravity):
    """Controller state for ``new_mode`` whose level-3 demand equals the old mode's now.

    The old law's demand is computed from the current state; the new law's integrator (position
    error for NLPT/NLLS/NLSD, load offset for PENDULUM) absorbs the difference, within the
    anti-windup clamp. Where the new law has no integral gain, the demand is allowed to step.
    """
    v_old, _ = outer_acceleration_kernel(old_mode, table[old_mode], q, qd, ref, s, d, d_dot, l, gravity)
    new = s.copy()
    new[2:8] = 0.0
    g = table[new_mode]
    v_new, _ = outer_acceleration_kernel(new_mode, g, q, qd, ref, new, d, d_dot, l, gravity)
    if new_mode == PENDULUM:
        if g[G_D_KI] != 0:
            for i in range(2):
                val = (v_old[i] - v_new[i]) / g[G_D_KI]
                new[6 + i] = -lim if val < -lim else (lim if val > lim else val)
    else:
        for i, ki in ((0, g[G_X_KI]), (1, g[G_Y_KI])):
            val = (v_old[i] - v_new[i]) / ki if ki != 0 else 0.0
            new[2 + i] = -lim if val < -lim else (lim if val > lim else val)
    return new


_LEVEL3 = np.array([0, 1, 8, 9])     # x, y, gamma_1, gamma_2
_LEVEL1 = np.array([2, 3, 6, 7])     # z, phi, alpha_R, alpha_L


@kernel
def christoffel_times(K, q, v, w):
    """C(q, v) w for the Christoffel matrix of (2.46), from the Coriolis vector c(q, v) = C(q, v) v alone.

    C is Christoffel-consistent (C(q, v) w = C(q, w) v, :meth:`dynamics.model.TiltrotorModel.coriolis_matrix`),
    so c(q, v + w) = c(q, v) + c(q, w) + 2 C(q, v) w: three recursive Newton-Euler passes without gravity
    (:func:`dynamics.compiled.bias_force`).
    """
    vw = v + w
    return 0.5 * ((bias_force(K, q, vw, 10, 0.0) - bias_force(K, q, v, 10, 0.0)) - bias_force(K, q, w, 10, 0.0))


@kernel
def nominal_terms(K, x):
    """The nominal model's terms of (2.66) the three levels use, at the estimate x = [q, q_dot].

    Returns M(q); G(q); C(q, q_dot) q_dot (level 1); the block products C[I3, I3] q_dot[I3] over
    I3 = x, y, gamma_1, gamma_2 (level 3, 4.53) and C[:, theta..psi] q_dot[theta..psi] (level 2, 4.42), each as
    C(q, q_dot) w with w the rates of those coordinates (zeros elsewhere). ``K``: the compiled model's parameters
    (:func:`dynamics.compiled.model_parameters`).
    """
    q, qd = x[:10], x[10:]
    w3 = np.zeros(10)
    for i in _LEVEL3:
        w3[i] = qd[i]
    w2 = np.zeros(10)
    w2[4], w2[5] = qd[4], qd[5]
    # one tree for G, c = C qd and the bias passes of christoffel_times(qd, w3) and (qd, w2)
    rates = np.zeros((6, 10))
    rates[1], rates[2], rates[3], rates[4], rates[5] = qd, qd + w3, w3, qd + w2, w2
    gravity = np.zeros(6)
    gravity[0] = K[_K_GRAVITY]
    M, b = mass_matrix_and_bias_forces(K, q, rates, gravity)
    return M, b[0], b[1], 0.5 * ((b[2] - b[1]) - b[3]), 0.5 * ((b[4] - b[1]) - b[5])


@kernel
def level3_kernel(mode, old_mode, x, ref, M, G, c_level3, P, table, opts, s):
    """Level 3, (4.53)-(4.80): (phi_ref, theta_ref, v, U, rates, saturated, state after any transfer).

    The mode's acceleration demand v (4.79)-(4.90) is mapped through the x, y rows of the reduced
    model over [x, y, gamma_1, gamma_2] (4.53)-(4.58) to the horizontal world force
    U = Delta^-1 (v - b); the attitude that points the body thrust f^B (2.53)-(2.54) along it comes
    from Solution 1 (4.59)-(4.61, psi near 0) or the exact inverse of Solution 2 (4.62)-(4.64),
    then is clamped to ``max_tilt``.
    """
    q, qd = x[:10], x[10:]
    phi, theta, psi = q[3], q[4], q[5]
    l, gravity, floor = P[P_L], P[P_G], opts[O_FLOOR]
    R = rotation_body_to_world_kernel(phi, theta, psi)
    W = euler_rate_matrix_kernel(phi, theta)
    d, d_dot = load_relative_kernel(q, qd, l, R, W)
    if mode != old_mode:
        s = bumpless_transfer_kernel(old_mode, mode, table, opts[O_INTEGRATOR_LIMIT], q, qd, ref, s, d, d_dot, l,
                                     gravity)
    v_xy, rates = outer_acceleration_kernel(mode, table[mode], q, qd, ref, s, d, d_dot, l, gravity)
    Mb = np.empty((4, 4))
    hb = np.empty(4)
    for i in range(4):
        for j in range(4):
            Mb[i, j] = M[_LEVEL3[i], _LEVEL3[j]]
        hb[i] = c_level3[_LEVEL3[i]] + G[_LEVEL3[i]]
    Mb_inv = lu_solve(Mb, np.eye(4))
    delta3 = np.ascontiguousarray(Mb_inv[:2, :2])
    b3 = matvec(-Mb_inv[:2, 2:], hb[2:])
    ups = lu_solve_vector(delta3, v_xy - b3)
    f_r, f_l = _floored(s[S_THRUST], floor), _floored(s[S_THRUST + 1], floor)
    fb = body_thrust_kernel(q[6], q[7], f_r, f_l, P[P_BETA])     # (4.56)
    fz = fb[2] if not floor > fb[2] else floor
    cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    tx_xy = cp * ct * fb[0] + (cp * st * sf - sp * cf) * fb[1]
    ty_xy = sp * ct * fb[0] + (sp * st * sf + cp * cf) * fb[1]
    if opts[O_SOLUTION] == 1:
        h1 = hb[0] - (tx_xy + sp * sf * fb[2])
        h2 = hb[1] - (ty_xy + sp * st * cf * fb[2])
        phi_ref, theta_ref, sat = solution1_attitude(ups[0] + h1, ups[1] + h2, phi, psi, fz, floor)
    else:
        h1 = hb[0] - tx_xy
        h2 = hb[1] - ty_xy
        phi_ref, theta_ref, sat = solution2_attitude((ups[0] + h1) / fz, (ups[1] + h2) / fz, psi)
    max_tilt = opts[O_MAX_TILT]
    if abs(phi_ref) > max_tilt or abs(theta_ref) > max_tilt:
        sat = True
        phi_ref = max(-max_tilt, min(max_tilt, phi_ref))
        theta_ref = max(-max_tilt, min(max_tilt, theta_ref))
    return phi_ref, theta_ref, v_xy, ups, rates, sat, s


@kernel
def level2_kernel(mode, x, ref, M, G, c_level2, P, table, opts, s, theta_ref):
    """Level 2, (4.39)-(4.52): (alpha_R,ref, alpha_L,ref, torque theta, torque psi, saturated, e_psi).

    The theta and psi rows of the attitude dynamics in Euler torques, J W_eta (4.40) with h_5, h_6
    of (4.42), give the torque demand Upsilon_2 = M_bar [v_5, v_6] (4.50) of the PD on theta and the
    PID on psi (wrapped error); the tilts that produce it follow from the rotor thrusts through the
    arcsin of (4.48)-(4.49), saturated by sigma (4.47). ``free_load`` picks the attitude inertia
    with the load hinge free, M_ee - M_eg M_gg^-1 M_ge, instead of the locked J of (2.35).
    """
    q, qd = x[:10], x[10:]
    g = table[mode]
    floor = opts[O_FLOOR]
    f_r, f_l = _floored(s[S_THRUST], floor), _floored(s[S_THRUST + 1], floor)
    theta, psi, ar, al = q[4], q[5], q[6], q[7]
    beta, kb = P[P_BETA], P[P_KB]
    sb, cb = math.sin(beta), math.cos(beta)
    e_theta = theta - theta_ref
    e_psi = wrap_angle_kernel(psi - ref[R_PSI])
    v5 = g[G_TH_KD] * qd[4] + g[G_TH_KP] * e_theta
    v6 = (ref[R_PSI_DDOT] + g[G_PSI_KD] * (qd[5] - ref[R_PSI_DOT]) + g[G_PSI_KP] * e_psi
          + g[G_PSI_KI] * s[1])
    W = euler_rate_matrix_kernel(q[3], q[4])
    w_inv_t = lu_solve(np.ascontiguousarray(W.T), np.eye(3))
    m_eta = np.ascontiguousarray(M[3:6, 3:6])
    if opts[O_FREE_LOAD] != 0.0:
        m_eta = m_eta - matmul(np.ascontiguousarray(M[3:6, 8:10]),
                               lu_solve(np.ascontiguousarray(M[8:10, 8:10]), np.ascontiguousarray(M[8:10, 3:6])))
    j_w = matmul(w_inv_t, m_eta)                      # J W_eta (4.40)
    c_bar = matvec(w_inv_t, c_level2[3:6])            # rows of W^-T C (4.42) times [theta_dot, psi_dot]
    g_bar = matvec(w_inv_t, G[3:6])
    diff = -math.cos(ar) * f_r + math.cos(al) * f_l
    h5 = c_bar[1] + g_bar[1] + kb * sb * diff         # (4.42)
    h6 = c_bar[2] + g_bar[2] + kb * cb * diff
    tq5 = (j_w[1, 1] * v5 + j_w[1, 2] * v6) + h5         # Upsilon_2 (4.50) + h
    tq6 = (j_w[2, 1] * v5 + j_w[2, 2] * v6) + h6
    dy, dz = P[P_DY], P[P_DZ]
    arg_r = (tq5 / dz + tq6 / dy) / (2.0 * f_r)
    arg_l = (tq5 / dz - tq6 / dy) / (2.0 * f_l)
    sat = abs(arg_r) > 1.0 or abs(arg_l) > 1.0
    return math.asin(sigma(arg_r)), math.asin(sigma(arg_l)), tq5, tq6, sat, e_psi    # (4.48), (4.49)


@kernel
def level1_kernel(mode, x, ref, M, G, c_all, K, P, table, s, phi_ref, alpha_ref_r, alpha_ref_l):
    """Level 1, (4.27)-(4.37): (u, u_raw, thrust saturated, servo saturated, e_z).

    The outputs' accelerations are Delta u + b with Delta, b the rows of M^-1 B and
    M^-1 (-C q_dot - mu q_dot - G) (4.32)-(4.33); u = Delta^-1 (v - b) (4.37) makes them equal the
    PID on z and the PDs on phi, alpha_R, alpha_L (4.35)-(4.36); then u is saturated to the
    actuator limits of section 2.6.
    """
    q, qd = x[:10], x[10:]
    g = table[mode]
    e_z = q[2] - ref[R_POS + 2]
    v = np.empty(4)
    v[0] = ref[R_ACC + 2] + g[G_Z_KD] * (qd[2] - ref[R_VEL + 2]) + g[G_Z_KP] * e_z + g[G_Z_KI] * s[0]
    v[1] = g[G_PHI_KD] * qd[3] + g[G_PHI_KP] * (q[3] - phi_ref)
    v[2] = g[G_AL_KD] * qd[6] + g[G_AL_KP] * (q[6] - alpha_ref_r)
    v[3] = g[G_AL_KD] * qd[7] + g[G_AL_KP] * (q[7] - alpha_ref_l)
    rhs = np.empty((10, 5))
    rhs[:, :4] = input_matrix(K, q)
    for i in range(10):
        rhs[i, 4] = -c_all[i] - P[P_MU + i] * qd[i] - G[i]
    sol = lu_solve(M, rhs)
    delta1 = np.empty((4, 4))
    for i in range(4):
        delta1[i] = sol[_LEVEL1[i], :4]
        v[i] = v[i] - sol[_LEVEL1[i], 4]                # v - b (4.33)
    u_raw = lu_solve_vector(delta1, v)
    u = np.minimum(np.maximum(u_raw, P[P_UMIN:P_UMIN + 4]), P[P_UMAX:P_UMAX + 4])
    return u, u_raw, u[0] != u_raw[0] or u[1] != u_raw[1], u[2] != u_raw[2] or u[3] != u_raw[3], e_z


@kernel
def cascade_kernel(mode, old_mode, x, ref, K, P, table, opts, s, dt, out):
    """One step of the cascade on packed inputs, written into ``out``: the O_* output vector (see
    :func:`cascade_step`; the caller's new array, cheaper than the kernel's own result).

    The nominal model's terms at the estimate (:func:`nominal_terms`), level 3, level 2, level 1, then the integrators (forward Euler, clamped to
    ``integrator_limit``) advance only where no limit in their own chain is active: the thrusts
    for z; the tilt arcsin, the servos or the thrusts for psi; the attitude or the thrusts for
    level 3. The thrust memory is low-passed with ``thrust_filter_tau``.
    """
    M, G, c_all, c_level3, c_level2 = nominal_terms(K, x)
    phi_ref, theta_ref, v_xy, ups, rates, sat3, s = level3_kernel(mode, old_mode, x, ref, M, G, c_level3, P, table,
                                                                  opts, s)
    ar_ref, al_ref, tq5, tq6, sat2, e_psi = level2_kernel(mode, x, ref, M, G, c_level2, P, table, opts, s, theta_ref)
    u, u_raw, sat_f, sat_s, e_z = level1_kernel(mode, x, ref, M, G, c_all, K, P, table, s, phi_ref, ar_ref, al_ref)
    lim, tau = opts[O_INTEGRATOR_LIMIT], opts[O_THRUST_TAU]
    lam = 1.0 if tau <= 0 else (dt / tau if dt / tau < 1.0 else 1.0)
    nxt = s.copy()
    for i in range(2):
        nxt[S_THRUST + i] = s[S_THRUST + i] + lam * (u[i] - s[S_THRUST + i])
    if not sat_f:
        nxt[0] = _clamp(s[0] + e_z * dt, lim)
    if not (sat2 or sat_s or sat_f):
        nxt[1] = _clamp(s[1] + e_psi * dt, lim)
    if not (sat3 or sat_f):
        for k in range(2, 8):
            if not math.isnan(rates[k]):
                nxt[k] = _clamp(s[k] + rates[k] * dt, lim)
    out[O_U:O_U + 4] = u
    out[O_U_RAW:O_U_RAW + 4] = u_raw
    out[O_PHI_REF], out[O_THETA_REF] = phi_ref, theta_ref
    out[O_ALPHA_REF], out[O_ALPHA_REF + 1] = ar_ref, al_ref
    out[O_ACCEL:O_ACCEL + 2] = v_xy
    out[O_FORCE:O_FORCE + 2] = ups
    out[O_TORQUE], out[O_TORQUE + 1] = tq5, tq6
    out[O_SAT3], out[O_SAT2], out[O_SAT_THRUST], out[O_SAT_SERVO] = sat3, sat2, sat_f, sat_s
    out[O_E_Z], out[O_E_PSI] = e_z, e_psi
    out[O_NEXT:O_NEXT + S_LEN] = nxt
    out[O_TRANSFERRED:O_TRANSFERRED + S_LEN] = s
    out[O_RATES:O_RATES + 8] = rates


# ---------------------------------------------------------------------------- the Python face

@dataclass(frozen=True)
class CascadeTerms:
    """The nominal model at the estimate, shared by the three levels (:func:`nominal_terms`).

    ``x`` = [q, q_dot] (2.63), contiguous; ``R``: R_IB (A.7); ``W``: W_eta (2.39); ``M``, ``G``: mass matrix and
    gravity of (2.66); ``c``: C(q, q_dot) q_dot; ``c_level3``, ``c_level2``: the Coriolis block products of
    levels 3 and 2; ``f_r``, ``f_l``: the thrust memory floored at ``thrust_floor``, the divisors of (4.48),
    (4.49), (4.61), (4.64).
    """

    x: np.ndarray
    R: np.ndarray
    W: np.ndarray
    M: np.ndarray
    G: np.ndarray
    c: np.ndarray
    c_level3: np.ndarray
    c_level2: np.ndarray
    f_r: float
    f_l: float

    @property
    def q(self) -> np.ndarray:
        return self.x[:10]

    @property
    def qd(self) -> np.ndarray:
        return self.x[10:]


def cascade_terms(x: np.ndarray, model: TiltrotorModel, cs: CascadeState, floor: float) -> CascadeTerms:
    """Evaluate :class:`CascadeTerms` at the estimate ``x`` with the thrust memory of ``cs``."""
    x = np.ascontiguousarray(x, dtype=float)
    M, G, c, c3, c2 = nominal_terms(model._kernel_params, x)
    return CascadeTerms(x=x, R=rotation_body_to_world_kernel(x[3], x[4], x[5]), W=euler_rate_matrix_kernel(x[3], x[4]),
                        M=M, G=G, c=c, c_level3=c3, c_level2=c2, f_r=_floored(float(cs.thrust[0]), floor),
                        f_l=_floored(float(cs.thrust[1]), floor))


@dataclass(frozen=True)
class Level3Output:
    """Level 3: the attitude references, the acceleration demand and its integrand rates.

    ``accel_xy`` is v of the mode, ``force_xy`` the U = Delta^-1 (v - b) of (4.58) that
    the attitude must give; ``state`` is the controller state after any bumpless transfer.
    """

    phi_ref: float
    theta_ref: float
    accel_xy: np.ndarray
    force_xy: np.ndarray
    rates: dict
    saturated: bool
    state: CascadeState


@dataclass(frozen=True)
class Level2Output:
    """Level 2: the tilt references (4.48)-(4.49), whether arcsin saturated (4.47), the yaw error.

    ``torque`` is (Upsilon_2 + h) of (4.50)-(4.51), the theta and psi torques the tilts must give.
    """

    alpha_ref: tuple[float, float]
    torque: tuple[float, float]
    saturated: bool
    e_psi: float


@dataclass(frozen=True)
class Level1Output:
    """Level 1: the saturated and raw command (4.37), which actuators saturated, the altitude error."""

    u: np.ndarray
    u_raw: np.ndarray
    thrust_saturated: bool
    servo_saturated: bool
    e_z: float


def _rates_dict(rates: np.ndarray) -> dict:
    return {STATE_FIELDS[k]: float(rates[k]) for k in range(2, 8) if not math.isnan(rates[k])}


_LAST_PACKED = [(None, None, "", 0, None, None, None)]     # (model, gains, mode, its packed inputs) of the last step


def _packed(mode: str, model: TiltrotorModel, gains: GainSet, ref):
    """(mode index, reference, model, gain table, options) as the kernels take them (model and gains packed once
    per set, :func:`model_vector`, :func:`packed_gains`; the last step's checked first)."""
    last = _LAST_PACKED[0]
    if not (last[0] is model and last[1] is gains and last[2] == mode):
        if mode not in gains.modes:
            gains.outer(mode)                  # ParamError: the set has no gains for it
        last = _LAST_PACKED[0] = (model, gains, mode, _mode_index(mode), model_vector(model), *packed_gains(gains))
    return last[3], reference_vector(ref), last[4], last[5], last[6]


def level3_attitude(mode: str, terms: CascadeTerms, ref, model: TiltrotorModel, gains: GainSet,
                    cs: CascadeState) -> Level3Output:
    """Level 3 (:func:`level3_kernel`); a mode change first moves the state through the bumpless transfer."""
    m, r, P, table, opts = _packed(mode, model, gains, ref)
    phi_ref, theta_ref, v, ups, rates, sat, s = level3_kernel(m, _mode_index(cs.mode), terms.x, r, terms.M, terms.G,
                                                              terms.c_level3, P, table, opts, state_vector(cs))
    return Level3Output(phi_ref=phi_ref, theta_ref=theta_ref, accel_xy=v, force_xy=ups, rates=_rates_dict(rates),
                        saturated=bool(sat), state=cs if mode == cs.mode else state_from_vector(mode, s))


def level2_tilt(mode: str, terms: CascadeTerms, ref, model: TiltrotorModel, gains: GainSet, cs: CascadeState,
                theta_ref: float) -> Level2Output:
    """Level 2 (:func:`level2_kernel`)."""
    m, r, P, table, opts = _packed(mode, model, gains, ref)
    ar, al, tq5, tq6, sat, e_psi = level2_kernel(m, terms.x, r, terms.M, terms.G, terms.c_level2, P, table, opts,
                                                 state_vector(cs), float(theta_ref))
    return Level2Output(alpha_ref=(ar, al), torque=(tq5, tq6), saturated=bool(sat), e_psi=e_psi)


def level1_input(mode: str, terms: CascadeTerms, ref, model: TiltrotorModel, gains: GainSet, cs: CascadeState,
                 phi_ref: float, alpha_ref: tuple[float, float]) -> Level1Output:
    """Level 1 (:func:`level1_kernel`)."""
    m, r, P, table, _ = _packed(mode, model, gains, ref)
    u, u_raw, sat_f, sat_s, e_z = level1_kernel(m, terms.x, r, terms.M, terms.G, terms.c, model._kernel_params, P,
                                                table, state_vector(cs), float(phi_ref), float(alpha_ref[0]),
                                                float(alpha_ref[1]))
    return Level1Output(u=u, u_raw=u_raw, thrust_saturated=bool(sat_f), servo_saturated=bool(sat_s), e_z=e_z)


def load_relative(q: np.ndarray, qd: np.ndarray, l: float) -> tuple[np.ndarray, np.ndarray]:
    """d = R_IB d4 (4.82) and d_dot (:func:`load_relative_kernel`) at the state (q, q_dot)."""
    q, qd = np.ascontiguousarray(q, dtype=float), np.ascontiguousarray(qd, dtype=float)
    return load_relative_kernel(q, qd, float(l), rotation_body_to_world_kernel(q[3], q[4], q[5]),
                                euler_rate_matrix_kernel(q[3], q[4]))


def reference_load_offset(ref, l: float, gravity: float) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal load offset d_ref (m) and its rate (m/s) that the reference's own motion drives (NLSD).

    The load hangs from the vehicle like a pendulum; the load position is a flat output, so a
    vehicle flying the reference with acceleration a, jerk j, snap s carries its load at
    d = -l w / |w|, w = a + g e_z (the cable along the specific force, as at hover, where it
    hangs plumb), plus the pendulum's lag: per axis d_ddot + (g/l) d = -a gives, to second
    order, d = -(l/g) a + (l/g)^2 s (|w| in place of g). d_dot_ref is the time derivative of
    -l w / |w| (the snap term's rate, which needs the fifth derivative, is left out).
    A reference without ``jerk`` or ``snap`` counts them as zero.
    """
    r = np.zeros(R_LEN)
    r[R_ACC:R_ACC + 3] = ref.acc
    for key, at in (("jerk", R_JERK), ("snap", R_SNAP)):
        if getattr(ref, key, None) is not None:
            r[at:at + 3] = getattr(ref, key)
    return reference_load_offset_kernel(r, float(l), float(gravity))


def outer_acceleration(mode: str, g: OuterGains, q, qd, ref, cs: CascadeState, d, d_dot, l: float,
                       gravity: float) -> tuple[np.ndarray, dict]:
    """Level-3 demand v and its integrand rates of ``mode`` with the outer gains ``g`` (:func:`outer_acceleration_kernel`)."""
    zero = PID()
    row = _gain_row(g, InnerGains(zero, zero, zero, zero, zero))
    r = np.zeros(R_LEN)
    r[R_POS:R_POS + 3], r[R_VEL:R_VEL + 3], r[R_ACC:R_ACC + 3] = ref.pos, ref.vel, ref.acc
    for key, at in (("jerk", R_JERK), ("snap", R_SNAP)):
        if getattr(ref, key, None) is not None:
            r[at:at + 3] = getattr(ref, key)
    v, rates = outer_acceleration_kernel(_mode_index(mode), row, np.asarray(q, float), np.asarray(qd, float), r,
                                         state_vector(cs), np.asarray(d, float), np.asarray(d_dot, float), float(l),
                                         float(gravity))
    return v, _rates_dict(rates)


_O_U, _O_NEXT_THRUST = slice(O_U, O_U + 4), slice(O_NEXT + S_THRUST, O_NEXT + S_LEN)    # of cascade_kernel's output


def cascade_step(x: np.ndarray, ref, model: TiltrotorModel, gains: GainSet, cs: CascadeState,
                 dt: float, mode: str | None = None) -> CascadeOutput:
    """One step of the cascade: state estimate x = [q, q_dot] (2.63), reference, nominal model.

    One compiled call, :func:`cascade_kernel`: the nominal model's terms at the estimate, level 3, level 2,
    level 1 and the integrators. Returns the saturated
    command and the state for the next step.
    """
    mode = mode or cs.mode
    return output_from_vector(mode, cascade_output_vector(x, ref, model, gains, mode, cs.mode, state_vector(cs), dt))


def cascade_output_vector(x: np.ndarray, ref, model: TiltrotorModel, gains: GainSet, mode: str, state_mode: str,
                          s: np.ndarray, dt: float) -> np.ndarray:
    """:func:`cascade_kernel` 's output (O_* layout, a new array) in ``mode`` from the state vector ``s`` that
    ``state_mode`` left (read only: :func:`state_vector` 's, or a step's ``O_NEXT`` part)."""
    x = np.ascontiguousarray(x, dtype=float)
    if x.shape != (20,):
        raise ValueError(f"the cascade's estimate is x = [q, q_dot], 20 values; got shape {x.shape}")
    m, r, P, table, opts = _packed(mode, model, gains, ref)
    o = np.empty(O_OUT_LEN)
    _cascade_kernel(m, _mode_index(state_mode), x, r, model._kernel_params, P, table, opts, s, float(dt), o)
    return o


#: cascade_kernel at cascade_output_vector's one call site: the estimate converted there, the rest packed here
_cascade_kernel = entry_on_first_call(cascade_kernel, globals(), "_cascade_kernel")


def output_from_vector(mode: str, o: np.ndarray) -> CascadeOutput:
    """The :class:`CascadeOutput` of :func:`cascade_kernel` 's output vector ``o`` in ``mode``."""
    v = o.tolist()
    n = O_NEXT
    state = CascadeState(mode, v[n], v[n + 1], v[n + 2], v[n + 3], v[n + 4], v[n + 5], v[n + 6], v[n + 7],
                         o[_O_NEXT_THRUST].copy())
    # CascadeOutput(u, phi_ref, theta_ref, alpha_ref, accel_xy, saturated, state)
    return CascadeOutput(o[_O_U].copy(), v[O_PHI_REF], v[O_THETA_REF], (v[O_ALPHA_REF], v[O_ALPHA_REF + 1]),
                         (v[O_ACCEL], v[O_ACCEL + 1]), bool(v[O_SAT3] or v[O_SAT2] or v[O_SAT_THRUST] or v[O_SAT_SERVO]),
                         state)


def bumpless_transfer(cs: CascadeState, new_mode: str, gains: GainSet, x: np.ndarray, ref,
                      model: TiltrotorModel) -> CascadeState:
    """Controller state for ``new_mode`` whose level-3 demand equals ``cs.mode``'s at the estimate ``x``
    (:func:`bumpless_transfer_kernel`)."""
    _, r, P, table, opts = _packed(new_mode, model, gains, ref)
    x = np.ascontiguousarray(x, dtype=float)
    d, d_dot = load_relative(x[:10], x[10:], P[P_L])
    s = bumpless_transfer_kernel(_mode_index(cs.mode), _mode_index(new_mode), table, opts[O_INTEGRATOR_LIMIT],
                                 x[:10], x[10:], r, state_vector(cs), d, d_dot, P[P_L], P[P_G])
    return state_from_vector(new_mode, s)


class CascadeController:
    """The cascade with its state held between steps, for loops that run it at a fixed rate.

    The state is kept as the kernel's vector (S_* layout) and the last step as its output vector: ``state`` and
    ``last`` build their values when read, so a step builds none.

    Parameters
    ----------
    model : TiltrotorModel
        Nominal model the controller inverts (never the plant's true parameters).
    gains : GainSet
        Gains of :mod:`autopilot.control.gains`.
    mode : str
        ``"nlpt"``, ``"nlls"``, ``"pendulum"`` or ``"nlsd"``.
    initial_thrust : array of 2, optional
        Thrusts assumed applied before the first step (default: the hover equilibrium's).
    """

    def __init__(self, model: TiltrotorModel, gains: GainSet, mode: str = "nlpt", initial_thrust=None):
        if mode not in MODES:
            raise ValueError(f"unknown cascade mode {mode!r} (known: {', '.join(MODES)})")
        self.model = model
        self.gains = gains
        if initial_thrust is None:
            from dynamics.equilibrium import hover_equilibrium

            initial_thrust = hover_equilibrium(model).u[:2]
        self.state = CascadeState(mode=mode, thrust=np.array(initial_thrust, dtype=float))
        self._out: np.ndarray | None = None          # the last step's output vector
        self._out_mode = mode                        # and its mode

    @property
    def mode(self) -> str:
        return self._mode

    @property
    def state(self) -> CascadeState:
        """The controller memory (a new value each read)."""
        return state_from_vector(self._mode, self._s)

    @state.setter
    def state(self, cs: CascadeState) -> None:
        _mode_index(cs.mode)                  # ValueError for an unknown mode
        self._s, self._mode = state_vector(cs), cs.mode

    @property
    def last(self) -> CascadeOutput | None:
        """The last step (None before one, or after :meth:`forget_last`)."""
        return None if self._out is None else output_from_vector(self._out_mode, self._out)

    @property
    def last_u(self) -> np.ndarray | None:
        """The last step's saturated command (a copy), None before one."""
        return None if self._out is None else self._out[_O_U].copy()

    def forget_last(self) -> None:
        """Start afresh: no last step (a law entered from rest)."""
        self._out = None

    def step(self, x: np.ndarray, ref, dt: float, mode: str | None = None, model: TiltrotorModel | None = None
             ) -> np.ndarray:
        """:func:`cascade_step` from the held state in ``mode`` (default: the held one) on ``model`` (default: the
        controller's); holds the next state and returns the saturated command."""
        mode = mode or self._mode
        o = cascade_output_vector(x, ref, model or self.model, self.gains, mode, self._mode, self._s, dt)
        self._s, self._mode, self._out, self._out_mode = o[_O_NEXT_STATE], mode, o, mode   # o is never written again
        return o[_O_U].copy()


_O_NEXT_STATE = slice(O_NEXT, O_NEXT + S_LEN)
