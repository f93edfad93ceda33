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
from dataclasses import dataclass, field, replace

import numpy as np

from dynamics.kinematics import (body_thrust, drag_torque_ratio, euler_rate_matrix, load_offset, load_offset_jacobian,
                                 rotation_body_to_world, wrap_angle)
from dynamics.model import TiltrotorModel

from .gains import GainSet, OuterGains

MODES = ("nlpt", "nlls", "pendulum", "nlsd")

_I_LEVEL1 = [2, 3, 6, 7]     # z, phi, alpha_R, alpha_L
_I_LEVEL3 = [0, 1, 8, 9]     # x, y, gamma_1, gamma_2
_BLOCK3 = np.ix_(_I_LEVEL3, _I_LEVEL3)


def sigma(p: float) -> float:
    """Saturation of (4.47), keeping arcsin defined."""
    return 1.0 if p > 1.0 else (-1.0 if p < -1.0 else p)


@dataclass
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


@dataclass(frozen=True)
class CascadeOutput:
    """One control step: the actuator command and what the levels asked for."""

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


def solution2_attitude(c1: float, c2: float, psi: float) -> tuple[float, float, bool]:
    """Exact inverse of (4.64) for any yaw: (phi, theta, saturated).

    From s_psi s_phi + c_psi s_theta c_phi = c1 and s_psi s_theta c_phi - c_psi s_phi = c2
    follow sin(phi) = c1 s_psi - c2 c_psi and sin(theta) cos(phi) = c1 c_psi + c2 s_psi
    (model notes; replaces the garbled 4.65-4.67). Arguments outside [-1, 1] are
    saturated by sigma (4.47) and reported.
    """
    sp, cp = math.sin(psi), math.cos(psi)
    s_phi = c1 * sp - c2 * cp
    phi = math.asin(sigma(s_phi))
    arg = (c1 * cp + c2 * sp) / max(math.cos(phi), 1e-6)
    return phi, math.asin(sigma(arg)), abs(s_phi) > 1.0 or abs(arg) > 1.0


def solution1_attitude(ups1_h1: float, ups2_h2: float, phi: float, psi: float, fz: float,
                       floor: float) -> tuple[float, float, bool]:
    """(4.61): theta = asin(sigma((U1 + h1) / (c_psi c_phi f_z))), phi = asin(sigma((U2 + h2) / (-c_psi f_z))).

    Valid for psi near 0 only (section 4.3.3, Solution 1).
    """
    cp, cf = math.cos(psi), math.cos(phi)
    den_t = cp * cf * fz
    den_p = -cp * fz
    den_t = den_t if abs(den_t) > floor else math.copysign(floor, den_t or 1.0)
    den_p = den_p if abs(den_p) > floor else math.copysign(floor, den_p or -1.0)
    arg_t, arg_p = ups1_h1 / den_t, ups2_h2 / den_p
    return math.asin(sigma(arg_p)), math.asin(sigma(arg_t)), abs(arg_t) > 1.0 or abs(arg_p) > 1.0


def load_relative(q: np.ndarray, qd: np.ndarray, l: float, R: np.ndarray, W: np.ndarray):
    """d = R_IB d4 (4.82) and its time derivative d_dot = R_IB (omega x d4 + L gamma_dot)."""
    d4 = load_offset(q[8], q[9], l)
    w = W @ qd[3:6]
    d4_dot = load_offset_jacobian(q[8], q[9], l) @ qd[8:10]
    cross = np.array([w[1] * d4[2] - w[2] * d4[1], w[2] * d4[0] - w[0] * d4[2], w[0] * d4[1] - w[1] * d4[0]])
    return R @ d4, R @ (cross + d4_dot)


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
    acc = np.asarray(ref.acc, float)
    jerk = np.asarray(getattr(ref, "jerk", np.zeros(3)), float)
    snap = np.asarray(getattr(ref, "snap", np.zeros(3)), float)
    w = np.array([acc[0], acc[1], acc[2] + gravity])
    nw = float(np.linalg.norm(w))
    d_ref = -l * w / nw
    d_dot_ref = -l * (jerk / nw - w * float(w @ jerk) / nw ** 3)
    lg = l / nw
    return d_ref[:2] + lg * lg * snap[:2], d_dot_ref[:2]


