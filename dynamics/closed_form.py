"""The thesis's closed-form inertia matrix (2.44)-(2.45), kept as an independent check.

The plant uses the exact body-Jacobian M of :class:`dynamics.model.TiltrotorModel`.
This closed form differs from it only through the load's own rotational inertia:
the thesis takes the load's angular velocity relative to B as omega_C4 = P gamma_dot
(2.42), while the exact one for R_BC4 = Ry(gamma_2) Rx(gamma_1) is
[gamma1_dot, c(gamma1) gamma2_dot, -s(gamma1) gamma2_dot]. Reading notes (model notes):
the "a" in the first term of m25 is P, and the load coupling term of m25 is
m4 W_eta^T S(d4) L, the only form consistent with (2.38).
"""

from __future__ import annotations

import numpy as np

from .kinematics import (euler_rate_matrix, load_offset, load_offset_jacobian, rotation_body_to_world,
                         rotation_load, rotation_rotor_left, rotation_rotor_right, skew)
from .params import VehicleParams

_A = np.array([0.0, 1.0, 0.0])            # a of (2.40)-(2.41)
_P = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])  # P of (2.42)


def thesis_mass_matrix(q: np.ndarray, p: VehicleParams) -> np.ndarray:
    """M(q) of (2.44)-(2.45) with J = sum J_i (2.35) and H = S(sum m_i d_i)."""
    phi, theta, psi = q[3], q[4], q[5]
    R = rotation_body_to_world(phi, theta, psi)
    W = euler_rate_matrix(phi, theta)
    Rc = [np.eye(3), rotation_rotor_right(q[6], p.beta), rotation_rotor_left(q[7], p.beta),
          rotation_load(q[8], q[9])]
    d4 = load_offset(q[8], q[9], p.l)
    L = load_offset_jacobian(q[8], q[9], p.l)
    ds = [np.array(p.d1), np.array(p.d2), np.array(p.d3), d4]
    ms = [p.m1, p.m2, p.m3, p.m4]
    Is = [np.diag(p.I1), np.diag(p.I2), np.diag(p.I3), np.diag(p.I4)]
    J = sum(Rc[i] @ Is[i] @ Rc[i].T + ms[i] * skew(ds[i]).T @ skew(ds[i]) for i in range(4))
    H = skew(sum(ms[i] * ds[i] for i in range(4)))
    M = np.zeros((10, 10))
    M[:3, :3] = p.mass * np.eye(3)
    M[:3, 3:6] = -R @ H @ W                                   # m12
    M[:3, 8:10] = p.m4 * R @ L                                 # m15
    M[3:6, 3:6] = W.T @ J @ W
    M[3:6, 6] = W.T @ Rc[1] @ Is[1] @ _A                       # m23
    M[3:6, 7] = W.T @ Rc[2] @ Is[2] @ _A                       # m24
    M[3:6, 8:10] = W.T @ Rc[3] @ Is[3] @ _P + p.m4 * W.T @ skew(d4) @ L   # m25
    M[6, 6] = _A @ Is[1] @ _A
    M[7, 7] = _A @ Is[2] @ _A
    M[8:10, 8:10] = p.m4 * L.T @ L + _P.T @ Is[3] @ _P
    return np.triu(M) + np.triu(M, 1).T
