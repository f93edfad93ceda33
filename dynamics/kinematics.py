"""Kinematics of the tilt-rotor with suspended load (thesis section 2.2-2.3).

Frames: world I is ENU (z up), body B is FLU (x forward, y left, z up).
Generalized coordinates q = [x, y, z, phi, theta, psi, alpha_R, alpha_L, gamma_1, gamma_2]
(eq. 2.2). The functions take plain floats or numpy arrays and return numpy arrays
(scalars for :func:`wrap_angle` of a scalar and :func:`drag_torque_ratio`). This module is
the one home of R_IB, W_eta, the Euler rates, f^B, k_tau/b and angle wrapping.
"""

from __future__ import annotations

import math

import numpy as np

# Indices into q (and qdot) by name, eq. (2.2).
X, Y, Z, PHI, THETA, PSI, ALPHA_R, ALPHA_L, GAMMA_1, GAMMA_2 = range(10)
COORDINATE_NAMES = ("x", "y", "z", "phi", "theta", "psi", "alpha_R", "alpha_L", "gamma_1", "gamma_2")
INPUT_NAMES = ("f_R", "f_L", "tau_alpha_R", "tau_alpha_L")


def rot_x(a: float) -> np.ndarray:
    """Elementary rotation about x (A.1)."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    """Elementary rotation about y (A.2)."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    """Elementary rotation about z (A.3)."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def skew(v: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix S(v) with S(v) w = v x w (A.2 of the appendix)."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _trig(*args):
    """(cos, sin) of :mod:`math` when every argument is a float or int, else of numpy.

    The two give identical float64 results here; ``math`` is ten times faster on
    scalars, numpy takes arrays and the complex steps of the model's derivatives.
    """
    for a in args:
        if not isinstance(a, (float, int)):
            return np.cos, np.sin
    return math.cos, math.sin


def wrap_angle(a, *, include_pi: bool = False):
    """Wrap an angle (rad) to [-pi, pi), or to (-pi, pi] with ``include_pi=True``.

    The single home of angle wrapping (yaw errors of 4.43 and 3.32, the wire's
    yaw of mavlink_contract/frames.py). The two intervals differ only at the
    odd multiples of pi; each is evaluated as ``(a + pi) mod 2 pi - pi`` and
    ``pi - (pi - a) mod 2 pi`` respectively, so a caller keeps its bits.

    Parameters
    ----------
    a : float or array_like
        Angle(s), rad.
    include_pi : bool, optional
        False (default): result in [-pi, pi), pi maps to -pi.
        True: result in (-pi, pi], -pi maps to pi (the MAVLink yaw convention).

    Returns
    -------
    float or numpy.ndarray
        A float for a scalar input, an array of the input's shape otherwise.
    """
    if isinstance(a, (float, int)):
        if include_pi:
            return float(math.pi - (math.pi - a) % (2.0 * math.pi))
        return float((a + math.pi) % (2.0 * math.pi) - math.pi)
    a = np.asarray(a, dtype=float)
    w = np.pi - np.mod(np.pi - a, 2.0 * np.pi) if include_pi else (a + np.pi) % (2.0 * np.pi) - np.pi
    return float(w) if w.ndim == 0 else w


