"""The nonlinear cascade (chapter 4): inverses, exactness at hover, anti-windup, bumpless switching."""

import dataclasses
import math

import numpy as np
import pytest

from autopilot.control.analysis import continuous_closed_loop
from autopilot.control.cascade import (CascadeController, CascadeState, RefPoint, cascade_step,
                                       cascade_terms, level1_input, level2_tilt, level3_attitude, solution1_attitude,
                                       solution2_attitude)
from autopilot.control.gains import load_controllers
from dynamics.config import ParamError
from dynamics.integrate import Plant
from dynamics.kinematics import body_thrust, rotation_body_to_world
from dynamics.state import State


@pytest.fixture(scope="module")
def controllers():
    return load_controllers()


def test_solution2_inverts_4_64_for_any_yaw(rng):
    for _ in range(500):
        phi, theta, psi = rng.uniform(-1.2, 1.2), rng.uniform(-1.2, 1.2), rng.uniform(-np.pi, np.pi)
        c1 = math.sin(psi) * math.sin(phi) + math.cos(psi) * math.sin(theta) * math.cos(phi)
        c2 = math.sin(psi) * math.sin(theta) * math.cos(phi) - math.cos(psi) * math.sin(phi)
        p, t, sat = solution2_attitude(c1, c2, psi)
        assert not sat
        assert p == pytest.approx(phi, abs=1e-9) and t == pytest.approx(theta, abs=1e-9)


def test_solution2_saturates_instead_of_failing():
    phi, theta, sat = solution2_attitude(3.0, -2.0, 0.3)
    assert sat and math.isfinite(phi) and math.isfinite(theta)


def test_solution1_matches_solution2_at_zero_yaw(rng):
    for _ in range(100):
        phi, theta = rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5)
        fz = 15.0
        c1 = math.sin(theta) * math.cos(phi)
        c2 = -math.sin(phi)
        p1, t1, _ = solution1_attitude(c1 * fz, c2 * fz, phi, 0.0, fz, 0.5)
        p2, t2, _ = solution2_attitude(c1, c2, 0.0)
        assert p1 == pytest.approx(p2, abs=1e-12) and t1 == pytest.approx(t2, abs=1e-12)


@pytest.mark.parametrize("mode", ["nlpt", "nlls"])
@pytest.mark.parametrize("gains", ["default", "thesis"])
def test_exact_at_its_own_equilibrium(model, hover, controllers, mode, gains):
    """A cascade that is exact at its own equilibrium returns the equilibrium input."""
    ctl = CascadeController(model, controllers.gains(gains), mode)
    u = ctl.step(hover.x, RefPoint(pos=hover.q[:3].copy()), 0.01)
    np.testing.assert_allclose(u, hover.u, atol=1e-9)


def test_continuous_closed_loop_reproduces_4_81(model, controllers):
    poles = continuous_closed_loop(model, controllers.gains("thesis"), "nlpt").poles
    assert len(poles) == 24
    for target in (-96.34, -30.01 + 105.16j, -19.87, -9.69, -6.40, -5.17, -1.29 + 3.73j, -0.23 + 4.40j):
        assert np.min(np.abs(poles - target)) < 0.02 * abs(target) + 0.1
    assert np.all(poles.real < 0)


def test_thesis_gains_are_nearly_undamped_at_100hz(model, controllers):
    from autopilot.control.analysis import discrete_closed_loop

    res = discrete_closed_loop(model, controllers.gains("thesis"), "nlpt", 100.0)
    worst = res.poles[np.argmin(res.damping)]
    assert res.min_damping() < 0.01
    assert abs(worst.imag) == pytest.approx(125.4, abs=1.0)


def test_integrators_do_not_wind_up_while_thrust_saturates(model, hover, controllers):
    g = controllers.gains("default")
    cs = CascadeState(mode="nlpt", thrust=hover.u[:2].copy())
    far_below = RefPoint(pos=np.array([0.0, 0.0, -200.0]))   # demands a dive: thrust to zero
    for _ in range(50):
        out = cascade_step(hover.x, far_below, model, g, cs, 0.01)
        cs = out.state
        assert out.saturated
    assert cs.z == 0.0 and cs.x == 0.0 and cs.y == 0.0
    assert np.all(np.abs([cs.z, cs.psi, cs.x, cs.y]) <= g.integrator_limit)


