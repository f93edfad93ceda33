"""The cable: taut it is the thesis's rod (the 10-DOF model, chapter 2); slack the load flies free.

Taut, the load hangs at d4 = Ry(gamma_2) Rx(gamma_1) [0, 0, -l] (2.1) and the
plant is :class:`dynamics.model.TiltrotorModel` unchanged. The cable's tension
is the hinge reaction along the cable,

    T = e . (m4 (a_4 - g) - F_ground),      e = -d4 / l (load -> hinge),

from the load's acceleration a_4 under the 10-DOF dynamics (2.65). A cable
cannot push: when T would become negative the cable goes slack.

Slack, the vehicle is the same tree without the load's joints
(:class:`FreeLoadVehicle`, 8 DOF) and the load is a point mass (its rotational
inertia I4 and orientation are dropped: 2.6e-6 kg m^2, they carry no energy
worth keeping and a slack cable does not set them) under gravity, ground
contact and optional quadratic drag.

Re-tautening, when the load's distance reaches l, is an impulse. The 11-DOF
slack velocity v (vehicle q_dot_8, load velocity) is projected onto the
cable-consistent velocities in the metric of the kinetic energy,

    q_dot_10+ = M10^-1 J^T M11 v,    J = [I8 0; J_4],    M11 = diag(M8, m4 I3),

which keeps the system's linear momentum exactly (the translation rows of J
are the identity) and never raises the kinetic energy (M10 >= J^T M11 J; the
projection is orthogonal in M11). With restitution e the normal part is
reversed, v+ = (1 + e) J q_dot_10+ - e v, and the cable stays slack.
The angles are read back from the cable's direction in B,
gamma_1 = asin(d_y / |d|), gamma_2 = atan2(-d_x, -d_z), gamma_2 unwrapped to its last value.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from . import compiled
from .kinematics import euler_rate_matrix, load_offset, load_offset_jacobian, rotation_body_to_world, skew
from .model import _build_pinocchio_model
from .params import VehicleParams

# q8_pin = q8[_PERM8]: Pinocchio orders [x, y, z, psi, theta, phi, alpha_R, alpha_L].
_PERM8 = np.array([0, 1, 2, 5, 4, 3, 6, 7])
_PERM8_2 = (_PERM8[:, None] * 8 + _PERM8[None, :])
_LOWER8 = np.tril_indices(8, -1)


def _cross(a, b) -> np.ndarray:
    """a x b for 3-vectors (np.cross costs ~20 us on a pair of 3-vectors)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def load_position_velocity(q: np.ndarray, qd: np.ndarray, l: float):
    """World position and velocity of the load: xi + R d4 and xi_dot + R (omega x d4 + L gamma_dot) (2.6), (2.18)."""
    R = rotation_body_to_world(q[3], q[4], q[5])
    omega = euler_rate_matrix(q[3], q[4]) @ qd[3:6]
    d = load_offset(q[8], q[9], l)
    dd = load_offset_jacobian(q[8], q[9], l) @ qd[8:10]
    return q[:3] + R @ d, qd[:3] + R @ (_cross(omega, d) + dd)


def load_jacobian(q: np.ndarray, l: float) -> np.ndarray:
    """J_4 = d p_4 / d q (3 x 10): [I3, -R [d4]x W_eta, 0, R L] with v_4 = J_4 q_dot."""
    R = rotation_body_to_world(q[3], q[4], q[5])
    W = euler_rate_matrix(q[3], q[4])
    d = load_offset(q[8], q[9], l)
    J = np.zeros((3, 10))
    J[:, :3] = np.eye(3)
    J[:, 3:6] = -R @ skew(d) @ W
    J[:, 8:10] = R @ load_offset_jacobian(q[8], q[9], l)
    return J


