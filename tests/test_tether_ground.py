"""The cable (taut = the thesis's rod, slack = a free load, impulsive re-tautening) and the ground contact."""

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest

from configuration import load_config
from dynamics.config import ParamError
from dynamics.contact import check_contact_substep
from dynamics.equilibrium import hover_equilibrium
from dynamics.integrate import Plant
from dynamics.model import TiltrotorModel, _PERM
from dynamics.params import load_vehicle
from dynamics.state import State
from dynamics.tether import (FreeLoadVehicle, cable_angles, cable_tension, load_position_velocity,
                             retaut, taut_energy, taut_linear_momentum)
from sim.runner import run_scenario
from sitl.vehicle import SitlVehicle

CABLE = load_vehicle(overrides={"tether": "cable"})
ROD = load_vehicle(overrides={"tether": "rod"})


@pytest.fixture(scope="module")
def model():
    return TiltrotorModel(CABLE)


def _placed(v, dz=0.0, roll=0.0):
    """``v`` lifted by ``dz`` and rolled by ``roll`` (the load where it lies), at rest, no point anchored."""
    q8 = v.plant.state.x[:8].copy()
    q8[2] += dz
    q8[3] = roll
    v.plant.set_slack(q8, np.zeros(8), v.plant.load_position_velocity()[0], np.zeros(3))
    v.plant.contact.gear.anchor[:] = [None] * 4
    return v


def _sitl(**sets):
    conf = load_config({"sitl": {k: v for k, v in sets.items() if k in ("spawn", "spawn_load_offset_m", "substep")},
                        "vehicle": {k: v for k, v in sets.items() if k not in ("spawn", "spawn_load_offset_m",
                                                                               "substep")}},
                       command="sitl")
    return SitlVehicle(conf.vehicle, conf.sitl, conf.gps)


# ---------------------------------------------------------------------------- taut: the thesis's model

def test_a_taut_cable_flies_the_rods_model_bit_for_bit():
    """The thesis's square (load released from pi/10) with the cable: never slack, the same flight to the bit."""
    rod = run_scenario("square")
    cable = run_scenario("square", overrides=["vehicle.tether=cable"])
    assert np.array_equal(cable.log.x, rod.log.x) and np.array_equal(cable.log.u, rod.log.u)
    taut, tension = cable.log.tether[:, 1], cable.log.tether[:, 0]
    assert taut.all() and 0.30 < tension.min() < CABLE.m4 * CABLE.g < tension.max() < 0.75   # measured 0.39..0.64 N


def test_tension_is_m4_g_at_hover_and_the_hinge_reaction_of_the_rnea(model):
    eq = hover_equilibrium(model, position=(0, 0, 10))
    qdd = model.forward_dynamics(eq.q, np.zeros(10), eq.u)
    assert cable_tension(eq.q, np.zeros(10), qdd, CABLE) == pytest.approx(CABLE.m4 * CABLE.g, abs=1e-13)
    # Independent reference: Pinocchio's RNEA joint force of the gamma_1 hinge (the load's subtree), along the
    # cable (z of the hinge frame; the load sits at -l on it). Measured max difference 5e-15 N over 200 states.
    pm, pd = model._model, model._data
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(200):
        q, qd, u = rng.normal(0, 0.6, 10), rng.normal(0, 1.0, 10), rng.uniform(0, 12, 4)
        qdd = model.forward_dynamics(q, qd, u)
        pin.rnea(pm, pd, q[_PERM], qd[_PERM], qdd[_PERM])
        worst = max(worst, abs(pd.f[pm.getJointId("gamma_1")].linear[2] - cable_tension(q, qd, qdd, CABLE)))
    assert worst < 1e-12


# ---------------------------------------------------------------------------- re-tautening

def _slack_at_length(rng, free):
    """A random slack state with the load exactly at the cable's length, moving outwards."""
    q8 = np.concatenate([rng.normal(0, 1, 3), rng.normal(0, 0.4, 5)])
    qd8 = rng.normal(0, 1, 8)
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    p4 = q8[:3] + CABLE.l * n
    v4 = qd8[:3] + rng.normal(0, 1, 3) + 2.0 * n          # the load flies away from the hinge
    return np.concatenate([q8, p4, qd8, v4])