def outer_acceleration(mode: str, g: OuterGains, q, qd, ref, cs: CascadeState, d, d_dot, l: float,
                       gravity: float) -> tuple[np.ndarray, dict]:
    """Level-3 acceleration demand v = [v_x, v_y] of the mode and its integrand rates.

    NLPT (4.79)-(4.80), NLLS (4.83)-(4.84), PENDULUM (4.85)-(4.90) with
    d_ref = a l^2 / (g d_z) (4.89). NLSD: the NLPT demand plus ``swing`` gains on the load
    offset and its rate about :func:`reference_load_offset`, the whole feedback part bounded
    in norm by ``accel_limit`` (no integrand rates while bounded: conditional integration).
    """
    e = np.array([q[0] - ref.pos[0], q[1] - ref.pos[1]])
    e_dot = np.array([qd[0] - ref.vel[0], qd[1] - ref.vel[1]])
    acc = np.array([ref.acc[0], ref.acc[1]])
    kp = np.array([g.x.kp, g.y.kp])
    ki = np.array([g.x.ki, g.y.ki])
    kd = np.array([g.x.kd, g.y.kd])
    if mode == "pendulum":
        a = acc + kp * e + kd * e_dot
        d_z = d[2] if abs(d[2]) > 1e-3 else math.copysign(1e-3, d[2] or 1.0)
        d_ref = a * l * l / (gravity * d_z)
        e_d = d[:2] - d_ref
        integ = np.array([cs.d_x, cs.d_y])
        v = g.d.kd * d_dot[:2] + g.d.kp * e_d + g.d.ki * integ
        return v, {"d_x": e_d[0], "d_y": e_d[1]}
    integ = np.array([cs.x, cs.y])
    if mode == "nlsd":
        d_ref, d_dot_ref = reference_load_offset(ref, l, gravity)
        fb = kd * e_dot + kp * e + ki * integ + g.swing.kp * (d[:2] - d_ref) + g.swing.kd * (d_dot[:2] - d_dot_ref)
        n = float(np.hypot(fb[0], fb[1]))
        if n > g.accel_limit:
            return acc + fb * (g.accel_limit / n), {}
        return acc + fb, {"x": e[0], "y": e[1]}
    v = acc + kd * e_dot + kp * e + ki * integ
    rates = {"x": e[0], "y": e[1]}
    if mode == "nlls":
        v = v + g.load.kp * d_dot[:2] + g.load.ki * np.array([cs.load_x, cs.load_y])
        rates.update(load_x=d_dot[0], load_y=d_dot[1])
    return v, rates


@dataclass(frozen=True)
class CascadeTerms:
    """The nominal model at the estimate, computed once per step and shared by the three levels.

    ``q``, ``qd``: the estimate x = [q, q_dot] (2.63); ``R``: R_IB (A.7); ``W``: W_eta (2.39);
    ``M``, ``C``, ``G``: mass, Coriolis and gravity terms of (2.66); ``f_r``, ``f_l``: the
    thrust memory floored at ``thrust_floor``, the divisors of (4.48), (4.49), (4.61), (4.64).
    """

    q: np.ndarray
    qd: np.ndarray
    R: np.ndarray
    W: np.ndarray
    M: np.ndarray
    C: np.ndarray
    G: np.ndarray
    f_r: float
    f_l: float


def cascade_terms(x: np.ndarray, model: TiltrotorModel, cs: CascadeState, floor: float) -> CascadeTerms:
    """Evaluate :class:`CascadeTerms` at the estimate ``x`` with the thrust memory of ``cs``."""
    q, qd = x[:10], x[10:]
    phi, theta, psi = q[3], q[4], q[5]
    return CascadeTerms(q=q, qd=qd, R=rotation_body_to_world(phi, theta, psi), W=euler_rate_matrix(phi, theta),
                        M=model.mass_matrix(q), C=model.coriolis_matrix(q, qd), G=model.gravity(q),
                        f_r=max(cs.thrust[0], floor), f_l=max(cs.thrust[1], floor))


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