def test_mode_switch_is_bumpless(model, hover, controllers):
    """Switching NLPT -> NLLS mid-flight: the level-3 demand is continuous, so is the thrust."""
    g = controllers.gains("default")
    ctl = CascadeController(model, g, "nlpt")
    x = hover.x.copy()
    x[8] += 0.2          # swinging load
    x[0] += 0.1
    plant = Plant(model, State(x), substep=0.01)
    ref = RefPoint(pos=hover.q[:3].copy())
    for _ in range(100):
        ctl.step(plant.state.x, ref, 0.01)
        plant.update(ctl.last.u, 0.01)
    before = ctl.last
    u_before = before.u
    # what NLLS would command with fresh integrators (an abrupt switch)
    abrupt = cascade_step(plant.state.x, ref, model, g, CascadeState(mode="nlls", thrust=ctl.state.thrust.copy()),
                          0.01)
    u_switch = ctl.step(plant.state.x, ref, 0.01, mode="nlls")
    assert ctl.mode == "nlls"
    assert ctl.last.accel_xy == pytest.approx(
        cascade_step(plant.state.x, ref, model, g, dataclasses.replace(before.state), 0.01, "nlpt").accel_xy,
        abs=1e-9)
    assert np.max(np.abs(u_switch[:2] - u_before[:2])) <= np.max(np.abs(abrupt.u[:2] - u_before[:2])) + 1e-9


def test_unknown_mode_and_bad_gain_file(model, tmp_path):
    with pytest.raises(ValueError, match="unknown cascade mode"):
        CascadeController(model, load_controllers().gains("default"), "fast")
    bad = tmp_path / "controllers.yaml"
    bad.write_text("default_gain_set: x\ngain_sets: {}\n"
                   "defaults: {max_tilt: 0.7, thrust_floor: 0.5, integrator_limit: 5, level3_solution: 2,"
                   " thrust_filter_tau: 0.05, level2_inertia: locked}\n")
    with pytest.raises(ParamError, match="gain_sets"):
        load_controllers(bad)
    with pytest.raises(ParamError, match="unknown gain set"):
        load_controllers().gains("nope")
    with pytest.raises(ParamError, match="no such controller parameter"):
        load_controllers(overrides=["gain_sets.default.nlpt.q.kp=1"])


# ------------------------------------------------------------------ each level against its equations
def _near_hover(hover, rng, n=20):
    """Estimates within about a centimetre / 10 mrad of hover and references near them: no limit is active."""
    scale = np.r_[0.01, 0.01, 0.01, 0.01, 0.01, 0.3, 0.005, 0.005, 0.02, 0.02, [0.005] * 10]
    for _ in range(n):
        x = hover.x + rng.normal(0, 1, 20) * scale
        yield x, RefPoint(pos=hover.q[:3] + rng.normal(0, 0.01, 3), vel=rng.normal(0, 0.01, 3),
                          acc=rng.normal(0, 0.01, 3), psi=float(x[5] + rng.normal(0, 0.02)),
                          psi_dot=float(rng.normal(0, 0.02)), psi_ddot=float(rng.normal(0, 0.02)))


@pytest.mark.parametrize("gains", ["default", "thesis"])
def test_level1_linearises_z_phi_and_the_tilts(model, hover, controllers, rng, gains):
    """(4.27)-(4.37): under u of level 1 the plant's z, phi, alpha_R, alpha_L accelerations are the
    PID/PD demands v1..v4 (4.35)-(4.36). Measured relative error 1e-15; bound 1e-9."""
    g = controllers.gains(gains)
    gi = g.inner
    cs = CascadeState(mode="nlpt", z=0.002, thrust=hover.u[:2].copy())
    for x, ref in _near_hover(hover, rng):
        q, qd = x[:10], x[10:]
        phi_ref, alpha_ref = q[3] + 0.002, (q[6] - 0.002, q[7] + 0.003)
        l1 = level1_input("nlpt", cascade_terms(x, model, cs, g.thrust_floor), ref, model, g, cs, phi_ref, alpha_ref)
        assert not (l1.thrust_saturated or l1.servo_saturated)
        v = np.array([ref.acc[2] + gi.z.kd * (qd[2] - ref.vel[2]) + gi.z.kp * (q[2] - ref.pos[2]) + gi.z.ki * cs.z,
                      gi.phi.kd * qd[3] + gi.phi.kp * (q[3] - phi_ref),
                      gi.alpha.kd * qd[6] + gi.alpha.kp * (q[6] - alpha_ref[0]),
                      gi.alpha.kd * qd[7] + gi.alpha.kp * (q[7] - alpha_ref[1])])
        qdd = model.forward_dynamics(q, qd, l1.u)
        np.testing.assert_allclose(qdd[[2, 3, 6, 7]], v, rtol=0, atol=1e-9 * np.abs(v).max())
        assert l1.e_z == q[2] - ref.pos[2]


