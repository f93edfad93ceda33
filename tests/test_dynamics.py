"""The 10-DOF plant against physics, the thesis and the model notes."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dynamics.closed_form import thesis_mass_matrix
from dynamics.equilibrium import hover_equilibrium
from dynamics.integrate import Plant, advance, rk4_step
from dynamics.kinematics import (body_positions, body_velocities, euler_rate_matrix, load_offset,
                                 rotation_body_to_world)
from dynamics.linearize import extend_with_integrals, held_subsystem, is_controllable, linearize
from dynamics.model import TiltrotorModel
from dynamics.state import State


def random_state(rng):
    q = rng.uniform(-np.pi, np.pi, 10)
    q[:3] = rng.uniform(-5, 5, 3)
    q[4] = rng.uniform(-1.3, 1.3)  # away from the W_eta singularity at theta = +-pi/2
    return q, rng.normal(0, 2, 10)


def test_mass_matrix_symmetric_positive_definite(model, rng):
    for _ in range(200):
        q, _ = random_state(rng)
        M = model.mass_matrix(q)
        assert np.array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0


def test_kinetic_energy_equals_quadratic_form_of_M_and_body_velocities(model, params, rng):
    for _ in range(50):
        q, qd = random_state(rng)
        K = model.kinetic_energy(q, qd)
        assert K == pytest.approx(0.5 * qd @ model.mass_matrix(q) @ qd, rel=1e-12)
        # translational part from the kinematics module, rotational from Pinocchio's M
        v = body_velocities(q, qd, params)
        masses = [params.m1, params.m2, params.m3, params.m4]
        K_trans = 0.5 * sum(m * vi @ vi for m, vi in zip(masses, v))
        assert K_trans <= K + 1e-12


def test_body_positions_and_velocities_are_consistent(params, rng):
    q, qd = random_state(rng)
    h = 1e-6
    dp = (body_positions(q + h * qd, params) - body_positions(q - h * qd, params)) / (2 * h)
    np.testing.assert_allclose(dp, body_velocities(q, qd, params), atol=1e-8)
    # load hangs l below the body origin when everything is level
    p = body_positions(np.zeros(10), params)
    np.testing.assert_allclose(p[3], [0, 0, -params.l])


def test_rotation_is_the_product_not_the_printed_typo():
    phi, theta, psi = 0.3, -0.2, 1.1
    R = rotation_body_to_world(phi, theta, psi)
    c, s = np.cos, np.sin
    # (1,2) element of Rz Ry Rx, which (2.4) misprints
    assert R[0, 1] == pytest.approx(c(psi) * s(theta) * s(phi) - s(psi) * c(phi))
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-15)


def test_euler_rate_matrix_maps_to_body_rates():
    phi, theta, psi = 0.3, -0.2, 1.1
    eta_dot = np.array([0.1, -0.4, 0.7])
    h = 1e-7
    R = rotation_body_to_world(phi, theta, psi)
    Rd = (rotation_body_to_world(*(np.array([phi, theta, psi]) + h * eta_dot))
          - rotation_body_to_world(*(np.array([phi, theta, psi]) - h * eta_dot))) / (2 * h)
    S = R.T @ Rd
    omega = np.array([S[2, 1], S[0, 2], S[1, 0]])
    np.testing.assert_allclose(euler_rate_matrix(phi, theta) @ eta_dot, omega, atol=1e-8)


def test_coriolis_is_the_christoffel_matrix(model, rng):
    q, qd = random_state(rng)
    C = model.coriolis_matrix(q, qd)
    eps = 1e-6
    dM = [(model.mass_matrix(q + eps * e) - model.mass_matrix(q - eps * e)) / (2 * eps) for e in np.eye(10)]
    C_ref = np.zeros((10, 10))
    for k in range(10):
        for j in range(10):
            C_ref[k, j] = sum(0.5 * (dM[i][k, j] + dM[j][k, i] - dM[k][i, j]) * qd[i] for i in range(10))
    np.testing.assert_allclose(C, C_ref, atol=1e-8)
    np.testing.assert_allclose(C @ qd, model.coriolis_vector(q, qd), atol=1e-12)


def test_mdot_minus_2c_is_skew_symmetric(model, rng):
    for _ in range(20):
        q, qd = random_state(rng)
        h = 1e-6
        Mdot = (model.mass_matrix(q + h * qd) - model.mass_matrix(q - h * qd)) / (2 * h)
        N = Mdot - 2 * model.coriolis_matrix(q, qd)
        assert np.abs(N + N.T).max() < 1e-6


def test_gravity_is_gradient_of_potential_energy(model, params, rng):
    q, _ = random_state(rng)
    h = 1e-6
    grad = np.array([(model.potential_energy(q + h * e) - model.potential_energy(q - h * e)) / (2 * h)
                     for e in np.eye(10)])
    np.testing.assert_allclose(model.gravity(q), grad, atol=1e-7)
    # P = sum m_i g z_i: raising the vehicle 1 m costs m g joules (gravity pulls down)
    dz = np.zeros(10)
    dz[2] = 1.0
    assert model.potential_energy(q + dz) - model.potential_energy(q) == pytest.approx(params.mass * params.g)


# Rolling fast about body x (the stable major axis), with the load swinging and the free
# rotors tilting: a tumbling motion that stays away from gimbal lock at theta = +-pi/2,
# where Euler-angle coordinates (and so M) are singular.
TUMBLING_RATES = [4.0, 0.3, 0.5, 3.0, -2.0, 1.0, 2.5]


def test_energy_conserved_without_input_and_friction(params):
    model = TiltrotorModel(params.with_overrides({"mu": [0.0] * 10}))
    x = np.zeros(20)
    x[3:10] = [0.4, -0.3, 0.8, 0.5, -0.6, 0.9, -0.7]
    x[13:20] = TUMBLING_RATES
    x[10:13] = [0.5, -0.2, 1.0]
    energy = lambda x: model.kinetic_energy(x[:10], x[10:]) + model.potential_energy(x[:10])
    E0 = energy(x)
    u = np.zeros(4)
    drift = 0.0
    for _ in range(10000):  # 10 s at 1 ms
        x = rk4_step(model, x, u, 1e-3)
        drift = max(drift, abs(energy(x) - E0))
    assert drift / abs(E0) < 1e-6, (drift, E0)
    assert abs(x[4]) < 1.2  # the motion stayed clear of the Euler-angle singularity


def test_energy_never_increases_with_friction(params):
    model = TiltrotorModel(params.with_overrides({"mu": [0.01, 0.01, 0.01, 0.002, 0.002, 0.002, 1e-4, 1e-4,
                                                         0.005, 0.005]}))
    x = np.zeros(20)
    x[3:10] = [0.4, -0.3, 0.8, 0.5, -0.6, 0.9, -0.7]
    x[13:20] = TUMBLING_RATES
    x[10:13] = [0.5, -0.2, 1.0]
    energy = lambda x: model.kinetic_energy(x[:10], x[10:]) + model.potential_energy(x[:10])
    E = energy(x)
    for _ in range(5000):
        x = rk4_step(model, x, np.zeros(4), 1e-3)
        E_new = energy(x)
        assert E_new <= E + 1e-10
        E = E_new


def test_forward_dynamics_solves_the_euler_lagrange_equation(model, rng):
    q, qd = random_state(rng)
    u = np.array([7.0, 9.0, 0.2, -0.3])
    d = rng.normal(0, 1, 10)
    qdd = model.forward_dynamics(q, qd, u, d)
    lhs = model.mass_matrix(q) @ qdd + model.coriolis_matrix(q, qd) @ qd + model.gravity(q)
    rhs = model.input_matrix(q) @ u + d - np.array(model.params.mu) * qd
    np.testing.assert_allclose(lhs, rhs, atol=1e-10)


def test_input_matrix_matches_eq_2_60(model, params):
    q = np.array([0, 0, 0, 0.1, -0.2, 0.3, 0.4, -0.5, 0, 0])
    B = model.input_matrix(q)
    R = rotation_body_to_world(0.1, -0.2, 0.3)
    sb, cb = np.sin(params.beta), np.cos(params.beta)
    r_R = np.array([np.sin(0.4), np.cos(0.4) * sb, np.cos(0.4) * cb])
    np.testing.assert_allclose(B[:3, 0], R @ r_R, atol=1e-15)
    kb, dy, dz = params.k_tau / params.b, params.d_y, params.d_z
    tau_L = np.array([np.cos(-0.5) * cb * dy + kb * np.sin(-0.5), np.sin(-0.5) * dz - kb * np.cos(-0.5) * sb,
                      -np.sin(-0.5) * dy - kb * np.cos(-0.5) * cb])
    np.testing.assert_allclose(B[3:6, 1], euler_rate_matrix(0.1, -0.2).T @ tau_L, atol=1e-15)
    np.testing.assert_array_equal(B[6:, 2:], [[1, 0], [0, 1], [0, 0], [0, 0]])
    np.testing.assert_array_equal(B[6:, :2], np.zeros((4, 2)))
    np.testing.assert_allclose(model.generalized_input(q, np.array([3, 4, 0.1, 0.2])),
                               B @ [3, 4, 0.1, 0.2], atol=1e-14)


# Model notes, "from the equations" column (7 digits).
NOTES = {3: 0.0018171, 4: 0.0352664, 6: -0.0364577, 7: -0.0337508, 8: -0.0018160, 9: -0.0352665}
NOTES_U = [8.006746, 7.680192]
THESIS = {3: 0.0018162, 4: 0.0348383, 6: -0.0353406}
THESIS_U = [8.0100, 7.6839]


def test_hover_equilibrium(model, hover):
    assert hover.residual < 1e-9
    for i, v in NOTES.items():
        assert hover.q[i] == pytest.approx(v, rel=1e-4, abs=1e-7)
    np.testing.assert_allclose(hover.u[:2], NOTES_U, rtol=1e-4)
    np.testing.assert_array_equal(hover.u[2:], [0.0, 0.0])
    # phi and theta within 1.5 % of (3.37). The printed alpha is 3.16 % from the solution of
    # the printed equations, which the model notes' fsolve column confirms to 7 digits: the
    # thesis used a slightly different parameter set, so alpha is held to 3.2 % here.
    for i, v in THESIS.items():
        assert abs(hover.q[i] - v) / abs(v) < (0.032 if i == 6 else 0.015)
    np.testing.assert_allclose(hover.u[:2], THESIS_U, rtol=0.015)
    assert np.abs(model.forward_dynamics(hover.q, np.zeros(10), hover.u)).max() < 1e-9
    # the load hangs plumb: load straight below the body origin in the world frame
    d4_world = rotation_body_to_world(*hover.q[3:6]) @ load_offset(hover.q[8], hover.q[9], model.params.l)
    np.testing.assert_allclose(d4_world, [0, 0, -model.params.l], atol=1e-12)


def test_hover_equilibrium_at_any_yaw(model, hover):
    eq = hover_equilibrium(model, psi=1.2)
    assert eq.residual < 1e-9
    np.testing.assert_allclose(eq.q[[3, 4, 6, 7, 8, 9]], hover.q[[3, 4, 6, 7, 8, 9]], atol=1e-10)
    assert eq.q[5] == 1.2


def test_jacobian_mass_matrix_equals_closed_form_up_to_load_inertia(model, params, rng):
    worst = 0.0
    for _ in range(200):
        q, _ = random_state(rng)
        worst = max(worst, np.abs(model.mass_matrix(q) - thesis_mass_matrix(q, params)).max())
    # the two differ only in the load's rotational term (omega_C4 = P gamma_dot in 2.42)
    assert worst <= 2.0 * max(params.I4)
    assert worst > 0.0
    no_load_inertia = params.with_overrides({"I4": [1e-300, 1e-300, 1e-300]})
    m0 = TiltrotorModel(no_load_inertia)
    for _ in range(20):
        q, _ = random_state(rng)
        np.testing.assert_allclose(m0.mass_matrix(q), thesis_mass_matrix(q, no_load_inertia), atol=1e-13)


def test_linearize_matches_central_differences(model, hover):
    x0 = hover.x.copy()
    x0[3:10] += [0.1, -0.05, 0.2, 0.1, -0.1, 0.2, -0.1]
    x0[10:] += np.linspace(-0.5, 0.5, 10)
    u0 = hover.u + np.array([0.5, -0.3, 0.05, -0.02])
    d0 = np.linspace(-1, 1, 10)
    lin = linearize(model, x0, u0, d0)
    h = 1e-6
    f = model.state_derivative
    A = np.column_stack([(f(x0 + h * e, u0, d0) - f(x0 - h * e, u0, d0)) / (2 * h) for e in np.eye(20)])
    Bu = np.column_stack([(f(x0, u0 + h * e, d0) - f(x0, u0 - h * e, d0)) / (2 * h) for e in np.eye(4)])
    Bd = np.column_stack([(f(x0, u0, d0 + h * e) - f(x0, u0, d0 - h * e)) / (2 * h) for e in np.eye(10)])
    np.testing.assert_allclose(lin.A, A, atol=1e-6 * max(1.0, np.abs(A).max()))
    np.testing.assert_allclose(lin.B_u, Bu, rtol=1e-6, atol=1e-5)
    np.testing.assert_allclose(lin.B_d, Bd, rtol=1e-6, atol=1e-5)


def test_open_loop_eigenvalues_at_hover(model, hover):
    ev = np.linalg.eigvals(linearize(model, hover.x, hover.u).A)
    nonzero = sorted([e for e in ev if abs(e) > 1e-3], key=lambda e: (e.real, e.imag))
    expected = [-3.03, -0.29 - 12.61j, -0.29 + 12.61j, -0.26 - 4.46j, -0.26 + 4.46j,
                -0.21 - 4.50j, -0.21 + 4.50j, 3.03]
    assert len(nonzero) == len(expected)
    for e in expected:
        assert min(abs(np.array(nonzero) - e)) < 0.01


def test_load_subsystem_eigenvalues(model, hover, params):
    ev = np.linalg.eigvals(held_subsystem(model, hover.q, hover.u, (8, 9)))
    for e in ev:
        assert abs(e.real + 0.2) < 1e-3 and abs(abs(e.imag) - 4.43) < 0.01
    frictionless = TiltrotorModel(params.with_overrides({"mu": [0.0] * 10}))
    eq = hover_equilibrium(frictionless)
    for e in np.linalg.eigvals(held_subsystem(frictionless, eq.q, eq.u, (8, 9))):
        assert abs(e.real) < 1e-9 and abs(abs(e.imag) - 4.43) < 0.01


def test_extended_model_is_controllable(model, hover):
    lin24 = extend_with_integrals(linearize(model, hover.x, hover.u))
    assert lin24.A.shape == (24, 24) and lin24.B_u.shape == (24, 4)
    ev = np.linalg.eigvals(lin24.A)
    assert np.sum(np.abs(ev) < 1e-5) == 16
    assert is_controllable(lin24.A, lin24.B_u)
    # dropping the thrust inputs leaves the translation uncontrollable
    assert not is_controllable(lin24.A, lin24.B_u[:, 2:])


def test_rk4_matches_solve_ivp_from_disturbed_hover(model, hover):
    x0 = hover.x.copy()
    x0[8] += 0.3
    x0[3:6] += 0.1
    ref = solve_ivp(lambda t, x: model.state_derivative(x, hover.u), (0, 2), x0,
                    rtol=1e-10, atol=1e-12, method="DOP853").y[:, -1]
    x = x0.copy()
    for _ in range(200):
        x = advance(model, x, hover.u, 0.01, 0.01)
    assert np.abs(x[:3] - ref[:3]).max() < 1e-3
    assert np.abs(x[:3] - ref[:3]).max() < 1e-7  # what the default substep really reaches


def test_plant_saturates_inputs_and_advances_time(model, hover):
    plant = Plant(model, State(hover.x), substep=0.005)
    plant.update(np.array([30.0, -5.0, 3.0, -3.0]), 0.01)
    np.testing.assert_array_equal(plant.last_input, [17.0, 0.0, 1.0, -1.0])
    assert plant.time == pytest.approx(0.01)
    with pytest.raises(ValueError):
        advance(model, hover.x, hover.u, 0.0, 0.01)


def test_state_views():
    s = State.from_q(np.arange(10.0), np.arange(10.0) + 10)
    np.testing.assert_array_equal(s.position, [0, 1, 2])
    np.testing.assert_array_equal(s.gamma_dot, [18, 19])
    s.position[0] = 5.0
    assert s.x[0] == 5.0
    assert s.as_dict()["gamma_2_dot"] == 19.0


def test_closed_form_euler_rates_invert_w_eta(rng):
    from dynamics.kinematics import euler_rates

    for _ in range(100):
        phi, theta = rng.uniform(-1.2, 1.2, 2)
        omega = rng.normal(size=3)
        np.testing.assert_allclose(euler_rate_matrix(phi, theta) @ euler_rates(phi, theta, omega), omega,
                                   atol=1e-12)


def test_rotation_written_out_equals_the_product_a7(rng):
    from dynamics.kinematics import rot_x, rot_y, rot_z

    worst = 0.0
    for _ in range(500):
        phi, theta, psi = rng.uniform(-np.pi, np.pi, 3)
        R = rotation_body_to_world(phi, theta, psi)
        worst = max(worst, np.abs(R - rot_z(psi) @ rot_y(theta) @ rot_x(phi)).max())
    assert worst < 1e-15          # measured 2.2e-16: the two differ by rounding only
    # complex steps (used for dB/dq in the model) give the analytic derivative
    h = 1e-30
    dR = rotation_body_to_world(0.3, -0.2 + 1j * h, 1.1).imag / h
    fd = (rotation_body_to_world(0.3, -0.2 + 1e-7, 1.1) - rotation_body_to_world(0.3, -0.2 - 1e-7, 1.1)) / 2e-7
    np.testing.assert_allclose(dR, fd, atol=1e-8)


def test_wrap_angle_conventions():
    from dynamics.kinematics import wrap_angle

    pi = np.pi
    assert wrap_angle(pi) == -pi and wrap_angle(-pi) == -pi          # [-pi, pi)
    assert wrap_angle(pi, include_pi=True) == pi and wrap_angle(-pi, include_pi=True) == pi   # (-pi, pi]
    assert wrap_angle(3 * pi / 2) == pytest.approx(-pi / 2)
    assert wrap_angle(-7.0) == pytest.approx(-7.0 + 2 * pi)
    assert type(wrap_angle(np.float64(4.0))) is float
    a = np.linspace(-50.0, 50.0, 10001)
    for include_pi in (False, True):
        w = wrap_angle(a, include_pi=include_pi)
        assert w.shape == a.shape
        assert ((w > -pi) & (w <= pi)).all() if include_pi else ((w >= -pi) & (w < pi)).all()
        turns = (a - w) / (2 * pi)
        np.testing.assert_allclose(turns, np.round(turns), atol=1e-12)
    # off the boundary the two conventions are the same angle
    inner = np.abs(np.abs(wrap_angle(a)) - pi) > 1e-9
    np.testing.assert_allclose(wrap_angle(a)[inner], wrap_angle(a, include_pi=True)[inner], atol=1e-12)
    assert wrap_angle(np.array(3 * pi / 2)) == pytest.approx(-pi / 2)   # 0-d array -> float


def test_body_thrust_is_the_sum_of_the_rotor_thrusts_2_53_to_2_55(params, rng):
    from dynamics.kinematics import body_thrust, rotation_rotor_left, rotation_rotor_right

    ez = np.array([0.0, 0.0, 1.0])
    for _ in range(200):
        ar, al = rng.uniform(-1.5, 1.5, 2)
        fr, fl = rng.uniform(0, 20, 2)
        expected = (rotation_rotor_right(ar, params.beta) @ ez * fr
                    + rotation_rotor_left(al, params.beta) @ ez * fl)
        np.testing.assert_allclose(body_thrust(ar, al, fr, fl, params.beta), expected, atol=1e-14)
    # vectorised over samples: column k is the scalar result for sample k
    ar, al, fr, fl = rng.uniform(-1, 1, (4, 7))
    F = body_thrust(ar, al, fr, fl, params.beta)
    assert F.shape == (3, 7)
    np.testing.assert_array_equal(F[:, 3], body_thrust(ar[3], al[3], fr[3], fl[3], params.beta))


def test_model_input_thrust_is_body_thrust_bit_for_bit(model, params, rng):
    """The plant's fused B(q) u (2.60) uses the same f^B expressions as kinematics.body_thrust."""
    from dynamics.kinematics import body_thrust

    for _ in range(200):
        q = np.zeros(10)
        q[6:10] = rng.uniform(-1.5, 1.5, 4)
        u = np.array([*rng.uniform(0, 20, 2), *rng.normal(0, 0.1, 2)])
        # R_IB = I exactly at zero attitude, so T^I = f^B with no rounding
        np.testing.assert_array_equal(model.generalized_input(q, u)[:3],
                                      body_thrust(q[6], q[7], u[0], u[1], params.beta))