def level3_attitude(mode: str, terms: CascadeTerms, ref, model: TiltrotorModel, gains: GainSet,
                    cs: CascadeState) -> Level3Output:
    """Level 3, (4.53)-(4.80): x, y (and the load) -> phi_ref, theta_ref.

    The mode's acceleration demand v (4.79)-(4.90) is mapped through the x, y rows of the
    reduced model over [x, y, gamma_1, gamma_2] (4.53)-(4.58) to the horizontal world force
    U = Delta^-1 (v - b); the attitude that points the body thrust f^B (2.53)-(2.54) along it
    comes from Solution 1 (4.59)-(4.61, psi near 0) or the exact inverse of Solution 2
    (4.62)-(4.64), then is clamped to ``max_tilt``. A mode change first moves the state
    through :func:`bumpless_transfer`.
    """
    p = model.params
    q, qd, M, C, G = terms.q, terms.qd, terms.M, terms.C, terms.G
    phi, theta, psi = q[3], q[4], q[5]
    floor = gains.thrust_floor
    d, d_dot = load_relative(q, qd, p.l, terms.R, terms.W)
    outer = gains.outer(mode)
    if mode != cs.mode:
        cs = bumpless_transfer(cs, mode, gains, q, qd, ref, d, d_dot, p.l, p.g)
    v_xy, rates3 = outer_acceleration(mode, outer, q, qd, ref, cs, d, d_dot, p.l, p.g)
    Mb = M[_BLOCK3]
    hb = C[_BLOCK3] @ qd[_I_LEVEL3] + G[_I_LEVEL3]
    Mb_inv = np.linalg.inv(Mb)
    delta3 = Mb_inv[:2, :2]
    b3 = -Mb_inv[:2, 2:] @ hb[2:]
    ups = np.linalg.solve(delta3, v_xy - b3)
    fb = body_thrust(q[6], q[7], terms.f_r, terms.f_l, p.beta)     # (4.56)
    fz = max(fb[2], floor)
    cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    tx_xy = cp * ct * fb[0] + (cp * st * sf - sp * cf) * fb[1]
    ty_xy = sp * ct * fb[0] + (sp * st * sf + cp * cf) * fb[1]
    if gains.level3_solution == 1:
        h1 = hb[0] - (tx_xy + sp * sf * fb[2])
        h2 = hb[1] - (ty_xy + sp * st * cf * fb[2])
        phi_ref, theta_ref, sat = solution1_attitude(ups[0] + h1, ups[1] + h2, phi, psi, fz, floor)
    else:
        h1 = hb[0] - tx_xy
        h2 = hb[1] - ty_xy
        phi_ref, theta_ref, sat = solution2_attitude((ups[0] + h1) / fz, (ups[1] + h2) / fz, psi)
    max_tilt = gains.max_tilt
    if abs(phi_ref) > max_tilt or abs(theta_ref) > max_tilt:
        sat = True
        phi_ref = max(-max_tilt, min(max_tilt, phi_ref))
        theta_ref = max(-max_tilt, min(max_tilt, theta_ref))
    return Level3Output(phi_ref=phi_ref, theta_ref=theta_ref, accel_xy=v_xy, force_xy=ups, rates=rates3,
                        saturated=sat, state=cs)