@pytest.mark.parametrize("gains", ["default", "thesis"])
def test_level2_tilts_give_the_theta_psi_torques(model, hover, controllers, rng, gains):
    """(4.48)-(4.49) invert d_z (f_R s_aR + f_L s_aL) and d_y (f_R s_aR - f_L s_aL) for the torques
    Upsilon_2 + h of (4.50); out of range, sigma (4.47) saturates them at +-pi/2 and says so."""
    g = controllers.gains(gains)
    p = model.params
    cs = CascadeState(mode="nlpt", psi=0.01, thrust=hover.u[:2].copy())
    for x, ref in _near_hover(hover, rng):
        terms = cascade_terms(x, model, cs, g.thrust_floor)
        l2 = level2_tilt("nlpt", terms, ref, model, g, cs, theta_ref=float(x[4]) + 0.005)
        assert not l2.saturated
        sr, sl = (math.sin(a) for a in l2.alpha_ref)
        assert p.d_z * (terms.f_r * sr + terms.f_l * sl) == pytest.approx(l2.torque[0], rel=1e-12, abs=1e-14)
        assert p.d_y * (terms.f_r * sr - terms.f_l * sl) == pytest.approx(l2.torque[1], rel=1e-12, abs=1e-14)
        assert l2.e_psi == pytest.approx(x[5] - ref.psi, abs=1e-15)
    wild = level2_tilt("nlpt", terms, ref, model, g, cs, theta_ref=float(x[4]) - 3.0)
    assert wild.saturated and max(abs(a) for a in wild.alpha_ref) == pytest.approx(math.pi / 2)


@pytest.mark.parametrize("mode", ["nlpt", "nlls", "pendulum"])
def test_level3_attitude_points_the_thrust_at_the_demanded_force(model, hover, controllers, rng, mode):
    """(4.53)-(4.64), Solution 2: U = Delta^-1 (v - b) (4.58) and the attitude references turn the
    body thrust f^B (4.56) so that its horizontal world part is U + h. Measured 1e-15; bound 1e-10."""
    g = controllers.gains("default")
    p = model.params
    cs = CascadeState(mode=mode, x=0.01, y=-0.01, thrust=hover.u[:2].copy())
    for x, ref in _near_hover(hover, rng):
        terms = cascade_terms(x, model, cs, g.thrust_floor)
        l3 = level3_attitude(mode, terms, ref, model, g, cs)
        assert not l3.saturated and l3.state is cs
        qd = terms.qd
        level3 = [0, 1, 8, 9]      # x, y, gamma_1, gamma_2
        block = np.ix_(level3, level3)
        hb = model.coriolis_matrix(terms.q, qd)[block] @ qd[level3] + model.gravity(terms.q)[level3]
        mb_inv = np.linalg.inv(model.mass_matrix(terms.q)[block])
        np.testing.assert_allclose(mb_inv[:2, :2] @ l3.force_xy - mb_inv[:2, 2:] @ hb[2:], l3.accel_xy, atol=1e-10)
        fb = body_thrust(terms.q[6], terms.q[7], terms.f_r, terms.f_l, p.beta)
        r_ref = rotation_body_to_world(l3.phi_ref, l3.theta_ref, terms.q[5])
        world = terms.R[:2, :2] @ fb[:2] + r_ref[:2, 2] * max(fb[2], g.thrust_floor)
        np.testing.assert_allclose(world, l3.force_xy + hb[:2], atol=1e-10)