def test_retautening_never_gains_energy_and_keeps_the_linear_momentum(model):
    free = FreeLoadVehicle(CABLE)
    rng = np.random.default_rng(3)
    gains, momentum = [], []
    for _ in range(300):
        y = _slack_at_length(rng, free)
        x, bounced = retaut(model, free, y, 0.0, restitution=0.0)
        assert bounced is None
        gains.append(taut_energy(model, x) - free.energy(y))
        momentum.append(np.abs(taut_linear_momentum(model, x) - free.linear_momentum(y)).max())
        p4, v4 = load_position_velocity(x[:10], x[10:], CABLE.l)
        assert np.linalg.norm(p4 - y[8:11]) < 1e-12             # the angles read back put the load where it was
    assert max(gains) < 0.0                                      # measured: every impact loses energy
    assert max(momentum) < 1e-12                                 # measured 4e-15 N s


def test_a_restitution_bounce_keeps_momentum_loses_energy_and_stays_slack(model):
    free = FreeLoadVehicle(CABLE.with_overrides({"restitution": 0.5}))
    rng = np.random.default_rng(4)
    for _ in range(50):
        y = _slack_at_length(rng, free)
        _, after = retaut(model, free, y, 0.0, restitution=0.5)
        assert free.energy(after) < free.energy(y)
        assert np.abs(free.linear_momentum(after) - free.linear_momentum(y)).max() < 1e-12
        n = (after[8:11] - after[:3]) / CABLE.l
        assert (after[19:22] - after[11:14]) @ n < 0.0               # the load moves back inwards: slack


def test_a_released_load_falls_freely_and_the_cable_catches_it_at_its_length(model):
    """Vehicle alone trimmed to hover, load released at rest 0.3 m under the hinge: free fall of 0.2 m, caught at
    t = sqrt(2 * 0.2 / g) (located inside the 10 ms substep), with an inelastic loss and no gain."""
    p = CABLE
    free = FreeLoadVehicle(p)
    eq = hover_equilibrium(TiltrotorModel(p.with_overrides({"m4": 1e-9})), position=(0, 0, 10))
    plant = Plant(model, State(eq.x))
    plant.set_slack(eq.q[:8], np.zeros(8), eq.q[:3] + np.array([0, 0, -0.3]), np.zeros(3))
    e0 = free.energy(np.concatenate([eq.q[:8], eq.q[:3] + [0, 0, -0.3], np.zeros(11)]))
    for _ in range(30):
        plant.update(eq.u, 0.01)
    taut = [e for e in plant.events if e.kind == "taut"]
    assert len(taut) == 1 and plant.taut
    assert taut[0].t == pytest.approx(math.sqrt(2 * 0.2 / p.g), abs=2e-4)     # the vehicle sags a little too
    assert taut[0].energy_change < 0.0 and plant.energy_gain_max == 0.0
    assert plant.energy() < e0


def test_cutting_the_thrust_under_a_swinging_load_slackens_the_cable_and_it_catches_again(model):
    eq = hover_equilibrium(model, position=(0, 0, 10))
    plant = Plant(model, State(eq.x))
    for _ in range(5):
        plant.update(eq.u * 3.0, 0.01)         # yank the load up: the cable goes slack when the push stops
    for _ in range(50):
        plant.update(np.zeros(4), 0.01)
    for _ in range(100):
        plant.update(eq.u * 1.5, 0.01)
    kinds = [e.kind for e in plant.events]
    assert "slack" in kinds and "taut" in kinds
    assert plant.energy_gain_max <= 1e-9


# ---------------------------------------------------------------------------- ground contact

