"""NLSD, the law that tracks like NLPT and swings like NLLS (issue 15): goal numbers on `square`,
stability on the hard scenarios and a small Monte Carlo, its ZOH poles at hover, its design model,
its mode number and its parameters."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from autopilot.config import load_autopilot_config
from autopilot.control.analysis import discrete_closed_loop, discrete_closed_loop_matrix, load_participation
from autopilot.control.cascade import CascadeState, outer_acceleration, reference_load_offset
from autopilot.control.gains import PID, OuterGains, load_controllers
from autopilot.control.law import build_law
from autopilot.control.reference import square_path
from autopilot.control.swing_damping import design_constants, pole_placement, slow_poles, with_nlsd_gains
from autopilot.core import Autopilot
from dynamics.config import ParamError
from dynamics.equilibrium import hover_equilibrium
from dynamics.model import TiltrotorModel
from dynamics.params import load_vehicle
from mavlink_contract import modes
from sim.runner import run_scenario


@pytest.fixture(scope="module")
def square_runs():
    return {c: run_scenario("square", c) for c in ("nlsd", "nlpt", "nlls")}


# ------------------------------------------------------------------ the goal of issue 15 on `square`
def test_square_tracks_like_nlpt_and_swings_like_nlls(square_runs):
    """Goal: MSE x, y <= 5e-3 m^2 and swing <= 2.2 deg after 5 s, at 100 Hz.

    Measured: NLSD MSE x 1.370e-3, y 1.321e-3 m^2, swing 1.32 / 1.19 deg (NLPT 4.85e-3 / 4.65e-3,
    8.98 / 5.09 deg; NLLS 1.60e-2 / 1.44e-2, 1.98 / 2.20 deg). Bounds about 10 % above measured.
    """
    r = square_runs["nlsd"]
    s = r.scores
    assert r.stable and r.rate_hz == 100.0 and s["saturation_s"] == 0.0
    assert s["mse"]["x"] < 1.5e-3 and s["mse"]["y"] < 1.45e-3
    assert s["max_swing"]["g1"] < 1.45 and s["max_swing"]["g2"] < 1.3
    assert s["mse"]["z"] < 1e-9 and s["mse"]["psi"] < 7e-3          # 4.8e-11, 6.58e-3 measured
    nlpt, nlls = square_runs["nlpt"].scores, square_runs["nlls"].scores
    for ax in "xy":                        # better than both on both scores
        assert s["mse"][ax] < nlpt["mse"][ax] / 3 and s["mse"][ax] < nlls["mse"][ax] / 10
    for g in ("g1", "g2"):
        assert s["max_swing"][g] < nlls["max_swing"][g] and s["max_swing"][g] < nlpt["max_swing"][g] / 3


def test_square_swing_is_damped_not_just_small_at_the_end(square_runs):
    """The release from pi/10 (18 deg) is damped within 2 s: NLSD's largest deviation over 2-5 s is
    1.65 deg (NLPT, which does not feed the load back, 12.3 deg). Bound 2 deg."""
    r = square_runs["nlsd"]
    t, q = r.log.t, r.log.x[:, :10]
    sel = (t >= 2.0) & (t < 5.0)
    dev = np.degrees(np.abs(q[sel][:, 8:10] - r.gamma_eq)).max()
    assert dev < 2.0


# ------------------------------------------------------------------ stability on the hard scenarios
@pytest.mark.parametrize("scenario,bounds", [
    # measured MSE x, y (m^2) and swing (deg): bounds about 15 % above
    ("square-step", (1.29e-3, 1.14e-3, 0.95, 1.82)),
    ("recover", (1.31e-2, 8.65e-3, 0.06, 0.17)),
    ("disturbed", (5.24e-4, 6.57e-4, 3.41, 3.09)),
])
def test_hard_scenarios_are_stable(scenario, bounds):
    r = run_scenario(scenario, "nlsd")
    assert r.stable, r.reason
    s = r.scores
    mx, my, g1, g2 = bounds
    assert s["mse"]["x"] < 1.15 * mx and s["mse"]["y"] < 1.15 * my
    assert s["max_swing"]["g1"] < 1.15 * g1 + 0.05 and s["max_swing"]["g2"] < 1.15 * g2 + 0.05


def test_recover_needs_the_acceleration_bound():
    """From q(0) at pi/4 the feedback demand is bounded at 2 m/s^2; at 3 m/s^2 the vehicle flips
    (attitude beyond 1.5 rad at 0.31 s, measured), which is what the bound is for."""
    r = run_scenario("recover", "nlsd", overrides=["controllers.gain_sets.default.nlsd.accel_limit=3.0"])
    assert not r.stable and "attitude" in r.reason


def test_small_monte_carlo_of_the_square():
    """+-30 % masses and inertias, seeds 0-9: all stable, worst MSE x/y 2.11e-3 m^2, worst swing
    2.20 / 4.26 deg (seed 8). Bounds about 10 % above.
    The 100-draw Monte Carlo is `tiltrotor sweep square --controller nlsd --runs 100 --set uncertainty=0.3`."""
    worst = np.zeros(3)
    for seed in range(10):
        r = run_scenario("square", "nlsd", seed=seed, uncertainty=0.3)
        assert r.stable, (seed, r.reason)
        s = r.scores
        worst = np.maximum(worst, [max(s["mse"]["x"], s["mse"]["y"]), s["max_swing"]["g1"], s["max_swing"]["g2"]])
    assert worst[0] < 2.35e-3 and worst[1] < 2.45 and worst[2] < 4.7, worst


def test_on_the_lkfui_estimate_the_gps_set_beats_nlls_on_both_scores():
    """`square-lkfui` (the pair's square mission on the LKFUI, 10 Hz DGPS, seed 0) with the `gps` set,
    whose NLSD is softer (the estimate's 0.12 m noise through the default set's k_p = -4 swings the
    load 3.7 / 4.8 deg). Measured: NLSD MSE x 1.47e-2, y 2.34e-2 m^2, swing 1.72 / 1.90 deg; NLLS
    2.39e-2, 3.06e-2, 1.92 / 2.18 deg; NLPT 1.43e-2, 2.37e-2, 4.39 / 3.29 deg. Bounds: NLSD within
    5 % of measured, and below NLLS on both scores."""
    runs = {c: run_scenario("square-lkfui", c, gains="gps") for c in ("nlsd", "nlls")}
    assert all(r.stable for r in runs.values())
    s, n = runs["nlsd"].scores, runs["nlls"].scores
    assert s["mse"]["x"] < 1.55e-2 and s["mse"]["y"] < 2.46e-2
    assert s["max_swing"]["g1"] < 1.81 and s["max_swing"]["g2"] < 2.0
    for ax in "xy":
        assert s["mse"][ax] < n["mse"][ax]
    for g in ("g1", "g2"):
        assert s["max_swing"][g] < n["max_swing"][g]


# ------------------------------------------------------------------ ZOH poles at hover
@pytest.fixture(scope="module")
def model():
    return TiltrotorModel(load_vehicle())


def test_zoh_poles_at_hover_are_damped(model):
    """Exact 100 Hz ZOH loop at hover (`tiltrotor poles --controller nlsd`): stable, smallest damping
    0.273 (bound 0.27), every pole below 15 rad/s left of -0.394 (bound -0.39). NLPT leaves its
    load-swing modes (load participation > 0.5) at damping 0.034 and 0.056 (friction only); NLSD's
    is -1.59 +- 5.58j, damping 0.273 (NLLS: 0.324)."""
    gains = load_controllers().gains("default")
    res = discrete_closed_loop(model, gains, "nlsd", 100.0)
    assert res.stable and res.min_damping() > 0.27
    assert slow_poles(model, gains, 100.0).real.max() < -0.39

    def load_mode_damping(mode):
        z, share = load_participation(discrete_closed_loop_matrix(model, gains, mode, 100.0, hover_equilibrium(model)))
        s = np.log(z[share > 0.5].astype(complex)) * 100.0
        return (-s.real / np.abs(s)).min()

    assert load_mode_damping("nlpt") < 0.06 and load_mode_damping("nlsd") > 0.27
    gps = discrete_closed_loop(model, load_controllers().gains("gps"), "nlsd", 100.0)
    assert gps.stable and gps.min_damping() > 0.23          # 0.238 measured (the softer set of the estimate)


def test_design_model_places_the_poles_and_gives_back_nlpt(model):
    """pole_placement solves the characteristic polynomial of the design model exactly; with the load
    poles left at the friction pair -0.2 +- 4.43j it returns NLPT's gains (s_p, s_d ~ 0)."""
    w2, c = design_constants(model)
    assert w2 == pytest.approx(19.62) and c == pytest.approx(0.4)
    poles = [-0.4, -1.2 + 1.2j, -1.2 - 1.2j, -2 + 3j, -2 - 3j]
    k = pole_placement(poles, w2, c)
    # closed loop on [int e, e, e_dot, d, d_dot]: e_ddot = v, d_ddot = -c d_dot - w2 d - v
    row = np.array([k["ki"], k["kp"], k["kd"], k["sp"], k["sd"]])
    A = np.zeros((5, 5))
    A[0, 1] = A[1, 2] = A[3, 4] = 1.0
    A[2] = row
    A[4] = -row + np.array([0, 0, 0, -w2, -c])
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A)), np.sort_complex(np.array(poles)), atol=1e-9)
    nlpt = np.roots([1, 1.62935, 1.47912, 0.39353]).tolist()
    k0 = pole_placement(nlpt + [-0.2 + np.sqrt(w2 - 0.04) * 1j, -0.2 - np.sqrt(w2 - 0.04) * 1j], w2, c)
    assert k0["kp"] == pytest.approx(-1.47912, rel=1e-9) and k0["kd"] == pytest.approx(-1.62935, rel=1e-9)
    assert abs(k0["sp"]) < 1e-9 and abs(k0["sd"]) < 1e-9
    with pytest.raises(ValueError, match="need 5 poles"):
        pole_placement(poles[:4], w2, c)


