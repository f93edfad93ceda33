"""The compiled kernels of dynamics/compiled.py against Pinocchio (the oracle) and the Python code they replace."""

import numpy as np
import pinocchio as pin
import pytest

from dynamics import compiled
from dynamics.equilibrium import hover_equilibrium
from dynamics.integrate import advance, rk4_step
from dynamics.model import _PERM, TiltrotorModel
from dynamics.params import load_vehicle
from dynamics.tether import FreeLoadVehicle, cable_tension

NOMINAL = load_vehicle()
REL = 1e-12       # relative to the largest entry; measured: M 3e-17, C q_d + G 1e-15, q_dd 9e-14 (ABA vs Cholesky)


def _models():
    rng = np.random.default_rng(7)
    return [TiltrotorModel(NOMINAL)] + [TiltrotorModel(NOMINAL.perturbed(0.3, rng)) for _ in range(3)]


MODELS = _models()


def _states(rng, n=60):
    for _ in range(n):
        q = rng.uniform(-np.pi, np.pi, 10)
        q[:3] = rng.uniform(-300.0, 300.0, 3)        # far from home: the kernels work about the vehicle's position
        q[4] = rng.uniform(-1.3, 1.3)
        yield q, rng.normal(0.0, 2.0, 10), rng.uniform(-1.0, 12.0, 4), rng.normal(0.0, 0.5, 10)


def _close(a, b, rel=REL):
    return float(np.abs(a - b).max()) <= rel * max(1.0, float(np.abs(b).max()))


def _rk4_reference(f, x, h):
    """The Python RK4 step the kernel replaces (dynamics/integrate.py before the kernels)."""
    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@pytest.mark.parametrize("model", MODELS, ids=["nominal", "perturbed1", "perturbed2", "perturbed3"])
def test_mass_matrix_and_bias_are_pinocchios(model, rng):
    """M(q) against the CRBA, C q_d + G against the RNEA, G and C q_d alone, for random states."""
    P = model._kernel_params
    for q, qd, _, _ in _states(rng):
        M = compiled.mass_matrix(P, q, 10)
        assert _close(M, model.mass_matrix(q)) and np.array_equal(M, M.T)
        ref = pin.rnea(model._model, model._data, q[_PERM], qd[_PERM], np.zeros(10))[_PERM]
        assert _close(compiled.bias_force(P, q, qd, 10, model.params.g), ref)
        assert _close(compiled.bias_force(P, q, np.zeros(10), 10, model.params.g), model.gravity(q))
        assert _close(compiled.bias_force(P, q, qd, 10, 0.0), model.coriolis_vector(q, qd))


@pytest.mark.parametrize("model", MODELS, ids=["nominal", "perturbed1", "perturbed2", "perturbed3"])
def test_forward_dynamics_is_pinocchios_aba(model, rng):
    """q_dd (2.65) of the kernel against Pinocchio's ABA on the same generalized force, with and without d."""
    for q, qd, u, d in _states(rng):
        assert _close(model.forward_dynamics(q, qd, u, d), model.forward_dynamics_aba(q, qd, u, d))
        assert _close(model.forward_dynamics(q, qd, u), model.forward_dynamics_aba(q, qd, u))
        x = np.concatenate([q, qd])
        xd = model.state_derivative(x, u, d)
        assert np.array_equal(xd[:10], qd) and np.array_equal(xd[10:], model.forward_dynamics(q, qd, u, d))


@pytest.mark.parametrize("inverted", [False, True], ids=["hanging", "inverted"])
def test_equilibria_are_pinocchios(inverted, rng):
    """At the hover and inverted-load equilibria (3.36): the same M, C q_d + G, and q_dd = 0 to 1e-12."""
    model = MODELS[0]
    P = model._kernel_params
    eq = hover_equilibrium(model, inverted=inverted, position=(3.0, -2.0, 10.0))
    q = eq.q
    assert _close(compiled.mass_matrix(P, q, 10), model.mass_matrix(q))
    assert _close(compiled.bias_force(P, q, np.zeros(10), 10, model.params.g), model.gravity(q))
    qdd, qdd_aba = model.forward_dynamics(q, np.zeros(10), eq.u), model.forward_dynamics_aba(q, np.zeros(10), eq.u)
    assert np.abs(qdd).max() < 1e-12 and np.abs(qdd - qdd_aba).max() < 1e-12
    qd = rng.normal(0.0, 0.5, 10)                        # moving through the equilibrium's configuration
    assert _close(model.forward_dynamics(q, qd, eq.u), model.forward_dynamics_aba(q, qd, eq.u))


