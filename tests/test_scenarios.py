"""Closed-loop scenarios of chapter 4 flown by the offline runner at 100 Hz."""

import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from autopilot.control.analysis import discrete_closed_loop, load_participation, discrete_closed_loop_matrix, \
    pendulum_equilibrium
from autopilot.control.gains import load_controllers
from dynamics.config import ParamError
from dynamics.model import TiltrotorModel
from dynamics.params import load_vehicle
from sim.runner import run_scenario
from sim.scenario import load_scenario, scenario_names
from tiltrotor.poles_cmd import THESIS_4_81


@pytest.fixture(scope="module")
def square_runs():
    return {c: run_scenario("square", c) for c in ("nlpt", "nlls")}


@pytest.mark.parametrize("controller", ["nlpt", "nlls"])
def test_hover_holds_the_equilibrium(controller, hover):
    res = run_scenario("hover", controller)
    assert res.stable and res.t_end == pytest.approx(20.0)
    spawn = np.r_[res.log.x[0, :3], np.zeros(7)]    # the SITL spawns the hover at its spawn point
    assert np.max(np.abs(res.log.x[:, :10] - (hover.q + spawn))) < 1e-4


def test_square_tradeoff_of_table_4_5(square_runs):
    nlpt, nlls = square_runs["nlpt"], square_runs["nlls"]
    assert nlpt.stable and nlls.stable
    # NLLS: less load swing, more x-y tracking error (thesis 4.4.1)
    assert nlls.scores["max_swing"]["g1"] < nlpt.scores["max_swing"]["g1"]
    assert nlls.scores["max_swing"]["g2"] < nlpt.scores["max_swing"]["g2"]
    assert nlls.scores["mse"]["x"] > nlpt.scores["mse"]["x"]
    assert nlls.scores["mse"]["y"] > nlpt.scores["mse"]["y"]
    for res in (nlpt, nlls):
        assert res.scores["mse"]["z"] < 1e-6 and res.scores["saturation_s"] == 0.0


# Measured MSE x, y (m^2) on square-step: nlpt 4.82e-3, 3.70e-3; nlls 1.37e-2, 1.29e-2. Bounds ~30 % above.
@pytest.mark.parametrize("controller,bound_x,bound_y", [("nlpt", 0.0065, 0.005), ("nlls", 0.018, 0.017)])
def test_square_with_yaw_steps_is_stable(controller, bound_x, bound_y):
    res = run_scenario("square-step", controller)
    assert res.stable
    assert res.scores["mse"]["x"] < bound_x and res.scores["mse"]["y"] < bound_y


def test_recover_returns_to_hover():
    res = run_scenario("recover", "nlls")
    assert res.stable
    # measured 7.1e-5 m at t = 20 s (y); bound 40 % above
    assert np.max(np.abs(res.log.x[-1, :3] - res.log.ref_pos[-1])) < 1e-4


def test_inverted_pendulum_stays_upright_and_follows_the_line():
    res = run_scenario("pendulum", "pendulum")
    assert res.stable
    # measured: swing 0.0366 deg (g1), 0.0321 deg (g2); error after 10 s 2.87 mm. Bounds ~35 % above.
    assert res.scores["max_swing"]["g1"] < 0.05 and res.scores["max_swing"]["g2"] < 0.045
    after = res.log.t > 10
    assert np.max(np.abs(res.log.x[after, :3] - res.log.ref_pos[after])) < 0.004
    assert res.log.ref_pos[-1, 0] > 1.9  # the reference flew 1.95 m along the 5 cm/s line, and the vehicle with it