def cable_tension(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, params: VehicleParams,
                  ground_force: np.ndarray | None = None, with_offset: bool = False):
    """T = e . (m4 (a_4 - g) - F_ground) (N): the hinge reaction along the cable, m4 g = 0.4905 N at hover.

    With |d4| = l, d4 . a_4 reduces to (R d4) . xi_dd - |v_rel|^2, where v_rel =
    omega x d4 + L gamma_dot is the load's velocity relative to B, so

        T = m4 / l (|v_rel|^2 - (R d4) . xi_dd - g (R d4)_z) + (R d4) . F_ground / l.

    ``with_offset``: return ``(T, R d4)``, the load's offset from the hinge in the world too.
    """
    l = params.l
    phi, th, psi = float(q[3]), float(q[4]), float(q[5])
    g1, g2 = float(q[8]), float(q[9])
    cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th), math.cos(psi), math.sin(psi)
    c1, s1, c2, s2 = math.cos(g1), math.sin(g1), math.cos(g2), math.sin(g2)
    dx, dy, dz = -l * c1 * s2, l * s1, -l * c1 * c2                                # d4 (2.1)
    fd, td, pd, w1, w2 = float(qd[3]), float(qd[4]), float(qd[5]), float(qd[8]), float(qd[9])
    ox, oy, oz = fd - st * pd, cf * td + sf * ct * pd, -sf * td + cf * ct * pd     # omega = W eta_dot (2.39)
    vx = oy * dz - oz * dy + l * (s1 * s2 * w1 - c1 * c2 * w2)
    vy = oz * dx - ox * dz + l * c1 * w1
    vz = ox * dy - oy * dx + l * (s1 * c2 * w1 + c1 * s2 * w2)
    # R d4 (A.7)
    rx = cp * ct * dx + (cp * st * sf - sp * cf) * dy + (cp * st * cf + sp * sf) * dz
    ry = sp * ct * dx + (sp * st * sf + cp * cf) * dy + (sp * st * cf - cp * sf) * dz
    rz = -st * dx + ct * sf * dy + ct * cf * dz
    t = params.m4 / l * (vx * vx + vy * vy + vz * vz - rx * float(qdd[0]) - ry * float(qdd[1])
                         - rz * float(qdd[2]) - params.g * rz)
    if ground_force is not None:
        t += (rx * ground_force[0] + ry * ground_force[1] + rz * ground_force[2]) / l
    return (t, (rx, ry, rz)) if with_offset else t


def cable_angles(q8: np.ndarray, qd8: np.ndarray, p4: np.ndarray, v4: np.ndarray, gamma2_last: float):
    """gamma, gamma_dot (2-vectors each) of the direction hinge -> load in B, gamma_2 unwrapped to ``gamma2_last``.

    The slack cable's angles as an encoder at the hinge would read them when the
    cable points at the load; at |d| = l they are the taut model's gamma exactly.
    Compiled (:func:`dynamics.compiled.cable_angles`).
    """
    r = compiled.cable_angles(np.asarray(q8, dtype=float), np.asarray(qd8, dtype=float), np.asarray(p4, dtype=float),
                              np.asarray(v4, dtype=float), float(gamma2_last))
    return r[:2], r[2:]