def test_shipped_gains_are_the_refined_design(model):
    """The file's gains are design_gains' answer from the placement above (reproduced to 1e-5)."""
    g = load_controllers().gains("default").outer("nlsd")
    assert (g.x, g.y) == (PID(kp=-4.02926, ki=-1.20449, kd=-2.90529),) * 2
    assert g.swing == PID(kp=4.53151, kd=1.8736) and g.accel_limit == 2.0
    # a worse gain for comparison: the raw placement, before refinement, is less damped on the real loop
    w2, c = design_constants(model)
    raw = with_nlsd_gains(load_controllers().gains("default"),
                          pole_placement([-0.4, -1.2 + 1.2j, -1.2 - 1.2j, -2 + 3j, -2 - 3j], w2, c))
    p = slow_poles(model, raw, 100.0)
    assert (-p.real / np.abs(p)).min() < 0.21          # 0.204 measured


# ------------------------------------------------------------------ the law's pieces
def test_reference_load_offset_is_plumb_at_rest_and_follows_the_specific_force():
    l, g = 0.5, 9.81
    rest = SimpleNamespace(acc=np.zeros(3), jerk=np.zeros(3), snap=np.zeros(3))
    d, dd = reference_load_offset(rest, l, g)
    assert np.array_equal(d, np.zeros(2)) and np.array_equal(dd, np.zeros(2))
    a = np.array([1.0, -0.5, 0.0])
    d, _ = reference_load_offset(SimpleNamespace(acc=a), l, g)     # no jerk, snap: zero
    np.testing.assert_allclose(d, -l * a[:2] / np.linalg.norm(a + [0, 0, g]), rtol=1e-12)
    # d_dot_ref is the time derivative of the quasi-static offset along the square (no snap term)
    traj = square_path()
    no_snap = lambda r: SimpleNamespace(acc=r.acc, jerk=r.jerk, snap=np.zeros(3))
    for t in (0.7, 2.1, 3.9, 6.3):
        h = 1e-5
        dp = reference_load_offset(no_snap(traj.evaluate(t + h)), l, g)[0]
        dm = reference_load_offset(no_snap(traj.evaluate(t - h)), l, g)[0]
        np.testing.assert_allclose(reference_load_offset(traj.evaluate(t), l, g)[1], (dp - dm) / (2 * h),
                                   atol=1e-7)