def level2_tilt(mode: str, terms: CascadeTerms, ref, model: TiltrotorModel, gains: GainSet, cs: CascadeState,
                theta_ref: float) -> Level2Output:
    """Level 2, (4.39)-(4.52): theta, psi -> alpha_R,ref, alpha_L,ref.

    The theta and psi rows of the attitude dynamics in Euler torques, J W_eta (4.40) with
    h_5, h_6 of (4.42), give the torque demand Upsilon_2 = M_bar [v_5, v_6] (4.50) of the PD on
    theta and the PID on psi (wrapped error); the tilt angles that produce it follow from the
    rotor thrusts through the arcsin of (4.48)-(4.49), saturated by sigma (4.47).
    ``level2_inertia`` picks the attitude inertia (module docstring).
    """
    p = model.params
    qd, M, C, G = terms.qd, terms.M, terms.C, terms.G
    theta, psi = terms.q[4], terms.q[5]
    f_r, f_l = terms.f_r, terms.f_l
    ar, al = terms.q[6], terms.q[7]
    sb, cb, kb = math.sin(p.beta), math.cos(p.beta), drag_torque_ratio(p)
    gi = gains.inner_for(mode)
    e_theta = theta - theta_ref
    e_psi = wrap_angle(psi - ref.psi)
    v5 = gi.theta.kd * qd[4] + gi.theta.kp * e_theta
    v6 = ref.psi_ddot + gi.psi.kd * (qd[5] - ref.psi_dot) + gi.psi.kp * e_psi + gi.psi.ki * cs.psi
    w_inv_t = np.linalg.inv(terms.W.T)
    m_eta = M[3:6, 3:6]
    if gains.level2_inertia == "free_load":
        m_eta = m_eta - M[3:6, 8:10] @ np.linalg.solve(M[8:10, 8:10], M[8:10, 3:6])
    j_w = w_inv_t @ m_eta                           # J W_eta (4.40)
    c_bar = w_inv_t @ C[3:6, 3:6]
    g_bar = w_inv_t @ G[3:6]
    m_bar = j_w[1:3, 1:3]
    diff = -math.cos(ar) * f_r + math.cos(al) * f_l
    h5 = c_bar[1, 1:3] @ qd[4:6] + g_bar[1] + kb * sb * diff     # (4.42)
    h6 = c_bar[2, 1:3] @ qd[4:6] + g_bar[2] + kb * cb * diff
    ups2 = m_bar @ np.array([v5, v6])                # (4.50)
    dy, dz = p.d_y, p.d_z
    tq5, tq6 = ups2[0] + h5, ups2[1] + h6
    arg_r = (tq5 / dz + tq6 / dy) / (2.0 * f_r)
    arg_l = (tq5 / dz - tq6 / dy) / (2.0 * f_l)
    sat = abs(arg_r) > 1.0 or abs(arg_l) > 1.0
    return Level2Output(alpha_ref=(math.asin(sigma(arg_r)), math.asin(sigma(arg_l))),   # (4.48), (4.49)
                        torque=(float(tq5), float(tq6)), saturated=sat, e_psi=e_psi)


def level1_input(mode: str, terms: CascadeTerms, ref, model: TiltrotorModel, gains: GainSet, cs: CascadeState,
                 phi_ref: float, alpha_ref: tuple[float, float]) -> Level1Output:
    """Level 1, (4.27)-(4.37): z, phi, alpha_R, alpha_L -> u = [f_R, f_L, tau_aR, tau_aL].

    The outputs' accelerations are Delta u + b with Delta, b the rows of M^-1 B and
    M^-1 (-C q_dot - mu q_dot - G) (4.32)-(4.33); u = Delta^-1 (v - b) (4.37) makes them
    equal the PID on z and the PDs on phi, alpha_R, alpha_L (4.35)-(4.36), then u is
    saturated to the actuator limits of section 2.6.
    """
    p = model.params
    q, qd, M, C, G = terms.q, terms.qd, terms.M, terms.C, terms.G
    gi = gains.inner_for(mode)
    e_z = q[2] - ref.pos[2]
    v1 = ref.acc[2] + gi.z.kd * (qd[2] - ref.vel[2]) + gi.z.kp * e_z + gi.z.ki * cs.z
    v2 = gi.phi.kd * qd[3] + gi.phi.kp * (q[3] - phi_ref)
    v3 = gi.alpha.kd * qd[6] + gi.alpha.kp * (q[6] - alpha_ref[0])
    v4 = gi.alpha.kd * qd[7] + gi.alpha.kp * (q[7] - alpha_ref[1])
    B = model.input_matrix(q)
    rhs = -(C @ qd) - np.asarray(p.mu) * qd - G
    sol = np.linalg.solve(M, np.column_stack([B, rhs]))
    delta1 = sol[_I_LEVEL1, :4]                      # (4.32)
    b1 = sol[_I_LEVEL1, 4]                           # (4.33)
    u_raw = np.linalg.solve(delta1, np.array([v1, v2, v3, v4]) - b1)
    u = p.saturate(u_raw)
    return Level1Output(u=u, u_raw=u_raw, thrust_saturated=bool(np.any(u[:2] != u_raw[:2])),
                        servo_saturated=bool(np.any(u[2:] != u_raw[2:])), e_z=e_z)