@pytest.mark.parametrize("model", MODELS[:2], ids=["nominal", "perturbed1"])
def test_free_load_vehicle_is_pinocchios(model, rng):
    """The 8-DOF tree without the load (the slack cable): M8 and q_dd_8 against Pinocchio's CRBA and ABA."""
    free = FreeLoadVehicle(model.params)
    for q, qd, u, d in _states(rng, 30):
        q8, qd8 = q[:8], qd[:8]
        tau8 = model.generalized_input(q8, u)[:8] + d[:8]
        assert _close(compiled.mass_matrix(free._kernel_params, q8, 8), free.mass_matrix(q8))
        assert _close(free.vehicle_acceleration(q8, qd8, tau8), free.vehicle_acceleration_aba(q8, qd8, tau8))


def test_generalized_input_is_the_python_expression_bit_for_bit(rng):
    """B(q) u (2.60): the kernel against the scalar Python expression it copies, and against B(q) @ u."""
    model = MODELS[0]
    p = model.params
    import math

    kb, dy, dz, sb, cb = model._kb, p.d_y, p.d_z, math.sin(p.beta), math.cos(p.beta)
    for q, _, u, _ in _states(rng):
        cos, sin = math.cos, math.sin
        cf, sf, ct, st, cp, sp = cos(q[3]), sin(q[3]), cos(q[4]), sin(q[4]), cos(q[5]), sin(q[5])
        car, sar, cal, sal = cos(q[6]), sin(q[6]), cos(q[7]), sin(q[7])
        fr, fl = u[0], u[1]
        fx = sar * fr + sal * fl
        fy = (car * fr - cal * fl) * sb
        fz = (car * fr + cal * fl) * cb
        tx = (-car * cb * dy - kb * sar) * fr + (cal * cb * dy + kb * sal) * fl
        ty = (sar * dz + kb * car * sb) * fr + (sal * dz - kb * cal * sb) * fl
        tz = (sar * dy + kb * car * cb) * fr + (-sal * dy - kb * cal * cb) * fl
        ref = np.array([cp * ct * fx + (cp * st * sf - sp * cf) * fy + (cp * st * cf + sp * sf) * fz,
                        sp * ct * fx + (sp * st * sf + cp * cf) * fy + (sp * st * cf - cp * sf) * fz,
                        -st * fx + ct * sf * fy + ct * cf * fz,
                        tx, cf * ty - sf * tz, -st * tx + sf * ct * ty + cf * ct * tz, u[2], u[3], 0.0, 0.0])
        tau = model.generalized_input(q, u)
        assert np.array_equal(tau, ref)
        assert _close(tau, model.input_matrix(q) @ u, 1e-14)
        B = compiled.input_matrix(model._kernel_params, np.ascontiguousarray(q, dtype=float))    # the cascade's B
        for j, e in enumerate(np.eye(4)):
            assert np.array_equal(B[:, j], model.generalized_input(q, e))


def test_rk4_kernel_is_the_python_rk4_bit_for_bit(rng):
    """One kernel step equals the Python RK4 over the same derivative to the bit; n steps equal n single ones."""
    model = MODELS[1]
    for q, qd, u, d in _states(rng, 30):
        x = np.concatenate([q, qd])
        for dist in (None, d):
            ref = _rk4_reference(lambda z: model.state_derivative(z, u, dist), x, 0.004)
            assert np.array_equal(rk4_step(model, x, u, 0.004, dist), ref)
        y = x
        for _ in range(5):
            y = rk4_step(model, y, u, 0.002, d)
        assert np.array_equal(advance(model, x, u, 0.01, 0.002, d), y)
        assert np.array_equal(model.rk4(x, u, 0.002, 5, d), y)


def test_rk4_kernel_follows_pinocchios_rk4(rng):
    """50 RK4 steps of 2 ms from a swinging state: the kernel against RK4 on Pinocchio's ABA, to 1e-12."""
    model = MODELS[0]
    eq = hover_equilibrium(model, position=(0.0, 0.0, 5.0))
    x = eq.x.copy()
    x[8] += 0.3
    x[3:6] += 0.1
    x[10:] = rng.normal(0.0, 0.3, 10)
    ref = x.copy()
    for _ in range(50):
        ref = _rk4_reference(lambda z: np.concatenate([z[10:], model.forward_dynamics_aba(z[:10], z[10:], eq.u)]),
                             ref, 0.002)
    assert _close(model.rk4(x, eq.u, 0.002, 50), ref)


