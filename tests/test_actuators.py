"""Actuator dynamics (dynamics/actuators.py): rotor lag and slew limit, tilt-servo torque-speed line."""

import math

import numpy as np
import pytest

from dynamics.actuators import ActuatorDynamics
from dynamics.integrate import rk4_step

H = 0.01          # the SITL's RK4 substep at 100 Hz
W0 = math.radians(60.0) / 0.24   # ArduPilot SITL servo_rate: 0.24 s per 60 deg = 4.363 rad/s


def actuators(params, **keys):
    return ActuatorDynamics(params.with_overrides({k: v for k, v in keys.items()}))


def test_ideal_actuators_return_the_command_unchanged(params):
    act = ActuatorDynamics(params)
    assert act.ideal
    u = np.array([7.3, 6.1, 0.42, -0.9])
    out = act.substep(u, H, np.array([3.0, -2.0]))
    assert out is not u and np.array_equal(out, u)
    for keys in ({"rotor_time_constant": 0.03}, {"thrust_slew_rate": 100.0}, {"servo_speed_max": W0}):
        assert not actuators(params, **keys).ideal


def test_rotor_lag_step_response_is_exact_at_substep_ends(params):
    tau, f_end = 0.03, 10.0
    act = actuators(params, rotor_time_constant=tau)
    act.reset([0.0, 4.0])
    impulse = np.zeros(2)
    for k in range(1, 31):
        out = act.substep([f_end, 4.0, 0.0, 0.0], H, [0.0, 0.0])
        impulse += out[:2] * H
        t = k * H
        closed = f_end * (1.0 - math.exp(-t / tau))
        assert act.thrust[0] == pytest.approx(closed, abs=1e-12)
        # the held value is the substep mean: the impulse is the integral of the closed form
        assert impulse[0] == pytest.approx(f_end * (t - tau * (1.0 - math.exp(-t / tau))), abs=1e-12)
        assert act.thrust[1] == 4.0 and out[1] == 4.0
    assert out[2] == 0.0 and out[3] == 0.0           # ideal servos pass their torques


def test_thrust_slew_limit_ramps_at_the_limit(params):
    act = actuators(params, thrust_slew_rate=100.0)   # tau = 0: a pure ramp
    act.reset([0.0, 0.0])
    first = act.substep([10.0, 0.0, 0.0, 0.0], H, [0.0, 0.0])
    assert first[0] == pytest.approx(0.5, abs=1e-12) and act.thrust[0] == pytest.approx(1.0, abs=1e-12)
    for k in range(2, 15):
        act.substep([10.0, 0.0, 0.0, 0.0], H, [0.0, 0.0])
        assert act.thrust[0] == pytest.approx(min(100.0 * k * H, 10.0), abs=1e-12)


def test_lag_with_slew_limit_matches_a_fine_integration_and_never_exceeds_the_rate(params):
    tau, slew = 0.03, 170.0
    act = actuators(params, rotor_time_constant=tau, thrust_slew_rate=slew)
    act.reset([2.0, 2.0])
    cmds = [16.0] * 8 + [1.0] * 12 + [9.0] * 10       # steps up, down and a small one (unlimited)
    f, dt = 2.0, 1e-6                                  # reference: Euler on the clipped ODE, 1 us
    for c in cmds:
        before = act.thrust[0]
        act.substep([c, c, 0.0, 0.0], H, [0.0, 0.0])
        for _ in range(int(H / dt)):
            f += dt * max(-slew, min(slew, (c - f) / tau))
        assert abs(act.thrust[0] - before) <= slew * H + 1e-12
        assert act.thrust[0] == pytest.approx(f, abs=2e-4)   # Euler's error at 1 us: 1.7e-4 N at most
    assert np.array_equal(act.thrust, [act.thrust[0]] * 2)


def _fly_1dof(act, j, torque, w, steps):
    """Integrate j w' = tau exactly under the held torque of the right servo; rates at substep ends."""
    rates = []
    for _ in range(steps):
        tau = act.substep([0.0, 0.0, torque, 0.0], H, [w, 0.0])[2]
        w += tau * H / j
        rates.append(w)
    return np.array(rates)


def test_servo_rate_never_exceeds_the_no_load_speed_under_max_torque(params):
    act = actuators(params, servo_speed_max=W0)
    j, tmax = params.I2[1], params.servo_torque_max
    rates = _fly_1dof(act, j, tmax, 0.0, 30)
    assert rates.max() <= W0 * (1 + 1e-12)
    # the exact solution of j w' = tmax (1 - w / w0) from rest (time constant j w0 / tmax = 0.3 ms)
    t = H * np.arange(1, 31)
    assert np.allclose(rates, W0 * (1.0 - np.exp(-t * tmax / (j * W0))), rtol=0, atol=1e-12)
    # an explicit hold of the line at the substep start would give tmax H / j = 143 rad/s
    assert tmax * H / j > 30 * W0
    # reversing at full speed: full braking torque until rest, then the line backwards
    rev = _fly_1dof(act, j, -tmax, W0, 5)
    t0 = j * W0 / tmax
    assert rev[0] == pytest.approx(-W0 * (1.0 - math.exp(-(H - t0) * tmax / (j * W0))), abs=1e-12)
    assert rev.min() >= -W0 * (1 + 1e-12)


def test_servo_torque_inside_the_envelope_acts_unchanged(params):
    act = actuators(params, servo_speed_max=W0)
    j = params.I2[1]
    small = 1e-4                                   # reaches 0.014 rad/s in one substep, far below w0
    out = act.substep([5.0, 5.0, small, -small], H, [0.0, 0.0])
    assert out[2] == small and out[3] == -small and out[0] == 5.0
    # beyond w0 (pushed by the body): no torque along the motion; against it the command acts until
    # the servo has stopped and reversed to where the line gives 0.7 N m, then the line: the held torque
    # is that substep's mean
    out = act.substep([0, 0, 0.5, -0.7], H, [1.2 * W0, 1.2 * W0])
    t1 = j * (0.3 * W0 + 1.2 * W0) / 0.7
    v_end = W0 + (0.3 * W0 - W0) * math.exp(-(H - t1) / (j * W0))
    assert out[2] == 0.0 and out[3] == pytest.approx(-j * (v_end + 1.2 * W0) / H, abs=1e-12)
    # half torque from rest: linear up to where the line gives 0.5 N m, then the line
    w = _fly_1dof(act, j, 0.5, 0.0, 1)[0]
    vc, t1 = W0 * 0.5, j * W0 * 0.5 / 0.5
    assert w == pytest.approx(W0 + (vc - W0) * math.exp(-(H - t1) / (j * W0)), abs=1e-12)


def test_servo_speed_limit_in_the_coupled_model(params):
    """Full torque on the right servo from hover in the 10-DOF model: the rate stays within 1 % of w0."""
    from dynamics.equilibrium import hover_equilibrium
    from dynamics.model import TiltrotorModel

    p = params.with_overrides({"servo_speed_max": W0, "tether": "rod"})
    model = TiltrotorModel(p)
    eq = hover_equilibrium(model)
    act = ActuatorDynamics(p)
    act.reset(eq.u)
    x = eq.x.copy()
    u = eq.u.copy()
    u[2] = p.servo_torque_max
    peak = 0.0
    for _ in range(20):
        x = rk4_step(model, x, act.substep(u, H, x[16:18]), H)
        peak = max(peak, abs(x[16]))
    # measured 1.0078 w0 (the tilt DOF's effective inertia is 0.91 % below I2_yy), bound 1.015 w0
    assert W0 * 0.999 < peak < W0 * 1.015


def test_a_rotor_at_its_command_holds_it_exactly(params):
    act = actuators(params, rotor_time_constant=0.03, thrust_slew_rate=170.0, servo_speed_max=W0)
    act.reset([8.006746, 7.680192])
    for _ in range(100):
        out = act.substep([8.006746, 7.680192, 0.0, 0.0], H, [0.0, 0.0])
    assert out.tolist() == [8.006746, 7.680192, 0.0, 0.0] and act.thrust.tolist() == [8.006746, 7.680192]