def test_compiled_kinematics_are_the_python_forms_bit_for_bit(rng):
    """The kernels the compiled levels call (dynamics.kinematics, "compiled kernels") print the same
    expressions as the Python functions of the module: equal to the last bit on random angles."""
    from dynamics import kinematics as k

    for _ in range(2000):
        a = rng.normal(0.0, 2.0, 5)
        f = [float(v) for v in a]
        assert np.array_equal(k.rotation_body_to_world_kernel(*f[:3]), k.rotation_body_to_world(*f[:3]))
        assert np.array_equal(k.euler_rate_matrix_kernel(*f[:2]), k.euler_rate_matrix(*f[:2]))
        assert np.array_equal(k.load_offset_kernel(f[0], f[1], 2.0), k.load_offset(f[0], f[1], 2.0))
        assert np.array_equal(k.load_offset_jacobian_kernel(f[0], f[1], 2.0), k.load_offset_jacobian(f[0], f[1], 2.0))
        assert np.array_equal(k.body_thrust_kernel(*f), k.body_thrust(*f))
        assert k.wrap_angle_kernel(10.0 * f[0]) == k.wrap_angle(10.0 * f[0])


def test_small_dense_algebra_kernels_against_numpy(rng):
    """dynamics.linalg: products and the pivoting LU solve within 1e-13 of numpy's BLAS/LAPACK on random
    3..10-row blocks (measured 1e-15), and an exactly singular matrix refused as numpy refuses it."""
    from dynamics import linalg

    for n in (2, 3, 4, 10):
        for _ in range(200):
            A, B, v = rng.normal(size=(n, n)), rng.normal(size=(n, 3)), rng.normal(size=n)
            np.testing.assert_allclose(linalg.matvec(A, v), A @ v, rtol=1e-13, atol=1e-13)
            np.testing.assert_allclose(linalg.matmul(A, B), A @ B, rtol=1e-13, atol=1e-13)
            np.testing.assert_allclose(linalg.matmul(A.T, B), A.T @ B, rtol=1e-13, atol=1e-13)
            np.testing.assert_allclose(linalg.matmul(B.T, A.T), B.T @ A.T, rtol=1e-13, atol=1e-13)
            scale = np.abs(np.linalg.solve(A, B)).max()
            np.testing.assert_allclose(linalg.lu_solve(A, B), np.linalg.solve(A, B), rtol=0, atol=1e-10 * scale)
            np.testing.assert_allclose(linalg.lu_solve_vector(A, v), np.linalg.solve(A, v), rtol=0,
                                       atol=1e-10 * np.abs(np.linalg.solve(A, v)).max())
    singular = np.array([[1.0, 2.0], [2.0, 4.0]])
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.solve(singular, np.ones(2))
    with pytest.raises(ValueError, match="singular"):
        linalg.lu_solve(np.zeros((2, 2)), np.ones((2, 1)))


def test_level_wrappers_compose_to_the_compiled_step(model, hover, controllers, rng):
    """cascade_step (one compiled call) equals level 3 -> level 2 -> level 1 through their Python wrappers,
    bit for bit, in every mode, including the bumpless transfer of a mode change."""
    from autopilot.control.cascade import MODES

    g = controllers.gains("default")
    for mode in MODES:
        for prev in ("nlpt", mode):
            cs = CascadeState(mode=prev, x=0.01, y=-0.02, z=0.003, psi=0.001, thrust=hover.u[:2] * 1.02)
            for x, ref in _near_hover(hover, rng):
                out = cascade_step(x, ref, model, g, cs, 0.01, mode)
                terms = cascade_terms(x, model, cs, g.thrust_floor)
                l3 = level3_attitude(mode, terms, ref, model, g, cs)
                l2 = level2_tilt(mode, terms, ref, model, g, l3.state, l3.theta_ref)
                l1 = level1_input(mode, terms, ref, model, g, l3.state, l3.phi_ref, l2.alpha_ref)
                assert np.array_equal(out.u, l1.u)
                assert (out.phi_ref, out.theta_ref, out.alpha_ref) == (l3.phi_ref, l3.theta_ref, l2.alpha_ref)
                assert out.state.mode == mode