def test_cable_tension_kernel_is_the_python_tension_bit_for_bit(rng):
    """T and R d4 of compiled.taut_tension against dynamics.tether.cable_tension on the same q_dd."""
    model = MODELS[2]
    for q, qd, u, d in _states(rng, 40):
        x = np.concatenate([q, qd])
        qdd = model.forward_dynamics(q, qd, u, d)
        for force in (None, rng.normal(size=3)):
            t, offset = cable_tension(q, qd, qdd, model.params, force, with_offset=True)
            got = compiled.taut_tension(model._kernel_params, x, u, d, np.empty(0) if force is None else force)
            assert got == (t, *offset)


def test_saturate_is_vehicle_params_saturate(rng):
    p = NOMINAL
    lo, hi = np.array(p.u_min, float), np.array(p.u_max, float)
    for _ in range(200):
        u = rng.uniform(-30.0, 30.0, 4)
        u[rng.integers(4)] = rng.choice([np.nan, 0.0, -0.0, np.inf, -np.inf])
        np.testing.assert_array_equal(compiled.saturate(u, lo, hi), p.saturate(u))


def test_saturate_finite_into_keeps_the_held_command_for_a_nan_or_an_infinity(rng):
    """The autopilot's last step: u saturated, or the held command where any u is not a number or their sum
    overflows (``math.isfinite(sum(u))``, the rule it had in Python)."""
    p = NOMINAL
    lo, hi = np.array(p.u_min, float), np.array(p.u_max, float)
    held = p.saturate(rng.uniform(-30.0, 30.0, 4))
    for _ in range(50):
        u = rng.uniform(-30.0, 30.0, 4)
        out = np.full(4, -7.0)
        compiled.saturate_finite_into(u, held, lo, hi, out)
        np.testing.assert_array_equal(out, p.saturate(u))
        for bad in ([np.nan], [np.inf], [-np.inf], [1e308, 1e308]):
            v = u.copy()
            v[rng.permutation(4)[:len(bad)]] = bad
            out = np.full(4, -7.0)
            compiled.saturate_finite_into(v, held, lo, hi, out)
            np.testing.assert_array_equal(out, held)


def _slack_derivative_reference(plant, y, u):
    """The slack plant's y_dot as dynamics/integrate.py computed it before the kernels (contact in Python,
    Pinocchio's ABA)."""
    q8, p4, qd8, v4 = y[:8], y[8:11], y[11:19], y[19:22]
    tau = plant.model.generalized_input(q8, u)[:8] + plant._d[:8]
    gear = plant.contact.gear_generalized_force(q8, qd8)
    if gear is not None:
        tau[:6] += gear
    out = np.empty(22)
    out[:8], out[8:11] = qd8, v4
    out[11:19] = plant.free.vehicle_acceleration_aba(q8, qd8, tau)
    out[19:22] = plant.free.load_acceleration(v4, plant.contact.load_force(p4, v4))
    return out


@pytest.mark.parametrize("drag", [0.0, 0.3])
def test_slack_kernel_is_the_python_slack_plant_with_the_ground(drag, rng):
    """Slack cable on the ground (gear and load touching, anchored or not): the kernel's y_dot against the Python
    contact forces and Pinocchio's ABA, to 1e-12; one RK4 step of it against the Python RK4 of the same y_dot."""
    from dynamics.integrate import Plant, _rk4
    from dynamics.state import State

    p = load_vehicle(overrides={"tether": "cable", "load_drag": drag})
    model = TiltrotorModel(p)
    x = np.zeros(20)
    x[2] = 0.148
    plant = Plant(model, State(x), ground=True)
    plant.set_slack(x[:8], x[10:18], np.array([0.3, 0.0, -0.001]), np.zeros(3))
    for k in range(300):
        y = plant._y.copy()
        y[:8] += rng.normal(0.0, 0.02, 8)
        y[8:11] += rng.normal(0.0, 0.01, 3)
        y[11:] += rng.normal(0.0, 0.3, 11)
        plant.contact.gear.anchor[:] = [None if rng.random() < 0.3 else tuple(rng.normal(0.0, 0.2, 2))
                                        for _ in range(4)]
        plant.contact.load.anchor[0] = None if k % 3 == 0 else tuple(rng.normal(0.0, 0.2, 2))
        plant._d = rng.normal(0.0, 0.1, 10)
        u = rng.uniform(0.0, 5.0, 4)
        assert _close(plant._slack_derivative(y, u), _slack_derivative_reference(plant, y, u))
        if k % 30 == 0:
            ref = _rk4(lambda z: plant._slack_derivative(z, u), y, 0.004)
            assert np.array_equal(plant._slack_rk4(y, u, 0.004, plant._anchors()), ref)