def test_feedback_demand_is_bounded_and_freezes_the_integrators():
    g = OuterGains(x=PID(kp=-4.0, ki=-1.0, kd=-3.0), y=PID(kp=-4.0, ki=-1.0, kd=-3.0),
                   swing=PID(kp=4.5, kd=1.9), accel_limit=2.0)
    ref = SimpleNamespace(pos=np.zeros(3), vel=np.zeros(3), acc=np.array([0.3, 0.0, 0.0]))
    q, qd = np.zeros(10), np.zeros(10)
    d, d_dot = np.array([0.0, 0.0, -0.5]), np.zeros(3)
    d_ref, _ = reference_load_offset(ref, 0.5, 9.81)
    swing = 4.5 * (d[:2] - d_ref)                   # the load hangs plumb; the reference wants it to lag
    assert swing[0] == pytest.approx(4.5 * 0.5 * 0.3 / np.hypot(0.3, 9.81)) and swing[1] == 0.0
    small = q.copy()
    small[0] = 0.1
    v, rates = outer_acceleration("nlsd", g, small, qd, ref, CascadeState(mode="nlsd"), d, d_dot, 0.5, 9.81)
    np.testing.assert_allclose(v, ref.acc[:2] + [-0.4, 0.0] + swing, atol=1e-12)
    assert rates == {"x": 0.1, "y": 0.0}
    big = q.copy()
    big[0], big[1] = 3.0, -4.0                # feedback about (-12, 16): bounded to norm 2 along it
    fb = np.array([-12.0, 16.0]) + swing
    v, rates = outer_acceleration("nlsd", g, big, qd, ref, CascadeState(mode="nlsd"), d, d_dot, 0.5, 9.81)
    np.testing.assert_allclose(v - ref.acc[:2], 2.0 * fb / np.linalg.norm(fb), atol=1e-12)
    assert rates == {}