def test_nominal_terms_are_pinocchios_m_g_and_christoffel_products(model, hover, rng):
    """The compiled terms the levels use: M and G of the compiled tree, C(q, q_dot) w by polarisation of the
    Coriolis vector, against Pinocchio's M, G and Christoffel matrix (2.46). Measured 8.5e-16 of the largest
    term; bound 1e-12."""
    from autopilot.control.cascade import nominal_terms

    K = model._kernel_params
    for _ in range(200):
        x = hover.x + rng.normal(0.0, 0.3, 20) * np.r_[[1.0] * 10, [5.0] * 10]
        q, qd = x[:10], x[10:]
        M, G, c, c3, c2 = nominal_terms(K, x)
        C = model.coriolis_matrix(q, qd)
        scale = np.abs(C @ qd).max() + np.abs(model.gravity(q)).max()
        np.testing.assert_allclose(M, model.mass_matrix(q), rtol=0, atol=1e-12 * np.abs(M).max())
        np.testing.assert_allclose(G, model.gravity(q), rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(c, C @ qd, rtol=0, atol=1e-12 * scale)
        level3 = [0, 1, 8, 9]
        np.testing.assert_allclose(c3, C[:, level3] @ qd[level3], rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(c2, C[:, 4:6] @ qd[4:6], rtol=0, atol=1e-12 * scale)


def test_nominal_terms_are_the_separate_passes_bit_for_bit(model, hover, rng):
    """The one-tree nominal terms: M, G, C q_dot and the two Christoffel products of separate mass_matrix and
    bias_force passes (christoffel_times), to the bit (the flights before the fused kernel)."""
    from autopilot.control.cascade import christoffel_times, nominal_terms
    from dynamics.compiled import bias_force, mass_matrix

    K, g = model._kernel_params, model.params.g
    for _ in range(50):
        x = hover.x + rng.normal(0.0, 0.3, 20) * np.r_[[1.0] * 10, [5.0] * 10]
        q, qd = x[:10], x[10:]
        w3, w2 = np.zeros(10), np.zeros(10)
        w3[[0, 1, 8, 9]], w2[4:6] = qd[[0, 1, 8, 9]], qd[4:6]
        want = (mass_matrix(K, q, 10), bias_force(K, q, np.zeros(10), 10, g), bias_force(K, q, qd, 10, 0.0),
                christoffel_times(K, q, qd, w3), christoffel_times(K, q, qd, w2))
        for got, ref in zip(nominal_terms(K, x), want):
            assert np.array_equal(got, ref)


def test_reference_packed_is_the_reference_in_the_kernels_layout():
    """A trajectory's reference carries its packed vector (pos .. snap, yaw and rates): the fields are views of it,
    read-only, and the cascade takes it as is, equal to the vector any other reference point packs to."""
    from autopilot.control.cascade import reference_vector
    from autopilot.control.reference import square_path

    traj = square_path()
    for t in (-1.0, 0.0, 3.3, 7.9, 12.0, traj.end_time + 1.0):
        ref = traj.evaluate(t)
        p = ref.packed
        r = reference_vector(ref)
        assert not p.flags.writeable and r.flags.writeable and np.array_equal(r, p)
        assert np.array_equal(p, np.concatenate([ref.pos, ref.vel, ref.acc, ref.jerk, ref.snap,
                                                 [ref.psi, ref.psi_dot, ref.psi_ddot]]))
        assert all(np.shares_memory(getattr(ref, k), p) for k in ("pos", "vel", "acc", "jerk", "snap"))
        point = RefPoint(pos=ref.pos.copy(), vel=ref.vel.copy(), acc=ref.acc.copy(), psi=ref.psi,
                         psi_dot=ref.psi_dot, psi_ddot=ref.psi_ddot)
        generic = reference_vector(point)
        assert np.array_equal(generic[:9], p[:9]) and np.array_equal(generic[15:], p[15:])
        assert not generic[9:15].any()            # no jerk, no snap: zeros


def test_the_state_vector_holds_the_fields_in_the_kernels_layout_and_refuses_a_wrong_thrust():
    from autopilot.control.cascade import S_LEN, S_THRUST, state_vector

    cs = CascadeState(mode="nlls", z=0.1, psi=-0.2, x=0.3, y=-0.4, load_x=0.5, load_y=-0.6, d_x=0.7, d_y=-0.8,
                      thrust=np.array([8.5, 8.25]))
    s = state_vector(cs)
    assert s.shape == (S_LEN,) and s.flags.writeable
    assert s.tolist() == [0.1, -0.2, 0.3, -0.4, 0.5, -0.6, 0.7, -0.8, 8.5, 8.25] and S_THRUST == 8
    with pytest.raises(ValueError, match="2 thrusts"):
        state_vector(dataclasses.replace(cs, thrust=np.zeros(3)))
