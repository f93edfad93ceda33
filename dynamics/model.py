"""The 10-DOF Euler-Lagrange model of the tilt-rotor with suspended load (chapter 2).

    M(q) q_dd + C(q, q_d) q_d + G(q) = B(q) u + d - mu q_d          (2.9), (2.60), (2.65)

M, C q_d and G come from Pinocchio's rigid-body algorithms on a kinematic tree
that is exactly the thesis's multibody system:

    world -PX-> -PY-> -PZ-> -RZ(psi)-> -RY(theta)-> -RX(phi)-> main body (m1 at d1, I1)
        main body -[d2, Rx(-beta)] RY(alpha_R)-> right rotor (m2, I2)
        main body -[d3, Rx(+beta)] RY(alpha_L)-> left rotor  (m3, I3)
        main body -RY(gamma_2)-> RX(gamma_1)-> load (m4 at [0, 0, -l], I4)

so R_IB = Rz Ry Rx (A.7), R_BC2 = Rx(-beta) Ry(alpha_R), d4 = Ry(gamma_2) Rx(gamma_1)[0, 0, -l]
(2.1). M is the exact body-Jacobian inertia matrix; it differs from the thesis's
closed form (2.44)-(2.45) only through the load's own rotational inertia
(the thesis takes omega_C4 = P gamma_dot). Pinocchio orders the joints
[x, y, z, psi, theta, phi, alpha_R, alpha_L, gamma_2, gamma_1]; the permutation
to the thesis order q (2.2) is applied here and nowhere else.

The input matrix B(q) is (2.53)-(2.60) exactly as printed (torques from d_y, d_z
and the k_tau/b drag terms, mapped by W_eta^T; the rotors' x offset is ignored
as in the thesis). Potential energy is P = sum m_i g z_i (gravity along -z).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from . import compiled
from .kinematics import drag_torque_ratio, euler_rate_matrix, rot_x, rotation_body_to_world
from .params import VehicleParams

# q_pin = q[_PERM] and q = q_pin[_PERM] (the permutation is its own inverse).
_PERM = np.array([0, 1, 2, 5, 4, 3, 6, 7, 9, 8])
# Flat indices taking a 10 x 10 Pinocchio matrix to thesis order in one call: A.take(_PERM2).
_PERM2 = (_PERM[:, None] * 10 + _PERM[None, :])
_LOWER = np.tril_indices(10, -1)


def _build_pinocchio_model(p: VehicleParams, gravity: float, with_load: bool = True) -> pin.Model:
    """The thesis's kinematic tree; ``with_load=False`` drops the load's joints (the slack-cable vehicle)."""
    model = pin.Model()
    identity = pin.SE3.Identity()
    jx = model.addJoint(0, pin.JointModelPX(), identity, "x")
    jy = model.addJoint(jx, pin.JointModelPY(), identity, "y")
    jz = model.addJoint(jy, pin.JointModelPZ(), identity, "z")
    jpsi = model.addJoint(jz, pin.JointModelRZ(), identity, "psi")
    jtheta = model.addJoint(jpsi, pin.JointModelRY(), identity, "theta")
    jphi = model.addJoint(jtheta, pin.JointModelRX(), identity, "phi")
    model.appendBodyToJoint(jphi, pin.Inertia(p.m1, np.array(p.d1), np.diag(p.I1)), identity)
    jar = model.addJoint(jphi, pin.JointModelRY(), pin.SE3(rot_x(-p.beta), np.array(p.d2)), "alpha_R")
    model.appendBodyToJoint(jar, pin.Inertia(p.m2, np.zeros(3), np.diag(p.I2)), identity)
    jal = model.addJoint(jphi, pin.JointModelRY(), pin.SE3(rot_x(p.beta), np.array(p.d3)), "alpha_L")
    model.appendBodyToJoint(jal, pin.Inertia(p.m3, np.zeros(3), np.diag(p.I3)), identity)
    if with_load:
        jg2 = model.addJoint(jphi, pin.JointModelRY(), identity, "gamma_2")
        jg1 = model.addJoint(jg2, pin.JointModelRX(), identity, "gamma_1")
        model.appendBodyToJoint(jg1, pin.Inertia(p.m4, np.array([0.0, 0.0, -p.l]), np.diag(p.I4)), identity)
    model.gravity.linear = np.array([0.0, 0.0, -gravity])
    # Joint limits are irrelevant for dynamics; keep them wide so no algorithm clips q.
    model.lowerPositionLimit[:] = -1e9
    model.upperPositionLimit[:] = 1e9
    return model


class TiltrotorModel:
    """M, C, G, B and forward dynamics of the thesis's plant for one parameter set.

    Both the SITL plant (true, possibly perturbed parameters) and the
    controllers (nominal parameters) build one of these.

    Parameters
    ----------
    params : VehicleParams
        Table 2.1 parameters (see :func:`dynamics.params.load_vehicle`).
    """

    n_q = 10
    n_u = 4

    def __init__(self, params: VehicleParams):
        self.params = params
        self._model = _build_pinocchio_model(params, params.g)
        self._data = self._model.createData()
        self._model0 = _build_pinocchio_model(params, 0.0)  # gravity-free copy for dM/dq terms
        self._data0 = self._model0.createData()
        self._mu = np.array(params.mu, dtype=float)
        self._kb = drag_torque_ratio(params)
        self._dy = params.d_y
        self._dz = params.d_z
        self._sb = math.sin(params.beta)
        self._cb = math.cos(params.beta)
        self._kernel_params = compiled.model_parameters(params)    # the compiled kernels' parameters
        self._no_disturbance = np.empty(0)

    # ------------------------------------------------------------------ pieces of (2.9)
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q) (10 x 10), exact from body Jacobians (CRBA), symmetric positive definite."""
        M = pin.crba(self._model, self._data, np.ascontiguousarray(q[_PERM])).copy()
        M[_LOWER] = M.T[_LOWER]      # CRBA guarantees only the upper triangle
        return M.take(_PERM2)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q) = dP/dq (2.51) with P = sum m_i g z_i."""
        return pin.computeGeneralizedGravity(self._model, self._data, np.ascontiguousarray(q[_PERM]))[_PERM]

    def gravity_derivative(self, q: np.ndarray) -> np.ndarray:
        """dG/dq (10 x 10), analytic (Pinocchio's gravity derivatives)."""
        dg = pin.computeGeneralizedGravityDerivatives(self._model, self._data, np.ascontiguousarray(q[_PERM]))
        return dg[np.ix_(_PERM, _PERM)]

    def coriolis_vector(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """C(q, q_d) q_d (no gravity, no friction)."""
        return pin.rnea(self._model0, self._data0, np.ascontiguousarray(q[_PERM]),
                        np.ascontiguousarray(qd[_PERM]), np.zeros(10))[_PERM]

    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """The Christoffel matrix C(q, q_d) of (2.46).

        c_kj = sum_i 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k) qd_i. For this tree of
        one-degree-of-freedom joints Pinocchio's Coriolis factorization is
        Christoffel-consistent (C(q, v) w = C(q, w) v), and the Christoffel-consistent
        factorization is unique, so it is exactly (2.46); the tests check it against
        (2.46) evaluated from finite differences of M.
        """
        C = pin.computeCoriolisMatrix(self._model0, self._data0, np.ascontiguousarray(q[_PERM]),
                                      np.ascontiguousarray(qd[_PERM]))
        return C.take(_PERM2)

    def friction(self, qd: np.ndarray) -> np.ndarray:
        """Friction generalized force -mu q_d (2.61), mu of (2.68), opposing motion."""
        return -self._mu * qd

    def input_matrix(self, q: np.ndarray) -> np.ndarray:
        """B(q) (10 x 4) of (2.60), so that the generalized input force is B(q) u."""
        B = np.zeros((10, 4), dtype=np.result_type(q, float))
        col_r, col_l = self._thrust_columns(q)
        B[:6, 0] = col_r
        B[:6, 1] = col_l
        B[6, 2] = 1.0
        B[7, 3] = 1.0
        return B

    def _thrust_columns(self, q: np.ndarray):
        """Columns of B for f_R and f_L: [R_IB r_R; W_eta^T tau_R] (2.53)-(2.59)."""
        cos, sin = np.cos, np.sin
        phi, th, psi, ar, al = q[3], q[4], q[5], q[6], q[7]
        car, sar, cal, sal = cos(ar), sin(ar), cos(al), sin(al)
        sb, cb, kb, dy, dz = self._sb, self._cb, self._kb, self._dy, self._dz
        R = rotation_body_to_world(phi, th, psi)
        WT = np.ascontiguousarray(euler_rate_matrix(phi, th).T)   # C order: the same BLAS path, same bits
        r_r = np.array([sar, car * sb, car * cb])
        r_l = np.array([sal, -cal * sb, cal * cb])
        tau_r = np.array([-car * cb * dy - kb * sar, sar * dz + kb * car * sb, sar * dy + kb * car * cb])
        tau_l = np.array([cal * cb * dy + kb * sal, sal * dz - kb * cal * sb, -sal * dy - kb * cal * cb])
        return np.concatenate([R @ r_r, WT @ tau_r]), np.concatenate([R @ r_l, WT @ tau_l])

    def generalized_input(self, q: np.ndarray, u: np.ndarray) -> np.ndarray:
        """B(q) u of (2.60) without forming B.

        Real inputs take the compiled kernel (:func:`dynamics.compiled.generalized_input`: f^B of
        (2.53)-(2.55) fused with the torques of (2.59), the same expressions as
        kinematics.body_thrust, bit for bit); complex ones (the complex steps of
        :meth:`forward_dynamics_derivatives`) the columns of B.
        """
        if np.iscomplexobj(q) or np.iscomplexobj(u):
            col_r, col_l = self._thrust_columns(q)
            tau = np.zeros(10, dtype=complex)
            tau[:6] = col_r * u[0] + col_l * u[1]
            tau[6], tau[7] = u[2], u[3]
            return tau
        tau = np.empty(10)
        compiled.generalized_input(self._kernel_params, np.asarray(q, dtype=float), np.asarray(u, dtype=float), tau)
        return tau

    # ------------------------------------------------------------------ dynamics (2.65)
    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray,
                         d: np.ndarray | None = None) -> np.ndarray:
        """q_dd = M^-1 (B(q) u + d - C q_d - mu q_d - G) (2.65), compiled (:mod:`dynamics.compiled`).

        The generalized force is (B(q) u - mu q_d) + d, M and C q_d + G the
        composite-rigid-body and Newton-Euler algorithms on this tree, the
        solve the tree's sparse Cholesky factor of M; :meth:`forward_dynamics_aba` is
        Pinocchio's ABA on the same force, equal to 3e-13 of the largest entry
        (measured; tests/test_compiled_dynamics.py holds it to 1e-12).
        """
        return compiled.forward_dynamics(self._kernel_params, np.asarray(q, dtype=float),
                                         np.asarray(qd, dtype=float), np.asarray(u, dtype=float),
                                         self._no_disturbance if d is None else np.asarray(d, dtype=float))

    def forward_dynamics_aba(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray,
                             d: np.ndarray | None = None) -> np.ndarray:
        """:meth:`forward_dynamics` by Pinocchio's articulated-body algorithm (the reference of the tests)."""
        tau = self.generalized_input(q, u) - self._mu * qd
        if d is not None:
            tau = tau + d
        return pin.aba(self._model, self._data, np.ascontiguousarray(q[_PERM]),
                       np.ascontiguousarray(qd[_PERM]), np.ascontiguousarray(tau[_PERM]))[_PERM]

    def state_derivative(self, x: np.ndarray, u: np.ndarray, d: np.ndarray | None = None) -> np.ndarray:
        """x_dot = F(x, u, d) of (2.66) for x = [q, q_d]."""
        return compiled.state_derivative(self._kernel_params, np.asarray(x, dtype=float), np.asarray(u, dtype=float),
                                         self._no_disturbance if d is None else np.asarray(d, dtype=float))

    def rk4(self, x: np.ndarray, u: np.ndarray, h: float, n: int = 1, d: np.ndarray | None = None) -> np.ndarray:
        """``n`` classical RK4 steps of length ``h`` of (2.66) under held ``u`` and ``d``, in one compiled call.

        The arithmetic of :func:`dynamics.integrate.rk4_step` repeated n times
        (:func:`dynamics.compiled.rk4`); returns a new array.
        """
        return compiled.rk4(self._kernel_params, np.asarray(x, dtype=float), np.asarray(u, dtype=float),
                            self._no_disturbance if d is None else np.asarray(d, dtype=float), float(h), int(n))

    def forward_dynamics_derivatives(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray,
                                     d: np.ndarray | None = None):
        """Analytic partials of q_dd: (dq_dd/dq, dq_dd/dq_d, M^-1).

        Pinocchio's ABA derivatives give the partials at fixed generalized force;
        the configuration dependence of B(q) u is added by complex-step
        differentiation of (2.60), which is exact to machine precision.
        """
        tau = self.generalized_input(q, u) - self._mu * qd
        if d is not None:
            tau = tau + d
        qp = np.ascontiguousarray(q[_PERM])
        ddq_dq, ddq_dv, minv = pin.computeABADerivatives(
            self._model, self._data, qp, np.ascontiguousarray(qd[_PERM]), np.ascontiguousarray(tau[_PERM]))
        P = _PERM
        ddq_dq = ddq_dq[np.ix_(P, P)]
        ddq_dv = ddq_dv[np.ix_(P, P)]
        minv = np.triu(minv) + np.triu(minv, 1).T
        minv = minv[np.ix_(P, P)]
        h = 1e-30
        dBu_dq = np.empty((10, 10))
        for k in range(3, 8):  # B(q) depends on phi, theta, psi, alpha_R, alpha_L only
            qc = q.astype(complex)
            qc[k] += 1j * h
            dBu_dq[:, k] = self.generalized_input(qc, u).imag / h
        dBu_dq[:, :3] = 0.0
        dBu_dq[:, 8:] = 0.0
        ddq_dq = ddq_dq + minv @ dBu_dq
        return ddq_dq, ddq_dv - minv * self._mu[None, :], minv

    # ------------------------------------------------------------------ energy
    def kinetic_energy(self, q: np.ndarray, qd: np.ndarray) -> float:
        """K = 1/2 q_d^T M(q) q_d (2.10)."""
        return float(pin.computeKineticEnergy(self._model, self._data, np.ascontiguousarray(q[_PERM]),
                                              np.ascontiguousarray(qd[_PERM])))

    def potential_energy(self, q: np.ndarray) -> float:
        """P = sum m_i g z_i (the sign the model notes correct in 2.48-2.50)."""
        return float(pin.computePotentialEnergy(self._model, self._data, np.ascontiguousarray(q[_PERM])))