def test_the_vehicle_rests_on_its_gear_without_creeping_for_60_s():
    v = _sitl()
    for _ in range(100):                                         # settles within 1 s
        v.update(np.zeros(4))
    x1, p1 = v.plant.state.x.copy(), v.plant.load_position_velocity()[0]
    for _ in range(6000):
        v.update(np.zeros(4))
    x2, p2 = v.plant.state.x, v.plant.load_position_velocity()[0]
    assert np.abs(x2[:3] - x1[:3]).max() < 1e-6                 # measured 1.2e-7 m (goal: 1 mm)
    assert np.degrees(np.abs(x2[3:6] - x1[3:6])).max() < 1e-4   # measured 1.4e-5 deg (goal: 0.1 deg)
    assert np.abs(p2 - p1).max() < 1e-9                          # the load: measured 0 (goal: 1 mm)
    assert not v.crashed() and v.at_rest_on_ground()


def test_a_drop_from_0_3_m_comes_to_rest_losing_energy_and_is_a_hard_landing():
    v = _placed(_sitl(), dz=0.3)
    energies = [v.plant.energy()]
    for _ in range(300):
        v.update(np.zeros(4))
        energies.append(v.plant.energy())
    rises = np.diff(energies)
    assert rises.max() < 1e-9                                    # never gains (contact springs counted)
    assert v.at_rest_on_ground()
    speed = float(v.crash_reason.split("touchdown at ")[1].split(" m/s")[0])
    assert 2.33 <= speed <= 2.44                                 # sqrt(2 g 0.3) = 2.43 m/s, within g h; > 1.5


def test_a_gentle_touchdown_is_not_a_crash_and_tipping_over_is():
    v = _placed(_sitl(), dz=0.05)                                # 0.99 m/s at the ground
    for _ in range(100):
        v.update(np.zeros(4))
    assert not v.crashed() and v.touchdowns and max(s for _, s in v.touchdowns) < 1.5
    tipped = _placed(_sitl(), dz=0.1, roll=math.radians(70))
    for _ in range(20):
        tipped.update(np.zeros(4))
    assert "tipped over: tilt 70.0 deg" in tipped.crash_reason


def test_kinetic_friction_above_static_is_refused():
    with pytest.raises(ParamError, match=r"friction_kinetic: must not exceed friction_static \(0\.8\), got 0\.9"):
        load_vehicle(overrides={"friction_kinetic": 0.9})


def test_a_contact_too_stiff_for_the_substep_is_refused_with_the_limit():
    with pytest.raises(ParamError, match=r"unstable with the 10 ms substep: RK4's limit .* is [0-9.]+ ms"):
        _sitl(ground_stiffness=200000.0)
    m6 = FreeLoadVehicle(CABLE).mass_matrix(np.zeros(8))[:6, :6]
    assert check_contact_substep(CABLE, m6, 0.01) == pytest.approx(0.0149, abs=5e-4)   # measured 14.9 ms
    # kept per set of figures: the same limit as computed afresh, and a stiffer contact is not served the old one
    from dynamics import contact
    assert check_contact_substep(CABLE, m6, 0.01) == contact._contact_limit_of(CABLE, m6)
    with pytest.raises(ParamError, match="unstable with the 10 ms substep"):
        check_contact_substep(dataclasses.replace(CABLE, ground_stiffness=200000.0), m6, 0.01)
    assert check_contact_substep(CABLE, m6 * 1.5, 0.01) == contact._contact_limit_of(CABLE, m6 * 1.5)


# ---------------------------------------------------------------------------- the landed start

def test_the_ground_spawn_is_landed_with_the_cable_slack_and_the_load_on_the_ground():
    v = _sitl(spawn_load_offset_m=[0.1, 0.0])
    x = v.plant.state.x
    assert not v.plant.taut and v.on_ground() and v.at_rest_on_ground()
    assert x[2] == pytest.approx(0.15 - 1.543 * 9.81 / 8000, abs=1e-6)         # gear 15 cm, 1.9 mm sink
    p4 = v.plant.load_position_velocity()[0]
    assert p4[0] == pytest.approx(0.1) and -2e-3 < p4[2] < 0.0
    # the load-angle sensor reads the cable's direction: towards the load, 0.1 m ahead, 0.149 m down
    assert x[9] == pytest.approx(math.atan2(-0.1, x[2] - p4[2]), abs=1e-9) and x[8] == pytest.approx(0.0)
    assert np.array_equal(v.initial_input, np.zeros(4))