def test_drag_torque_ratio_is_the_yaw_torque_per_newton_2_56(model, params):
    from dynamics.kinematics import drag_torque_ratio

    assert drag_torque_ratio(params) == params.k_tau / params.b
    # level body, vertical rotors: f_R yaws the body by (k_tau / b) cos(beta) per newton (2.59)
    B = model.input_matrix(np.zeros(10))
    assert B[5, 0] == pytest.approx(drag_torque_ratio(params) * np.cos(params.beta), rel=1e-15)
    assert B[5, 1] == pytest.approx(-drag_torque_ratio(params) * np.cos(params.beta), rel=1e-15)


def test_hover_equilibrium_is_solved_once_per_vehicle_each_caller_its_own_copy():
    """The cached equilibrium: one solve per (model class, parameters, yaw, position, inverted), the solver's
    values, and every caller its own arrays (changing them changes no other caller's)."""
    from dynamics import equilibrium
    from dynamics.equilibrium import _solve_hover, hover_equilibrium
    from dynamics.model import TiltrotorModel
    from dynamics.params import load_vehicle

    p = load_vehicle()
    solves = len(equilibrium._SOLVED)
    a, b = hover_equilibrium(TiltrotorModel(p)), hover_equilibrium(TiltrotorModel(load_vehicle()))
    assert len(equilibrium._SOLVED) <= solves + 1
    fresh = _solve_hover(TiltrotorModel(p), 0.0, (0.0, 0.0, 0.0), False)
    for eq in (a, b):
        assert np.array_equal(eq.q, fresh.q) and np.array_equal(eq.u, fresh.u) and eq.residual == fresh.residual
    a.u[0] = 0.0
    assert b.u[0] == fresh.u[0] == hover_equilibrium(TiltrotorModel(p)).u[0]
    other = hover_equilibrium(TiltrotorModel(p.perturbed(0.3, np.random.default_rng(1))))
    assert other is not a and not np.array_equal(other.u, a.u)
    assert hover_equilibrium(TiltrotorModel(p), position=(0.0, 0.0, 2.0)).q[2] == 2.0