# ------------------------------------------------------------------ a law like the others
def test_nlsd_is_builtin_law_6_and_plugins_start_at_7():
    assert int(modes.Law.NLSD) == 6 and modes.FIRST_PLUGIN_LAW == 7
    assert modes.law_name(6) == "NLSD" and modes.LAW_BY_NAME["NLSD"].number == modes.Law.NLSD
    assert [m.name for m in modes.LAWS[:6]] == ["NLPT", "NLLS", "PENDULUM", "DSTABLE", "HINF", "NLSD"]


def test_ctl_law_switches_to_nlsd_and_back(model):
    """The autopilot's set_law (what the CTL_LAW parameter calls) flies NLSD on the shared cascade."""
    from mavlink_contract.geodesy import field_home

    ap = Autopilot(load_autopilot_config(), model, field_home())
    assert ap.set_law(int(modes.Law.NLSD)) == "" and ap.law_name == "nlsd"
    assert ap.law().controller is ap.law(int(modes.Law.NLPT)).controller
    assert ap.set_law(int(modes.Law.NLPT)) == "" and ap.law_name == "nlpt"


def test_swing_gains_and_missing_gains_are_clear_errors(model):
    with pytest.raises(ParamError, match=r"nlsd\.swing\.ki: unknown gain \(allowed: kp, kd\)"):
        load_controllers(overrides=["gain_sets.default.nlsd.swing.ki=1.0"])
    with pytest.raises(ParamError, match=r"nlsd\.accel_limit"):
        load_controllers(overrides=["gain_sets.default.nlsd.accel_limit=-1.0"])
    gains = load_controllers().gains("default")
    bare = type(gains)(**{**gains.__dict__, "modes": {k: v for k, v in gains.modes.items() if k != "nlsd"}})
    with pytest.raises(ParamError, match="no gains for mode 'nlsd'"):
        build_law("nlsd", model, gains=bare)