def test_thesis_gains_at_1khz_reproduce_the_square_tradeoff():
    nlpt = run_scenario("square", "nlpt", gains="thesis", rate_hz=1000)
    nlls = run_scenario("square", "nlls", gains="thesis", rate_hz=1000)
    assert nlpt.stable and nlls.stable
    ratio_x = nlpt.scores["mse"]["x"] / nlls.scores["mse"]["x"]
    ratio_y = nlpt.scores["mse"]["y"] / nlls.scores["mse"]["y"]
    # Table 4.5: 0.62 and 0.72
    assert 0.4 < ratio_x < 0.8 and 0.5 < ratio_y < 0.9
    assert nlls.scores["max_swing"]["g1"] < nlpt.scores["max_swing"]["g1"]


def test_default_gains_meet_the_damping_goal_at_100hz():
    cp = load_controllers()
    g = cp.gains("default")
    model = TiltrotorModel(load_vehicle())
    for mode in ("nlpt", "nlls"):
        res = discrete_closed_loop(model, g, mode, 100.0)
        assert res.stable
        if mode == "nlls":
            assert res.min_damping() >= 0.3
        else:
            # NLPT feeds nothing back from the load: only its load-swing modes may stay below 0.3
            from dynamics.equilibrium import hover_equilibrium
            J = discrete_closed_loop_matrix(model, g, mode, 100.0, hover_equilibrium(model))
            z, share = load_participation(J)
            s = np.log(z.astype(complex)) * 100.0
            keep = (np.abs(s) > 1e-6) & (share < 0.5)
            assert np.min(-s[keep].real / np.abs(s[keep])) >= 0.3
            assert np.sum(~keep & (np.abs(s) > 1e-6)) == 4   # two load-swing pairs
    pmodel = TiltrotorModel(load_vehicle(overrides={"l": 2.0}))
    res = discrete_closed_loop(pmodel, g, "pendulum", 100.0, pendulum_equilibrium(pmodel))
    assert res.stable and res.min_damping() >= 0.3


def test_divergence_is_reported_not_raised():
    res = run_scenario("pendulum", "pendulum", gains="thesis")
    assert not res.stable
    assert res.status.value in ("diverged", "nonfinite") and "t =" in res.reason
    assert res.summary()["stable"] is False and "reason" in res.summary()


def test_divergence_names_each_bound_and_every_non_finite_entry():
    """The runner's stop rule on the true state: position error, tilt, rates, any NaN or infinity (the
    floats' fast path must not miss a NaN that is not the largest entry); no reference yet: no position error."""
    from sim.runner import ExitStatus, divergence

    ref, x = np.zeros(3), np.zeros(20)
    assert divergence(x, ref, 0.0) is None and divergence(x, np.full(3, np.nan), 0.0) is None
    for i in range(20):
        for bad in (np.nan, np.inf, -np.inf):
            y = x.copy()
            y[i] = bad
            assert divergence(y, ref, 1.0)[0] is ExitStatus.NONFINITE
    for i, value, word in ((0, 60.0, "position"), (4, 1.6, "attitude"), (3, -1.6, "attitude"), (12, 2e3, "velocity")):
        y = x.copy()
        y[i] = value
        status, reason = divergence(y, ref, 2.0)
        assert status is ExitStatus.DIVERGED and word in reason and "t = 2.00 s" in reason
    y = x.copy()
    y[0] = 60.0
    assert divergence(y, np.full(3, np.nan), 0.0) is None


def test_divergence_compiled_fast_path_decides_as_the_named_checks():
    """The compiled check (sim.bounds.inside_bounds, taken for arrays) against the named checks alone (taken for
    a state given as a list), on every entry at, inside and beyond each bound and with a NaN reference."""
    from sim.bounds import POSITION_BOUND, RATE_BOUND, TILT_BOUND
    from sim.runner import divergence

    edges = (0.0, TILT_BOUND, -TILT_BOUND, np.nextafter(TILT_BOUND, 2.0), POSITION_BOUND, -POSITION_BOUND - 1e-9,
             RATE_BOUND, -RATE_BOUND, np.nextafter(RATE_BOUND, 0.0), np.nan, np.inf)
    cases = 0
    for ref in (np.zeros(3), np.array([1.0, -2.0, 3.0]), np.full(3, np.nan), np.array([0.0, np.nan, 0.0])):
        for i in range(20):
            for value in edges:
                x = np.full(20, 0.01)
                x[i] = value
                assert divergence(x, ref, 1.0) == divergence(x.tolist(), ref, 1.0), (ref, i, value)
                cases += 1
    assert cases == 4 * 20 * len(edges)