def test_a_ground_spawn_needs_the_cable_and_the_load_within_its_reach():
    with pytest.raises(ParamError, match="spawn: ground needs vehicle.tether: cable"):
        _sitl(tether="rod")
    with pytest.raises(ParamError, match="beyond the cable"):
        _sitl(spawn_load_offset_m=[0.6, 0.0])


def test_the_slack_cable_angles_are_the_taut_gammas_at_the_cables_length(model):
    rng = np.random.default_rng(5)
    for _ in range(50):
        q, qd = rng.normal(0, 0.5, 10), rng.normal(0, 1, 10)
        p4, v4 = load_position_velocity(q, qd, CABLE.l)
        gamma, gamma_dot = cable_angles(q[:8], qd[:8], p4, v4, q[9])
        assert np.allclose(gamma, q[8:10], atol=1e-12) and np.allclose(gamma_dot, qd[8:10], atol=1e-9)


# ---------------------------------------------------------------------------- the ground cycle

@pytest.fixture(scope="module")
def ground_cycle():
    return run_scenario("ground-cycle")


def test_the_ground_cycle_lifts_the_load_off_sets_it_down_and_lands(ground_cycle):
    """Measured: lift-off 2.96 s, set-down 21.46 s, touchdown 22.61 s at 0.302 m/s (a gear point 0.538 m/s as the
    pitched vehicle levels), swing after lift-off 0.0003 / 0.153 deg, tension 0.378 .. 0.495 N, no energy gain;
    bounds ~30 % around those."""
    s = ground_cycle.scores
    assert ground_cycle.stable and s["landed"]
    assert 2.5 < s["load_liftoff_s"] < 3.5 and 20.5 < s["load_setdown_s"] < s["vehicle_touchdown_s"] < 23.5
    log = ground_cycle.log
    assert (log.tether[log.t < 2.0, 5] > 0.5).all() and (log.u[log.t < 2.0, :2] == 0).all()   # disarmed, down
    assert s["touchdown_speed_m_s"] < 0.4 and s["gear_impact_speed_m_s"] < 0.7   # goal 0.5 (the body's)
    assert max(s["max_swing_after_liftoff_deg"].values()) < 0.25               # goal 5 deg
    assert 0.3 < s["tension_min_n"] < CABLE.m4 * CABLE.g < s["tension_max_n"] * 1.01 < 0.65
    assert s["energy_gain_j"] <= 1e-6


def test_the_autopilot_starts_disarmed_on_the_ground_and_armed_in_the_air(ground_cycle):
    from sim.runner import FlightPlan, build_flight, control_period, plan_config

    for spawn, armed in (("ground", False), ("air", True)):
        conf = plan_config([f"sitl.spawn={spawn}"])
        flight = build_flight(FlightPlan(config=conf, true_params=conf.vehicle, seed=0, law=None, disturbance=None,
                                         initial=None, inverted=False, force_noise=False))
        u = control_period(flight)
        assert flight.autopilot.ap.armed is armed
        assert bool((u[:2] == 0).all()) is (not armed)


def test_update_with_tension_writes_the_load_into_a_float_vector_only():
    """``Plant.update_with_tension(load=...)``: the load's position written into the vector given (a view of a row:
    the values returned without it, bit for bit); another shape or dtype is a ValueError before the step (the
    compiled step would misread it), the plant left as it was."""
    a, b = _sitl(spawn="air"), _sitl(spawn="air")
    u = a.equilibrium.u * 1.01
    row = np.full(6, np.nan)
    t, load = a.plant.update_with_tension(u, 0.01, np.zeros(10), load=row[2:5])
    want_t, want_load = b.plant.update_with_tension(u, 0.01, np.zeros(10))
    assert t == want_t and load.tolist() == want_load.tolist() == row[2:5].tolist()
    assert np.isnan(row[[0, 1, 5]]).all() and np.array_equal(a.plant.state.x, b.plant.state.x)
    x, d = a.plant.state.x, a.plant._d
    for bad in (np.zeros((3, 1)), np.zeros((1, 3)), np.zeros(3, dtype=np.float32), np.zeros(3, dtype=int), np.zeros(4),
                [0.0, 0.0, 0.0]):
        with pytest.raises(ValueError, match="float vector of 3 values"):
            a.plant.update_with_tension(u, 0.01, np.zeros(10), load=bad)
        assert a.plant.state.x is x and a.plant._d is d