def integrate_errors(cs: CascadeState, mode: str, gains: GainSet, l3: Level3Output, l2: Level2Output,
                     l1: Level1Output, dt: float) -> CascadeState:
    """Controller state for the next step: integrators with conditional integration, thrust memory.

    An integrator advances (forward Euler, clamped to +-``integrator_limit``) only when no
    limit in its own chain is active: the thrusts for z; the tilt arcsin, the servos or the
    thrusts for psi; the attitude (sigma of 4.47 or ``max_tilt``) or the thrusts for level 3.
    The thrust memory is low-passed with ``thrust_filter_tau``.
    """
    lim = gains.integrator_limit
    clamp = lambda v: max(-lim, min(lim, v))
    tau = gains.thrust_filter_tau
    lam = 1.0 if tau <= 0 else min(1.0, dt / tau)
    u = l1.u
    new = replace(cs, mode=mode, thrust=cs.thrust + lam * (u[:2] - cs.thrust))
    if not l1.thrust_saturated:
        new.z = clamp(cs.z + l1.e_z * dt)
    if not (l2.saturated or l1.servo_saturated or l1.thrust_saturated):
        new.psi = clamp(cs.psi + l2.e_psi * dt)
    if not (l3.saturated or l1.thrust_saturated):
        for k, rate in l3.rates.items():
            setattr(new, k, clamp(getattr(cs, k) + rate * dt))
    return new


def cascade_step(x: np.ndarray, ref, model: TiltrotorModel, gains: GainSet, cs: CascadeState,
                 dt: float, mode: str | None = None) -> CascadeOutput:
    """One step of the cascade: state estimate x = [q, q_dot] (2.63), reference, nominal model.

    Level 3 (:func:`level3_attitude`), level 2 (:func:`level2_tilt`), level 1
    (:func:`level1_input`) on the shared :func:`cascade_terms`, then
    :func:`integrate_errors`. Returns the saturated command and the state for the next step.
    """
    mode = mode or cs.mode
    if mode not in MODES:
        raise ValueError(f"unknown cascade mode {mode!r} (known: {', '.join(MODES)})")
    terms = cascade_terms(x, model, cs, gains.thrust_floor)
    l3 = level3_attitude(mode, terms, ref, model, gains, cs)
    cs = l3.state
    l2 = level2_tilt(mode, terms, ref, model, gains, cs, l3.theta_ref)
    l1 = level1_input(mode, terms, ref, model, gains, cs, l3.phi_ref, l2.alpha_ref)
    saturated = l1.thrust_saturated or l1.servo_saturated or l2.saturated or l3.saturated
    new = integrate_errors(cs, mode, gains, l3, l2, l1, dt)
    return CascadeOutput(u=l1.u, phi_ref=l3.phi_ref, theta_ref=l3.theta_ref, alpha_ref=l2.alpha_ref,
                         accel_xy=(float(l3.accel_xy[0]), float(l3.accel_xy[1])), saturated=saturated, state=new)


def bumpless_transfer(cs: CascadeState, new_mode: str, gains: GainSet, q, qd, ref, d, d_dot, l: float,
                      gravity: float) -> CascadeState:
    """Controller state for ``new_mode`` whose level-3 demand equals the old mode's now.

    The old law's acceleration demand v_old is computed from the current state;
    the new law's integrator (position error for NLPT/NLLS, load offset for
    PENDULUM) absorbs the difference, within the anti-windup clamp. Where the
    new law has no integral gain, the demand is allowed to step.
    """
    v_old, _ = outer_acceleration(cs.mode, gains.outer(cs.mode), q, qd, ref, cs, d, d_dot, l, gravity)
    new = replace(cs, mode=new_mode, load_x=0.0, load_y=0.0, d_x=0.0, d_y=0.0, x=0.0, y=0.0)
    g = gains.outer(new_mode)
    v_new, _ = outer_acceleration(new_mode, g, q, qd, ref, new, d, d_dot, l, gravity)
    lim = gains.integrator_limit
    if new_mode == "pendulum":
        if g.d.ki != 0:
            new.d_x, new.d_y = (float(np.clip((v_old[i] - v_new[i]) / g.d.ki, -lim, lim)) for i in range(2))
    else:
        ki = (g.x.ki, g.y.ki)
        vals = [float(np.clip((v_old[i] - v_new[i]) / ki[i], -lim, lim)) if ki[i] != 0 else 0.0
                for i in range(2)]
        new.x, new.y = vals
    return new


class CascadeController:
    """The cascade with its state held between steps, for loops that run it at a fixed rate.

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
        self.last: CascadeOutput | None = None

    @property
    def mode(self) -> str:
        return self.state.mode

    def step(self, x: np.ndarray, ref, dt: float, mode: str | None = None) -> np.ndarray:
        out = cascade_step(x, ref, self.model, self.gains, self.state, dt, mode)
        self.state = out.state
        self.last = out
        return out.u