def test_log_recorder_keeps_every_value_bit_for_bit_over_blocks_and_refuses_wrong_lengths():
    """LogRecorder.write's rows, kept and stored a block at a time, read back as the values given, bit for bit, over
    two block boundaries and with the table read in between (its last block partial), from arrays or from lists;
    NaN where no estimate or tether is given; a value of the wrong length is a ValueError at once, the rows before
    it kept."""
    from sim.runner import LogRecorder

    rng = np.random.default_rng(3)
    arrays, lists = LogRecorder(), LogRecorder()
    n = 2 * LogRecorder.BLOCK_ROWS + 5
    want = np.full((n, 41), np.nan)
    for k in range(n):
        t, x, u, ref, psi, d = k * 0.01, rng.normal(size=20), rng.normal(size=4), rng.normal(size=3), \
            float(rng.normal()), rng.normal(size=3)
        est = rng.normal(size=3) if k % 2 else None
        tether = rng.normal(size=6) if k % 3 else None
        arrays.write(t, x, u, ref, psi, d, est_pos=est, tether=tether)
        lists.write(t, x.tolist(), u.tolist(), ref.tolist(), psi, d.tolist(),
                    est_pos=None if est is None else est.tolist(), tether=None if tether is None else tether.tolist())
        want[k, :32] = [t, *x, *u, *ref, psi, *d]
        if est is not None:
            want[k, 32:35] = est
        if tether is not None:
            want[k, 35:] = tether
        if k == 700:                       # read mid-block: the rows so far, then writing goes on
            np.testing.assert_array_equal(arrays.table(), want[:701])
    a, b = arrays.table(), lists.table()
    assert a.shape == b.shape == (n, 41)
    np.testing.assert_array_equal(a, want)                  # NaN where the other is NaN
    np.testing.assert_array_equal(b, want)
    assert np.isnan(a[0, 32:41]).all() and not np.isnan(a[5, 32:41]).any()
    assert arrays.has_tether and lists.has_tether
    for recorder, x in ((arrays, np.zeros(5)), (lists, [0.0] * 5)):
        with pytest.raises(ValueError, match="x \\(20\\)"):
            recorder.write(1.0, x, np.zeros(4), np.zeros(3), 0.0, np.zeros(3))
        assert recorder.table().shape == (n, 41)
    with pytest.raises(ValueError):
        arrays.write(1.0, np.zeros(20), np.zeros(4), np.zeros(3), 0.0, np.zeros(3), tether=np.zeros(5))


def test_scenarios_load_and_bad_ones_are_refused(tmp_path):
    names = scenario_names()
    for n in ("hover", "square", "square-step", "recover", "disturbed", "pendulum"):
        assert n in names
        load_scenario(n)
    with pytest.raises(ParamError, match="unknown scenario"):
        load_scenario("nowhere")
    bad = tmp_path / "bad.yaml"
    bad.write_text("duration: 5\nreference: {type: spiral}\n")
    with pytest.raises(ParamError, match="reference.type"):
        load_scenario(bad)
    bad.write_text("duration: 5\nreference: {type: hold}\ndisturbances: [{axis: w, start: 0, end: 1, force: 1}]\n")
    with pytest.raises(ParamError, match="axis"):
        load_scenario(bad)


def test_disturbed_profile_is_fixed():
    sc = load_scenario("disturbed")
    np.testing.assert_array_equal(sc.disturbance(15.0)[:3], [0.5, 0.0, 0.0])
    np.testing.assert_array_equal(sc.disturbance(40.0)[:3], [0.0, -0.5, 0.5])
    np.testing.assert_array_equal(sc.disturbance(80.0), np.zeros(10))