@pytest.mark.parametrize("sets, fused", [({"spawn": "air", "spawn_altitude_m": 5.0, "tether": "rod"}, 150),
                                         ({"spawn": "air", "spawn_altitude_m": 5.0, "tether": "rod", "substep": 0.005}, 0),
                                         ({"spawn": "air", "tether": "cable"}, 150),
                                         ({"spawn": "air", "spawn_altitude_m": 5.0, "tether": "cable", "yank": True},
                                          100),
                                         ({"spawn": "air", "tether": "cable", "substep": 0.005}, 0),
                                         ({"spawn": "ground", "tether": "cable"}, 0)],
                         ids=["rod", "rod-substeps", "cable", "cable-slack", "cable-substeps", "landed"])
def test_update_with_the_tether_row_is_the_row_then_the_update(sets, fused, monkeypatch):
    """``update(u, tether_row=True)`` (the log's cable columns computed with the step): the row ``tether_row(u)``
    gives before ``update(u)``, and the same state after, bit for bit, in a new array (the old one, which the log's
    row and the sensor frame hold, left as it was) -- the rod and the taut cable in the air on
    the fused call (the cable going slack on the separate ones, from the period where it does), with substeps and
    on the ground on the separate ones."""
    from dynamics import compiled, integrate

    sets = dict(sets)
    yank = sets.pop("yank", False)
    sitl_keys = ("spawn", "spawn_altitude_m", "substep")
    conf = load_config({"sitl": {k: v for k, v in sets.items() if k in sitl_keys},
                        "vehicle": {k: v for k, v in sets.items() if k not in sitl_keys}}, command="sitl")
    a, b = (SitlVehicle(conf.vehicle, conf.sitl, conf.gps) for _ in range(2))
    calls, kernel = [], compiled.taut_tension_and_rk4
    monkeypatch.setattr(integrate, "_taut_tension_and_rk4", lambda *args: calls.append(1) or kernel(*args))
    rng = np.random.default_rng(4)
    trim = a.equilibrium.u
    slackened_after_the_fused_call = []        # periods whose fused step went slack: done again on the separate calls
    for k in range(150):
        if yank:             # the load yanked up, the thrust cut, then caught: slack and taut again in the air
            u = trim * (3.0 if k < 5 else 0.0 if k < 55 else 1.5)
        else:
            u = trim * (1.0 + rng.normal(0.0, 0.05, 4)) if sets["spawn"] == "air" else trim * (k / 100.0)
        want = a.tether_row(u)
        a.update(u)
        fused_before, taut_before = len(calls), b.plant.taut
        x_before = b.plant.state.x
        x_was = x_before.copy()
        got = b.update(u, tether_row=True)
        assert b.plant.state.x is not x_before and np.array_equal(x_before, x_was)    # replaced, never written
        if taut_before and not b.plant.taut and len(calls) > fused_before:
            slackened_after_the_fused_call.append(k)
        assert np.array_equal(got, want, equal_nan=True), k
        assert np.array_equal(b.plant.state.x, a.plant.state.x) and b.t == a.t
        assert np.array_equal(b.u, b.params.saturate(u)) and np.array_equal(b.u, a.u)   # the row's input
        assert b.plant.taut == a.plant.taut and b.plant.events == a.plant.events
        assert b.plant._gamma2 == a.plant._gamma2          # the slack angles' branch, kept from the last taut step
    if yank:         # slack in period 5 (its fused step undone), taut again at 0.55 s: 6 + 94 taut periods fused
        assert [e.kind for e in b.plant.events] == ["slack", "taut"] and slackened_after_the_fused_call == [5]
    assert len(calls) == fused
    assert b.update(trim) is None