class FreeLoadVehicle:
    """The slack-cable plant: the 8-DOF vehicle of the thesis's tree without the load, and the load as a point mass.

    State y = [q8 (8), p4 (3), q_dot_8 (8), v4 (3)], q8 = [x, y, z, phi, theta, psi, alpha_R, alpha_L].
    """

    def __init__(self, params: VehicleParams):
        self.params = params
        self._model = _build_pinocchio_model(params, params.g, with_load=False)
        self._data = self._model.createData()
        self._mu = np.array(params.mu[:8], dtype=float)
        self._kernel_params = compiled.model_parameters(params)
        self._gvec = np.array([0.0, 0.0, -params.g])
        self.m4 = params.m4
        self.drag = params.load_drag

    def mass_matrix(self, q8: np.ndarray) -> np.ndarray:
        """M8(q8), the vehicle's mass matrix without the load (CRBA)."""
        M = pin.crba(self._model, self._data, np.ascontiguousarray(q8[_PERM8])).copy()
        M[_LOWER8] = M.T[_LOWER8]
        return M.take(_PERM8_2)

    def vehicle_acceleration(self, q8: np.ndarray, qd8: np.ndarray, tau8: np.ndarray) -> np.ndarray:
        """q_dd_8 = M8^-1 (tau - mu q_dot - C q_dot - G) (2.65 without the load), compiled.

        :func:`dynamics.compiled.vehicle_acceleration` (CRBA, Newton-Euler, Cholesky);
        :meth:`vehicle_acceleration_aba` is Pinocchio's ABA, the reference of the tests.
        """
        return compiled.vehicle_acceleration(self._kernel_params, np.asarray(q8, dtype=float),
                                             np.asarray(qd8, dtype=float), np.asarray(tau8, dtype=float))

    def vehicle_acceleration_aba(self, q8: np.ndarray, qd8: np.ndarray, tau8: np.ndarray) -> np.ndarray:
        """:meth:`vehicle_acceleration` by Pinocchio's articulated-body algorithm."""
        tau = tau8 - self._mu * qd8
        return pin.aba(self._model, self._data, np.ascontiguousarray(q8[_PERM8]),
                       np.ascontiguousarray(qd8[_PERM8]), np.ascontiguousarray(tau[_PERM8]))[_PERM8]

    def load_acceleration(self, v4: np.ndarray, ground_force: np.ndarray | None) -> np.ndarray:
        """a_4 = g + (F_ground - c |v| v) / m4."""
        a = self._gvec.copy()
        if self.drag > 0.0:
            a -= (self.drag * float(np.linalg.norm(v4)) / self.m4) * v4
        if ground_force is not None:
            a += ground_force / self.m4
        return a

    def energy(self, y: np.ndarray) -> float:
        """Kinetic plus potential energy of vehicle and load (J)."""
        q8, p4, qd8, v4 = y[:8], y[8:11], y[11:19], y[19:22]
        qp = np.ascontiguousarray(q8[_PERM8])
        k = pin.computeKineticEnergy(self._model, self._data, qp, np.ascontiguousarray(qd8[_PERM8]))
        p = pin.computePotentialEnergy(self._model, self._data, qp)
        return float(k + p + 0.5 * self.m4 * (v4 @ v4) + self.m4 * self.params.g * p4[2])

    def linear_momentum(self, y: np.ndarray) -> np.ndarray:
        """Total linear momentum (N s): M8's translation rows times q_dot_8, plus m4 v4."""
        return self.mass_matrix(y[:8])[:3] @ y[11:19] + self.m4 * y[19:22]


def slack_state(x: np.ndarray, l: float) -> np.ndarray:
    """The taut state x = [q, q_dot] (20) as the slack state y (22): the vehicle's part and the load's point."""
    q, qd = x[:10], x[10:]
    p4, v4 = load_position_velocity(q, qd, l)
    return np.concatenate([q[:8], p4, qd[:8], v4])


def retaut(model, free: FreeLoadVehicle, y: np.ndarray, gamma2_last: float, restitution: float):
    """The impulse when the slack cable reaches its length: the taut state x (20), or a slack y (22) after a bounce.

    Returns ``(x, y_after)``: ``x`` the cable-consistent state (q from the
    cable's direction, q_dot from the projection of the module docstring),
    ``y_after`` the slack state after a restitution bounce (None when e = 0).
    """
    q8, p4, qd8, v4 = y[:8], y[8:11], y[11:19], y[19:22]
    gamma, _ = cable_angles(q8, qd8, p4, v4, gamma2_last)
    q = np.concatenate([q8, gamma])
    J = np.zeros((11, 10))
    J[:8, :8] = np.eye(8)
    J[8:, :] = load_jacobian(q, model.params.l)
    M11 = np.zeros((11, 11))
    M11[:8, :8] = free.mass_matrix(q8)
    M11[8:, 8:] = free.m4 * np.eye(3)
    v = np.concatenate([qd8, v4])
    qd = np.linalg.solve(model.mass_matrix(q), J.T @ (M11 @ v))
    x = np.concatenate([q, qd])
    if restitution <= 0.0:
        return x, None
    v_after = (1.0 + restitution) * (J @ qd) - restitution * v
    p4_taut, _ = load_position_velocity(q, qd, model.params.l)
    return x, np.concatenate([q8, p4_taut, v_after[:8], v_after[8:]])


def taut_energy(model, x: np.ndarray) -> float:
    """Kinetic plus potential energy of the 10-DOF model (2.10), (2.48)."""
    return model.kinetic_energy(x[:10], x[10:]) + model.potential_energy(x[:10])


def taut_linear_momentum(model, x: np.ndarray) -> np.ndarray:
    """Total linear momentum (N s): the translation rows of M(q) times q_dot."""
    return model.mass_matrix(x[:10])[:3] @ x[10:]