def rotation_body_to_world(phi: float, theta: float, psi: float) -> np.ndarray:
    """R_IB = Rz(psi) Ry(theta) Rx(phi), roll-pitch-yaw (A.7), body FLU to world ENU.

    Eq. (2.4) has a typo in element (1, 2); this is the product (A.7) written
    out, equal to ``rot_z(psi) @ rot_y(theta) @ rot_x(phi)`` to rounding.

    Parameters
    ----------
    phi, theta, psi : float or complex
        Roll, pitch, yaw, rad (complex for complex-step derivatives).

    Returns
    -------
    numpy.ndarray, shape (3, 3)
    """
    cos, sin = _trig(phi, theta, psi)
    cf, sf, ct, st, cp, sp = cos(phi), sin(phi), cos(theta), sin(theta), cos(psi), sin(psi)
    return np.array([[cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
                     [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
                     [-st, ct * sf, ct * cf]])


def euler_rate_matrix(phi: float, theta: float) -> np.ndarray:
    """W_eta with omega_B = W_eta [phi_dot, theta_dot, psi_dot] (2.39), body rates in B.

    Its transpose maps body torques to the generalized Euler torques (2.57).

    Parameters
    ----------
    phi, theta : float or complex
        Roll and pitch, rad.

    Returns
    -------
    numpy.ndarray, shape (3, 3)
    """
    cos, sin = _trig(phi, theta)
    cf, sf = cos(phi), sin(phi)
    ct, st = cos(theta), sin(theta)
    return np.array([[1.0, 0.0, -st], [0.0, cf, sf * ct], [0.0, -sf, cf * ct]])


def euler_rates(phi: float, theta: float, omega_body) -> np.ndarray:
    """eta_dot = W_eta^-1 omega_B, the closed-form inverse of (2.39) (singular at theta = +-pi/2).

    Parameters
    ----------
    phi, theta : float or array_like
        Roll and pitch, rad.
    omega_body : array_like, shape (3,) or (3, N)
        Body rates [p, q, r] (FLU), rad/s; rows of arrays give a vectorised result.

    Returns
    -------
    numpy.ndarray, shape (3,) or (3, N)
        [phi_dot, theta_dot, psi_dot], rad/s.
    """
    cf, sf = np.cos(phi), np.sin(phi)
    ct, tt = np.cos(theta), np.tan(theta)
    p, q, r = omega_body
    return np.array([p + (sf * q + cf * r) * tt, cf * q - sf * r, (sf * q + cf * r) / ct])


def body_thrust(alpha_R: float, alpha_L: float, f_R: float, f_L: float, beta: float) -> np.ndarray:
    """Total rotor thrust in the body frame, f^B = F_R^B + F_L^B = r_R f_R + r_L f_L (2.53)-(2.55).

    r_R = Rx(-beta) Ry(alpha_R) e_z = [s_aR, c_aR s_b, c_aR c_b] (2.53) and
    r_L = Rx(+beta) Ry(alpha_L) e_z = [s_aL, -c_aL s_b, c_aL c_b] (2.54); the
    world thrust T^I of (2.55) is ``rotation_body_to_world(...) @ body_thrust(...)``.

    Parameters
    ----------
    alpha_R, alpha_L : float or array_like
        Rotor tilt angles, rad.
    f_R, f_L : float or array_like
        Rotor thrusts, N.
    beta : float
        Fixed rotor cant, rad.

    Returns
    -------
    numpy.ndarray, shape (3,) (or (3, N) for arrays)
        [f_x, f_y, f_z] in N, body FLU.
    """
    cos, sin = _trig(alpha_R, alpha_L, f_R, f_L, beta)
    car, cal = cos(alpha_R), cos(alpha_L)
    return np.array([sin(alpha_R) * f_R + sin(alpha_L) * f_L,
                     (car * f_R - cal * f_L) * sin(beta),
                     (car * f_R + cal * f_L) * cos(beta)])


def drag_torque_ratio(params) -> float:
    """k_tau / b, the rotor drag torque per newton of thrust, tau_drag = (k_tau / b) f (2.56).

    Parameters
    ----------
    params : VehicleParams
        Needs ``k_tau`` (N m s^2) and ``b`` (N s^2).

    Returns
    -------
    float
        Metres (N m per N).
    """
    return params.k_tau / params.b


def rotation_rotor_right(alpha_r: float, beta: float) -> np.ndarray:
    """R_BC2 = Rx(-beta) Ry(alpha_R) (2.53)."""
    return rot_x(-beta) @ rot_y(alpha_r)


def rotation_rotor_left(alpha_l: float, beta: float) -> np.ndarray:
    """R_BC3 = Rx(+beta) Ry(alpha_L) (2.54)."""
    return rot_x(beta) @ rot_y(alpha_l)


def rotation_load(gamma1: float, gamma2: float) -> np.ndarray:
    """R_BC4 = Ry(gamma_2) Rx(gamma_1) (section 2.2)."""
    return rot_y(gamma2) @ rot_x(gamma1)


def load_offset(gamma1: float, gamma2: float, l: float) -> np.ndarray:
    """d4^B = Ry(gamma_2) Rx(gamma_1) [0, 0, -l] (2.1): load CoM relative to the B origin, in B."""
    c1, s1 = np.cos(gamma1), np.sin(gamma1)
    c2, s2 = np.cos(gamma2), np.sin(gamma2)
    return l * np.array([-c1 * s2, s1, -c1 * c2])


def load_offset_jacobian(gamma1: float, gamma2: float, l: float) -> np.ndarray:
    """L = d(d4^B)/d(gamma) (2.43), a 3 x 2 matrix with d4_dot = L gamma_dot."""
    c1, s1 = np.cos(gamma1), np.sin(gamma1)
    c2, s2 = np.cos(gamma2), np.sin(gamma2)
    return l * np.array([[s1 * s2, -c1 * c2], [c1, 0.0], [s1 * c2, c1 * s2]])


def body_positions(q: np.ndarray, params) -> np.ndarray:
    """Inertial positions (4 x 3) of the CoMs of main body, right rotor, left rotor, load (2.6)."""
    R = rotation_body_to_world(q[PHI], q[THETA], q[PSI])
    xi = q[:3]
    d4 = load_offset(q[GAMMA_1], q[GAMMA_2], params.l)
    return np.array([xi + R @ np.asarray(d) for d in (params.d1, params.d2, params.d3, d4)])


def body_velocities(q: np.ndarray, qd: np.ndarray, params) -> np.ndarray:
    """Inertial CoM velocities (4 x 3): xi_dot + R (omega x d_i) + R d_i_dot (2.13)-(2.18)."""
    R = rotation_body_to_world(q[PHI], q[THETA], q[PSI])
    omega = euler_rate_matrix(q[PHI], q[THETA]) @ qd[3:6]
    d4 = load_offset(q[GAMMA_1], q[GAMMA_2], params.l)
    d4_dot = load_offset_jacobian(q[GAMMA_1], q[GAMMA_2], params.l) @ qd[8:10]
    out = []
    for d, dd in ((params.d1, 0.0), (params.d2, 0.0), (params.d3, 0.0), (d4, d4_dot)):
        out.append(qd[:3] + R @ (np.cross(omega, np.asarray(d)) + dd))
    return np.array(out)



# ---------------------------------------------------------------------------- compiled kernels
# The same expressions for float arguments, compiled (numba, on-disk cache), for the control laws' and the
# estimator's per-step paths. Each is tested bit for bit against its Python form above (tests/test_cascade.py).

from .jit import kernel as _kernel  # noqa: E402


@_kernel
def rotation_body_to_world_kernel(phi, theta, psi):
    """:func:`rotation_body_to_world` (A.7) for floats, compiled."""
    cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta), math.cos(psi), math.sin(psi)
    R = np.empty((3, 3))
    R[0, 0], R[0, 1], R[0, 2] = cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf
    R[1, 0], R[1, 1], R[1, 2] = sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf
    R[2, 0], R[2, 1], R[2, 2] = -st, ct * sf, ct * cf
    return R


@_kernel
def euler_rate_matrix_kernel(phi, theta):
    """:func:`euler_rate_matrix` W_eta (2.39) for floats, compiled."""
    cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    W = np.zeros((3, 3))
    W[0, 0], W[0, 2] = 1.0, -st
    W[1, 1], W[1, 2] = cf, sf * ct
    W[2, 1], W[2, 2] = -sf, cf * ct
    return W


@_kernel
def body_rates_kernel(phi, theta, eta_dot):
    """omega_B = W_eta eta_dot (2.39) for floats and a contiguous 3-vector, compiled (numpy's BLAS product: the
    bits of ``euler_rate_matrix(phi, theta) @ eta_dot``)."""
    return np.dot(euler_rate_matrix_kernel(phi, theta), eta_dot)


@_kernel
def readings_into(x, out):
    """The readings of state x in a sensor frame's order, written into ``out`` (14): eta (rad, ENU Euler angles),
    omega_B = W_eta eta_dot (rad/s, FLU body axes; 2.39, :func:`body_rates_kernel`), alpha, alpha_dot, gamma,
    gamma_dot (rad, rad/s).

    The caller passes the array: a kernel's new result array costs its caller more than the whole computation.
    """
    w = body_rates_kernel(x[3], x[4], x[13:16])
    out[0], out[1], out[2], out[3], out[4], out[5] = x[3], x[4], x[5], w[0], w[1], w[2]
    out[6], out[7], out[8], out[9], out[10], out[11], out[12], out[13] = x[6], x[7], x[16], x[17], x[8], x[9], x[18], x[19]


@_kernel
def load_offset_kernel(gamma1, gamma2, l):
    """:func:`load_offset` d4^B (2.1) for floats, compiled."""
    c1, s1, c2, s2 = math.cos(gamma1), math.sin(gamma1), math.cos(gamma2), math.sin(gamma2)
    out = np.empty(3)
    out[0], out[1], out[2] = l * (-c1 * s2), l * s1, l * (-c1 * c2)
    return out


@_kernel
def load_offset_jacobian_kernel(gamma1, gamma2, l):
    """:func:`load_offset_jacobian` L (2.43) for floats, compiled."""
    c1, s1, c2, s2 = math.cos(gamma1), math.sin(gamma1), math.cos(gamma2), math.sin(gamma2)
    L = np.empty((3, 2))
    L[0, 0], L[0, 1] = l * (s1 * s2), l * (-c1 * c2)
    L[1, 0], L[1, 1] = l * c1, l * 0.0
    L[2, 0], L[2, 1] = l * (s1 * c2), l * (c1 * s2)
    return L


@_kernel
def body_thrust_kernel(alpha_R, alpha_L, f_R, f_L, beta):
    """:func:`body_thrust` f^B (2.53)-(2.55) for floats, compiled."""
    car, cal = math.cos(alpha_R), math.cos(alpha_L)
    out = np.empty(3)
    out[0] = math.sin(alpha_R) * f_R + math.sin(alpha_L) * f_L
    out[1] = (car * f_R - cal * f_L) * math.sin(beta)
    out[2] = (car * f_R + cal * f_L) * math.cos(beta)
    return out


@_kernel
def wrap_angle_kernel(a):
    """:func:`wrap_angle` to [-pi, pi) for a float, compiled (Python's float modulo)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi
