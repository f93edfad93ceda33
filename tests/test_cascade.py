"""The nonlinear cascade (chapter 4): inverses, exactness at hover, anti-windup, bumpless switching."""

import dataclasses
import math

import numpy as np
import pytest

from autopilot.control.analysis import continuous_closed_loop
from autopilot.control.cascade import (CascadeController, CascadeState, RefPoint, cascade_step,
                                       solution1_attitude, solution2_attitude)
from autopilot.control.gains import load_controllers
from dynamics.config import ParamError
from dynamics.integrate import Plant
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
    bad.write_text("rate_hz: 100\ndefault_gain_set: x\ngain_sets: {}\n"
                   "defaults: {max_tilt: 0.7, thrust_floor: 0.5, integrator_limit: 5, level3_solution: 2,"
                   " thrust_filter_tau: 0.05, level2_inertia: locked}\n")
    with pytest.raises(ParamError, match="gain_sets"):
        load_controllers(bad)
    with pytest.raises(ParamError, match="unknown gain set"):
        load_controllers().gains("nope")
    with pytest.raises(ParamError, match="no such controller parameter"):
        load_controllers(overrides=["gain_sets.default.nlpt.q.kp=1"])