def test_cable_angles_kernel_is_the_numpy_expression(rng):
    """gamma and gamma_dot of the cable's direction: the kernel against the numpy expression it replaces."""
    from dynamics.kinematics import euler_rate_matrix, rotation_body_to_world
    from dynamics.tether import cable_angles

    for _ in range(500):
        q8, qd8 = rng.normal(size=8), rng.normal(size=8)
        p4, v4, last = q8[:3] + rng.normal(0.0, 0.3, 3), rng.normal(size=3), float(rng.normal() * 5.0)
        R = rotation_body_to_world(q8[3], q8[4], q8[5])
        omega = euler_rate_matrix(q8[3], q8[4]) @ qd8[3:6]
        d = R.T @ (p4 - q8[:3])
        dist = float(np.linalg.norm(d))
        n = d / dist
        ddot = R.T @ (v4 - qd8[:3]) - np.cross(omega, d)
        ndot = (ddot - n * (n @ ddot)) / dist
        g2 = np.arctan2(-n[0], -n[2])
        g2 += 2.0 * np.pi * round((last - g2) / (2.0 * np.pi))
        gamma, rate = cable_angles(q8, qd8, p4, v4, last)
        assert _close(gamma, np.array([np.arcsin(n[1]), g2]), 1e-13)
        assert _close(rate, np.array([ndot[1] / np.sqrt(1.0 - n[1] ** 2), (n[2] * ndot[0] - n[0] * ndot[2])
                                      / (n[0] ** 2 + n[2] ** 2)]), 1e-12)


def test_rk4_tension_is_the_step_then_the_tension(rng):
    """The cable's fused substep in the air: the RK4 step and the tension at its end, bit for bit."""
    model = MODELS[0]
    P = model._kernel_params
    for q, qd, u, d in _states(rng, 20):
        x = np.concatenate([q, qd])
        x1, t1 = compiled.rk4_tension(P, x, u, d, 0.01)
        assert np.array_equal(x1, compiled.rk4(P, x, u, d, 0.01, 1))
        assert t1 == compiled.taut_tension(P, x1, u, d, np.empty(0))[0]


def test_taut_tension_and_rk4_is_the_tension_then_the_step(rng):
    """The log's fused call (the cable's columns at the period's start, then its RK4 steps): bit for bit the two."""
    model = MODELS[1]
    P = model._kernel_params
    for q, qd, u, d in _states(rng, 20):
        x = np.concatenate([q, qd])
        d_before = rng.normal(0.0, 0.5, 10)
        lo, hi = np.array(model.params.u_min), np.array(model.params.u_max)
        u = u * 1.6 - 2.0                             # beyond the limits on some draws
        for before in (d_before, d, d.copy(), -0.0 * d, np.empty(0)):   # a change of disturbance, none, the same
            for n in (1, 2):
                us, y, load, end = np.full(4, np.nan), np.full(20, np.nan), np.full(3, np.nan), np.full(1, np.nan)
                tension = compiled.taut_tension_and_rk4(P, x, u, lo, hi, before, d, 0.01 / n, n, us, y, load, end)
                assert np.array_equal(us, model.params.saturate(u))
                assert np.array_equal(y, compiled.rk4(P, x, us, d, 0.01 / n, n))
                t, rx, ry, rz = compiled.taut_tension(P, x, us, before, np.empty(0))
                assert tension == t
                assert load.tolist() == [x[0] + rx, x[1] + ry, x[2] + rz]
                assert end.item(0) == compiled.taut_tension(P, y, us, d, np.empty(0))[0]    # the step's end
                again = np.full(20, np.nan)                                                 # without it
                assert compiled.taut_tension_and_rk4(P, x, u, lo, hi, before, d, 0.01 / n, n, us, again, load,
                                                     np.empty(0)) == tension and np.array_equal(again, y)


@pytest.mark.parametrize("model", MODELS[:2], ids=["nominal", "perturbed1"])
def test_mass_matrix_and_bias_forces_share_one_tree_bit_for_bit(model, rng):
    """M(q) and several C(q, v) v + G passes on one tree: mass_matrix and bias_force of each, bit for bit."""
    P = model._kernel_params
    for q, qd, _, _ in _states(rng, 20):
        rates = np.stack([np.zeros(10), qd, 2.0 * qd, rng.normal(0.0, 1.0, 10)])
        gravity = np.array([model.params.g, 0.0, model.params.g, 0.0])
        M, b = compiled.mass_matrix_and_bias_forces(P, q, rates, gravity)
        assert np.array_equal(M, compiled.mass_matrix(P, q, 10))
        for j in range(4):
            assert np.array_equal(b[j], compiled.bias_force(P, q, rates[j], 10, gravity[j]))
