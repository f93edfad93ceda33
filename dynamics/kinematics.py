"""Kinematics of the tilt-rotor with suspended load (thesis section 2.2-2.3).

Frames: world I is ENU (z up), body B is FLU (x forward, y left, z up).
Generalized coordinates q = [x, y, z, phi, theta, psi, alpha_R, alpha_L, gamma_1, gamma_2]
(eq. 2.2). All functions take plain floats or numpy arrays and return numpy arrays.
"""

from __future__ import annotations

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


def rotation_body_to_world(phi: float, theta: float, psi: float) -> np.ndarray:
    """R_IB = Rz(psi) Ry(theta) Rx(phi), roll-pitch-yaw (A.7).

    Eq. (2.4) has a typo in element (1, 2); the product itself is used.
    """
    return rot_z(psi) @ rot_y(theta) @ rot_x(phi)


def euler_rate_matrix(phi: float, theta: float) -> np.ndarray:
    """W_eta with omega_B = W_eta * [phidot, thetadot, psidot] (2.39), body rates in B."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    return np.array([[1.0, 0.0, -st], [0.0, cf, sf * ct], [0.0, -sf, cf * ct]])


def euler_rates(phi: float, theta: float, omega_body: np.ndarray) -> np.ndarray:
    """Invert (2.39) in closed form: eta_dot = W_eta^-1 omega_B (singular at theta = +-pi/2)."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, tt = np.cos(theta), np.tan(theta)
    p, q, r = omega_body
    return np.array([p + (sf * q + cf * r) * tt, cf * q - sf * r, (sf * q + cf * r) / ct])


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


def load_position_relative(q: np.ndarray, l: float) -> np.ndarray:
    """Load CoM relative to the B origin in the world frame, R_IB d4^B (used by NLLS, 4.82)."""
    return rotation_body_to_world(q[PHI], q[THETA], q[PSI]) @ load_offset(q[GAMMA_1], q[GAMMA_2], l)