def test_sim_command_json_log_and_plot(tmp_path):
    log, png = tmp_path / "f.csv", tmp_path / "f.png"
    out = subprocess.run([sys.executable, "-m", "tiltrotor.cli", "sim", "square", "--controller", "nlpt", "--json",
                          "--log", str(log), "--plot", str(png)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert set(data["mse"]) == {"x", "y", "z", "psi"} and set(data["iavu"]) == {"fR", "fL", "tauR", "tauL"}
    assert set(data["max_swing"]) == {"g1", "g2"} and data["stable"] is True
    assert log.stat().st_size > 10000 and png.stat().st_size > 20000


def test_poles_command_prints_thesis_comparison():
    out = subprocess.run([sys.executable, "-m", "tiltrotor.cli", "poles", "--controller", "nlpt", "--gains",
                          "thesis", "--continuous"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and "thesis (4.81)" in out.stdout
    js = subprocess.run([sys.executable, "-m", "tiltrotor.cli", "poles", "--controller", "nlpt", "--gains",
                         "thesis", "--continuous", "--json"], capture_output=True, text=True, timeout=300)
    computed = np.array([complex(re, im) for re, im in json.loads(js.stdout)["poles"]])
    thesis = np.array(THESIS_4_81)
    assert len(computed) == len(thesis) == 24 and thesis[0] == -96.34
    # pair each pole of (4.81) with one computed pole (one-to-one, least total distance)
    rows, cols = linear_sum_assignment(np.abs(thesis[:, None] - computed[None, :]))
    err = np.abs(thesis[rows] - computed[cols])
    fast = np.abs(thesis[rows]) >= 5.0
    # measured: fast poles within 1.32 % (-19.87 -> -19.61; -96.34 -> -96.26), slow ones within
    # 0.43 1/s (-4.75 +- 0.99j -> -4.58 +- 0.59j). Bounds ~30 % above.
    assert np.max(err[fast] / np.abs(thesis[rows][fast])) < 0.017
    assert np.max(err[~fast]) < 0.55
    assert abs(computed[cols[0]] - thesis[0]) < 0.1     # the -96.34 of (4.81): measured -96.261
    js = subprocess.run([sys.executable, "-m", "tiltrotor.cli", "poles", "--controller", "nlls", "--json"],
                        capture_output=True, text=True, timeout=300)
    data = json.loads(js.stdout)
    assert data["stable"] and data["min_damping"] >= 0.3 and data["rate_hz"] == 100.0


def test_gps_scenario_on_the_lkfui_estimate():
    res = run_scenario("gps")
    s = res.summary()
    assert s["stable"] and s["estimator"] == "lkfui"
    for axis in "xyz":
        assert s["est_err"]["p95"][axis] <= 0.253       # thesis 5.5: 0.253 m at 95 %
        assert s["est_err"]["p998"][axis] <= 0.38       # and 0.38 m at 99.8 %
        assert s["track_within_30cm"][axis] >= 0.95
    # the 1 s mean of the disturbance estimate is within a few tenths of a newton of the steps
    assert max(s["dist_rms_1s_mean"].values()) < 0.5


def test_thrust_inside_fraction_counts_periods_with_both_thrusts_off_their_limits():
    from sim.metrics import thrust_inside_fraction

    lo, hi = np.array([0.0, 0.0, -1.0, -1.0]), np.array([17.0, 17.0, 1.0, 1.0])
    u = np.array([[5.0, 5.0, 1.0, -1.0],        # servo torques at their limits do not count
                  [17.0, 5.0, 0.0, 0.0],        # a rotor at full thrust
                  [5.0, 0.0, 0.0, 0.0],         # a rotor off
                  [16.9, 0.1, 0.0, 0.0]])
    assert thrust_inside_fraction(u, lo, hi) == 0.5
    assert np.isnan(thrust_inside_fraction(np.zeros((0, 4)), lo, hi))
