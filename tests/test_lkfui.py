"""LKFUI and classic KF (thesis chapter 5): model, gain, bias, tracking, faulty fixes, accuracy.

The truth in these tests is a point mass (mass = vehicle total mass) at 100 Hz,
m xi_dd = T^I + d - m g e_z, integrated exactly under a zero-order hold; the
filters get T^I with 1 N (3 sigma) noise and DgpsEmulator fixes. Because both
filters are linear with data-independent gains, the mean of the estimation
error equals the error of a noise-free run: bias is measured exactly that way,
and confirmed with noise.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from autopilot.estimation.lkfui import (ClassicKf, Lkfui, constrained_gain, input_matrix, known_force_enu,
                                        load_estimator, make_estimator, process_noise, steady_covariance,
                                        transition, white_force_q, window_weights)
from dynamics.config import ParamError
from dynamics.kinematics import rotation_body_to_world
from autopilot.estimation.force_noise import ForceNoise
from sitl.gps import DgpsEmulator, GpsFix, load_sensors

PRM = load_estimator()
PRM_THESIS = load_estimator(overrides={"q_model": "diag"})      # the thesis's Q (5.38)
SENS = load_sensors()

# Disturbance profile of these tests (N, world ENU), held from each time on.
STEPS = ((0.0, (0.0, 0.0, 0.0)), (5.0, (2.0, -1.5, 1.0)), (15.0, (-3.0, 2.0, -2.0)),
         (25.0, (1.0, 3.0, -1.0)), (35.0, (0.0, 0.0, 0.0)), (45.0, (-2.0, -2.0, 3.0)))


def step_profile(t: float) -> np.ndarray:
    d = STEPS[0][1]
    for t0, v in STEPS:
        if t >= t0 - 1e-12:
            d = v
    return np.array(d, dtype=float)


def simulate(estimators, seed=0, duration=60.0, disturbance=step_profile, sensors=None,
             gps_noise=True, force_noise=True, on_step=None):
    """Fly a point mass along a gentle manoeuvre; feed the same data to every estimator.

    Returns (t, true positions, dict name -> estimated positions, dict name -> list of
    (t, d_hat, d_true, x_post) at each assimilated fix).
    """
    sp = sensors if sensors is not None else SENS
    if not gps_noise:
        sp = sp.with_overrides({"pos_sigma3_m": 0.0, "vel_sigma3_m_s": 0.0})
    gps = DgpsEmulator(sp, seed=seed)
    fnoise = ForceNoise(sp.force_sigma3_n if force_noise else 0.0, seed=seed)
    m, g, tau = PRM.mass_kg, PRM.gravity_m_s2, PRM.tau_s
    n = int(round(duration / tau))
    p, v = np.zeros(3), np.zeros(3)
    ts = np.arange(1, n + 1) * tau
    truth = np.zeros((n, 3))
    est_p = {k: np.zeros((n, 3)) for k in estimators}
    dh = {k: [] for k in estimators}
    noise = fnoise.sample(n)
    for fx in gps.sample(0.0, p, v):
        for k, e in estimators.items():
            if e.correct(fx):
                dh[k].append((0.0, e.state.d_hat.copy(), disturbance(0.0), e.state.x_post.copy()))
    for i in range(n):
        t = i * tau
        a_cmd = np.array([0.5 * math.sin(0.3 * t), 0.4 * math.cos(0.2 * t), 0.2 * math.sin(0.5 * t)])
        thrust = m * a_cmd + np.array([0.0, 0.0, m * g])
        d = disturbance(t)
        acc = (thrust + d) / m - np.array([0.0, 0.0, g])
        p = p + tau * v + 0.5 * tau * tau * acc
        v = v + tau * acc
        tn = ts[i]
        fixes = gps.sample(tn, p, v)
        for k, e in estimators.items():
            e.predict(tn, thrust + noise[i])
            for fx in fixes:
                if e.correct(fx):
                    dh[k].append((tn, e.state.d_hat.copy(), d, e.state.x_post.copy()))
            est_p[k][i] = e.estimate.position if on_step is None else on_step(k, e, tn, p, v)
        truth[i] = p
    return ts, truth, est_p, dh


# ------------------------------------------------------------------------------ params, model
def test_params_defaults_and_errors(tmp_path, params):
    assert PRM.h == 10 and PRM.tau_s == 0.01 and PRM.gps_period_s == 0.1
    assert PRM.mass_kg == pytest.approx(params.mass) and PRM.gravity_m_s2 == params.g
    assert PRM.q_diag == (1e-3, 1e-3, 1e-3, 2e-3, 2e-3, 2e-3)                         # (5.38)
    assert PRM.q_model == "white_force" and PRM.force_sigma_n == 0.5
    assert np.array_equal(PRM_THESIS.q_matrix, np.diag(PRM.q_diag))
    assert np.array_equal(process_noise(PRM, "lkf"), np.diag(PRM.q_diag))           # the KF keeps (5.38)
    with pytest.raises(ParamError, match="q_model"):
        load_estimator(overrides={"q_model": "full"})
    with pytest.raises(ParamError, match="force_sigma_n"):
        load_estimator(overrides={"force_sigma_n": -0.1})
    assert np.allclose(np.sqrt(PRM.r_diag), [0.5] * 3 + [0.1 / 3] * 3)              # section 5.5
    assert load_estimator(overrides=["filter=lkf"]).filter == "lkf"
    assert isinstance(make_estimator(load_estimator(overrides={"filter": "lkf"})), ClassicKf)
    with pytest.raises(ParamError, match="gps_period_s.*integer"):
        load_estimator(overrides={"gps_period_s": 0.105})
    with pytest.raises(ParamError, match="bogus"):
        load_estimator(overrides={"bogus": 1})
    with pytest.raises(ParamError, match=r"r_diag\[2\]"):
        load_estimator(overrides={"r_diag": [1, 1, 0, 1, 1, 1]})
    bad = tmp_path / "est.yaml"
    bad.write_text("filter: ukf\n")
    with pytest.raises(ParamError, match="est.yaml"):
        load_estimator(bad)


def test_known_force_matches_model(model, rng):
    for _ in range(20):
        q = rng.normal(size=10)
        u = np.array([rng.uniform(0, 17), rng.uniform(0, 17), 0.1, -0.2])
        f = known_force_enu(rotation_body_to_world(*q[3:6]), q[6], q[7], u[0], u[1], model.params.beta)
        assert np.allclose(f, model.generalized_input(q, u)[:3], atol=1e-12)


def test_multirate_matrices():
    """A_Ts = A^h and sum_j A^j G = Gbar (5.3), (5.8)-(5.10)."""
    m, tau, h = PRM.mass_kg, PRM.tau_s, PRM.h
    A, G = transition(tau), input_matrix(tau, m)
    assert np.allclose(np.linalg.matrix_power(A, h), transition(PRM.gps_period_s), atol=1e-15)
    gsum = sum(np.linalg.matrix_power(A, j) @ G for j in range(h))
    assert np.allclose(gsum, input_matrix(PRM.gps_period_s, m), rtol=1e-12, atol=0)


def test_white_force_q_closed_form_and_gbar_invariance():
    """white_force_q = sigma^2 sum_j A^j G G^T A^jT; the LKFUI ignores Q's part in the range of Gbar."""
    m, tau, h, sig = PRM.mass_kg, PRM.tau_s, PRM.h, PRM.force_sigma_n
    A, G = transition(tau), input_matrix(tau, m)
    exact = sig ** 2 * sum(np.linalg.matrix_power(A, j) @ G @ G.T @ np.linalg.matrix_power(A, j).T for j in range(h))
    Q = white_force_q(sig, tau, h, m)
    assert np.allclose(Q, exact, rtol=1e-12, atol=0) and np.array_equal(PRM.q_matrix, Q)
    assert Q[0, 0] == pytest.approx(3.2757e-7, rel=1e-4) and Q[3, 3] == pytest.approx(9.8516e-5, rel=1e-4)
    # Q minus its Gbar part: diag(sig^2 tau^4 h (h^2 - 1) / (12 m^2), 0) per axis
    gb = input_matrix(PRM.gps_period_s, m)
    q_out = sig ** 2 * tau ** 4 * h * (h * h - 1) / (12 * m * m)
    shift = Q - (Q[3, 3] / gb[3, 0] ** 2) * gb @ gb.T
    assert np.allclose(shift, np.diag([q_out] * 3 + [0.0] * 3), atol=1e-20, rtol=0)
    full, diag = Lkfui(PRM), Lkfui(PRM)
    diag._Q = np.diag([q_out] * 3 + [0.0] * 3)

    def record(k, e, t, p, v):
        if k == "diag":
            assert np.allclose(e.state.x_post, full.state.x_post, atol=1e-10, rtol=0)
            assert np.allclose(e.state.P_post, full.state.P_post, atol=1e-14, rtol=0)
        return e.estimate.position

    simulate({"full": full, "diag": diag}, seed=4, duration=10.0, on_step=record)
    assert full.state.fixes_used == 101


def test_steady_covariance():
    """Fixed point of (5.24)-(5.25): the thesis's LKFUI sigma 0.124 m, the derived Q's 0.041 m (0.0333 m/s both)."""
    for prm, sp in ((PRM_THESIS, 0.1242), (PRM, 0.0408)):
        P = steady_covariance(prm)
        assert np.allclose(np.sqrt(np.diag(P)), [sp] * 3 + [0.0333] * 3, atol=5e-4, rtol=0)
        est = Lkfui(prm)
        est.reset(0.0, covariance=P)
        est.predict(0.1, HOVER)
        est.correct(_fix(0.1, [0.0] * 3, [0.0] * 3))
        assert np.allclose(est.state.P_post, P, rtol=1e-9, atol=1e-15)
    assert np.allclose(np.sqrt(np.diag(steady_covariance(PRM, "lkf"))), [0.1241] * 3 + [0.0282] * 3, atol=5e-4)


def test_window_weights_least_squares_mean(rng):
    """disturbance_mean = slope of the line fitted to the running sum of increments; for d_k made of
    differences of white velocity-fix errors its variance is 6n / ((n+1)(n+2)) of the flat mean's."""
    for n in (1, 4, 10):
        w = window_weights(n)
        d = rng.normal(size=n)
        c = np.concatenate([[0.0], np.cumsum(d)])
        assert w.sum() == pytest.approx(1.0) and w @ d == pytest.approx(np.polyfit(np.arange(n + 1), c, 1)[0])
    n = 10
    D = np.eye(n, n + 1, 1) - np.eye(n, n + 1)               # d_k = e_k - e_(k-1)
    var = {k: v @ D @ D.T @ v for k, v in (("ls", window_weights(n)), ("flat", np.full(n, 1.0 / n)))}
    assert var["ls"] / var["flat"] == pytest.approx(6 * n / ((n + 1) * (n + 2)))    # 0.4545: sigma x 0.67


# ------------------------------------------------------------------------------ gain
def _random_spd(rng, n):
    M = rng.normal(size=(n, n))
    return M @ M.T + n * np.eye(n)


def test_constrained_gain_properties(rng):
    P, R = _random_spd(rng, 6), np.diag(rng.uniform(0.1, 1.0, 6))
    Pyy, Pxy = P + R, P
    E = F = input_matrix(0.1, PRM.mass_kg)
    L, K = constrained_gain(Pxy, Pyy, E, F)
    assert np.allclose(K, Pxy @ np.linalg.inv(Pyy))
    assert np.allclose(L @ E, F, atol=1e-12)                                         # (5.15)

    def joseph_trace(L):
        I = np.eye(6) - L
        return np.trace(I @ P @ I.T + L @ R @ L.T)

    # L has minimum trace among gains satisfying the constraint (5.28)
    N = np.eye(6) - E @ np.linalg.pinv(E)          # D N E = 0 for any D
    for _ in range(10):
        assert joseph_trace(L + 1e-3 * rng.normal(size=(6, 6)) @ N) > joseph_trace(L)
    # vacuous constraint: F = K E (K already satisfies it) or no columns -> classic gain
    assert np.allclose(constrained_gain(Pxy, Pyy, E, K @ E)[0], K, atol=1e-12)
    assert np.array_equal(constrained_gain(Pxy, Pyy, np.zeros((6, 0)), np.zeros((6, 0)))[0], K)
    assert np.array_equal(constrained_gain(Pxy, Pyy, None, None)[0], K)


# The classic KF as the constrained-gain filter with a vacuous constraint (F_k = K_k E_k): see
# tests/test_lkfui_compiled.py::test_compiled_lkf_equals_lkfui_when_constraint_vacuous (the filters' gain
# is compiled; the vacuous filter there is the former numpy LKFUI).


# ------------------------------------------------------------------------------ bias, tracking
D_CONST = np.array([3.0, -3.0, 3.0])


def _bias_per_newton(err, ts):
    return err[ts > 10.0].mean(axis=0) / D_CONST


def test_bias_under_constant_force_noise_free():
    """Mean error = noise-free error (linear filter): LKFUI 0 (either Q), KF ~5 cm/N, tau_s-G ~3.5 cm/N
    with the thesis's Q and ~18.5 cm/N with the white-force Q."""
    ests = {"lkfui": Lkfui(PRM), "lkfui_thesis": Lkfui(PRM_THESIS), "lkf": ClassicKf(PRM),
            "tau": Lkfui(PRM_THESIS.with_overrides({"g_matrix": "tau_s"})),
            "tau_white": Lkfui(PRM.with_overrides({"g_matrix": "tau_s"}))}
    ts, truth, est, dh = simulate(ests, duration=20.0, disturbance=lambda t: D_CONST,
                                  gps_noise=False, force_noise=False)
    b = {k: _bias_per_newton(est[k] - truth, ts) for k in ests}
    for k in ("lkfui", "lkfui_thesis"):
        assert np.abs(est[k] - truth)[ts > 5.0].max() < 1e-9
        assert np.allclose(dh[k][-1][1], D_CONST, atol=1e-9)
    assert np.allclose(b["lkf"], -0.0507, atol=0.002)              # 5.07 cm of lag per newton
    assert np.allclose(b["tau"], -0.0350, atol=0.002)              # literal G of (5.7)
    assert np.allclose(b["tau_white"], -0.1855, atol=0.005)        # worse with a small Q
    assert np.allclose(dh["tau"][-1][1] / D_CONST, 10.0, rtol=0.01)  # 10x too large
    assert np.all(dh["lkf"][-1][1] == 0.0)


def test_bias_under_constant_force_with_noise():
    """With noise. Thesis Q: the 2 x 30 s mean error is within its noise (~0.005 m/N). White-force Q:
    its error is slower (integrated GPS velocity noise), so a 30 s mean has ~0.013 m/N of noise;
    instead the same noise is flown with and without the force: the errors agree to 1e-9 m."""
    bias = {"lkfui_thesis": [], "lkf": []}
    for seed in range(2):
        ests = {"lkfui_thesis": Lkfui(PRM_THESIS), "lkf": ClassicKf(PRM), "lkfui": Lkfui(PRM)}
        ts, truth, est, _ = simulate(ests, seed=seed, duration=40.0, disturbance=lambda t: D_CONST)
        for k in bias:
            bias[k].append(_bias_per_newton(est[k] - truth, ts))
        if seed == 0:
            _, truth0, est0, _ = simulate({"lkfui": Lkfui(PRM)}, seed=seed, duration=40.0,
                                          disturbance=lambda t: np.zeros(3))
            assert np.abs((est["lkfui"] - truth) - (est0["lkfui"] - truth0))[ts > 5.0].max() < 1e-9
    b_ui, b_kf = np.mean(bias["lkfui_thesis"], axis=0), np.mean(bias["lkf"], axis=0)
    assert np.all(np.abs(b_ui) < 0.015)                  # noise of a 2 x 30 s mean: ~0.005 m/N
    assert np.all((b_kf < -0.035) & (b_kf > -0.065))     # ~5 cm/N


def test_disturbance_estimate_follows_steps():
    """Tolerance: exactly (1e-9 N) from the second fix after a step without noise; with noise the
    mean of d_hat over the fixes in (t_step + 0.1 s, t_step + 1 s] is within 0.5 N per axis
    (d_hat itself has sigma ~0.75 N per fix, its 9-fix mean ~0.1 N)."""
    steps = [t0 for t0, _ in STEPS[1:]]
    _, _, _, dh = simulate({"u": Lkfui(PRM)}, duration=50.0, gps_noise=False, force_noise=False)
    t = np.array([x[0] for x in dh["u"]])
    dhat = np.array([x[1] for x in dh["u"]])
    for ts in steps:
        sel = (t > ts + 0.15) & (t < ts + 10.0 - 0.05)
        assert np.allclose(dhat[sel], step_profile(ts), atol=1e-9)
    worst = 0.0
    for seed in range(2):
        _, _, _, dh = simulate({"u": Lkfui(PRM)}, seed=seed, duration=50.0)
        t = np.array([x[0] for x in dh["u"]])
        dhat = np.array([x[1] for x in dh["u"]])
        for ts in steps:
            sel = (t > ts + 0.15) & (t <= ts + 1.0 + 1e-9)
            assert sel.sum() == 9
            worst = max(worst, np.abs(dhat[sel].mean(axis=0) - step_profile(ts)).max())
    assert worst < 0.5, worst


# ------------------------------------------------------------------------------ faulty fixes
def _fix(t, p, v, seq=None):
    return GpsFix(seq=int(round(t * 10)) if seq is None else seq, t_validity=t, t_available=t,
                  time_usec=int(t * 1e6), p_enu=tuple(p), v_enu=tuple(v), lat_deg=0.0, lon_deg=0.0,
                  alt_m=0.0, h_acc_m=0.5, v_acc_m=0.5, vel_acc_m_s=0.033, fix_type=4,
                  satellites_visible=12)


HOVER = np.array([0.0, 0.0, PRM.mass_kg * PRM.gravity_m_s2])


def test_gap_predicts_through_and_recovers():
    sens = SENS.with_overrides({"outages": [[10.05, 10.15], [20.0, 23.0]]})
    est = Lkfui(PRM)
    seen = {}

    def probe(k, e, t, p, v):
        st = e.estimate
        err = np.abs(st.position - p).max()
        seen.setdefault("rows", []).append((t, st.status.gps_age_s, st.status.predicting_through_gap, err))
        return st.position

    simulate({"u": est}, seed=1, duration=30.0, sensors=sens, on_step=probe)
    rows = np.array(seen["rows"])
    t, age, gap, err = rows.T

    def at(tq):
        return rows[np.argmin(np.abs(t - tq))]

    assert at(10.0)[2] == 0 and at(10.19)[2] == 1 and at(10.19)[1] == pytest.approx(0.19)
    assert at(10.3)[2] == 0                           # one missing fix: flagged, then recovered
    assert at(22.99)[1] == pytest.approx(3.09, abs=1e-6) and at(22.99)[2] == 1
    assert np.all(gap[(t > 20.2) & (t < 23.09)] == 1) and at(23.15)[2] == 0
    assert np.all(np.isfinite(err)) and err[(t > 20.0) & (t < 23.1)].max() < 1.0
    assert err[(t > 25.0)].max() < 0.5
    assert est.state.fixes_used == 301 - 1 - 31       # fixes at 0.0 .. 30.0 s minus the outages


@pytest.mark.parametrize("latency", [0.05, 0.25])
def test_late_fixes_are_replayed_exactly(latency):
    """A late fix gives the same posterior as if it had arrived on time (replay from history)."""
    on_time, late = Lkfui(PRM), Lkfui(PRM)
    _, _, p0, dh0 = simulate({"a": on_time}, seed=2, duration=10.0)
    _, _, p1, dh1 = simulate({"a": late}, seed=2, duration=10.0,
                             sensors=SENS.with_overrides({"latency_s": latency}))
    n_late = int(math.ceil(latency * 10 - 1e-9))      # fixes still in flight at the end
    assert len(dh1["a"]) == len(dh0["a"]) - n_late
    for a, b in zip(dh0["a"], dh1["a"]):
        assert b[0] == pytest.approx(a[0] + latency)
        assert np.allclose(a[1], b[1], atol=1e-9, rtol=0) and np.allclose(a[3], b[3], atol=1e-9, rtol=0)
    if latency < PRM.gps_period_s:
        # just after each late fix both filters hold the same fixes: same 100 Hz estimate
        sel = np.array([round(i * PRM.tau_s - latency, 9) * 10 % 1 == 0 for i in range(1, 1001)])
        sel[:100] = False
        assert sel.sum() == 90
        assert np.allclose(p0["a"][sel], p1["a"][sel], atol=1e-9, rtol=0)
    st = late.estimate.status
    assert st.last_fix_late_s == pytest.approx(latency) and st.last_fix_rejected_reason is None


def test_repeated_out_of_order_future_and_too_old_fixes_rejected():
    est = Lkfui(load_estimator(overrides={"history_s": 0.2}))
    for i in range(1, 21):
        est.predict(i * 0.01, HOVER)
    f1, f2 = _fix(0.1, [0.1, 0, 0], [0, 0, 0]), _fix(0.2, [0.2, 0, 0], [0, 0, 0])
    assert est.correct(f2)
    before = est.estimate
    assert not est.correct(f2) and est.estimate.status.last_fix_rejected_reason == "repeated"
    assert not est.correct(f1) and est.estimate.status.last_fix_rejected_reason == "out_of_order"
    assert not est.correct(_fix(0.3, [0, 0, 0], [0, 0, 0])) and est.state.last_fix_rejected_reason == "future"
    assert np.array_equal(est.estimate.position, before.position)
    for i in range(21, 61):
        est.predict(i * 0.01, HOVER)
    # validity 0.3 s, now 0.6 s: older than the 0.2 s of history kept
    assert not est.correct(_fix(0.3, [0, 0, 0], [0, 0, 0]))
    assert est.state.last_fix_rejected_reason == "too_old"
    assert est.correct(_fix(0.5, [0, 0, 0], [0, 0, 0])) and est.state.last_fix_rejected_reason is None
    st = est.estimate.status
    assert st.fixes_used == 2 and st.fixes_rejected == 4 and st.last_fix_late_s == pytest.approx(0.1)


def test_nan_fields():
    est = Lkfui(PRM)
    for i in range(1, 11):
        est.predict(i * 0.01, HOVER)
    assert est.correct(_fix(0.1, [np.nan, 0, 0], [0.1, 0, 0]))
    st = est.estimate
    assert st.status.last_fix_partial == "velocity_only" and np.all(np.isfinite(st.x))
    assert np.all(np.isfinite(st.covariance)) and st.covariance[0, 0] > 0.9   # position not observed
    for i in range(11, 21):
        est.predict(i * 0.01, HOVER)
    assert est.correct(_fix(0.2, [0.3, 0, 0], [0, np.inf, 0]))
    assert est.estimate.status.last_fix_partial == "position_only"
    for i in range(21, 31):
        est.predict(i * 0.01, HOVER)
    x_before = est.estimate.x
    assert not est.correct(_fix(0.3, [np.nan] * 3, [np.nan] * 3))
    assert est.state.last_fix_rejected_reason == "nan" and np.array_equal(est.estimate.x, x_before)
    assert not est.correct(dataclasses.replace(_fix(0.3, [0] * 3, [0] * 3), t_validity=float("nan")))
    assert est.state.last_fix_rejected_reason == "nan"
    kf = ClassicKf(PRM)
    kf.predict(0.1, HOVER)
    assert kf.correct(_fix(0.1, [0, np.nan, 0], [0, 0, 0])) and kf.estimate.status.last_fix_partial


def test_predict_time_and_input_checks():
    est = Lkfui(PRM)
    est.predict(0.01, HOVER)
    x = est.estimate.x
    est.predict(0.01, HOVER)                     # same time: no-op
    assert np.array_equal(est.estimate.x, x)
    with pytest.raises(ValueError, match="backwards"):
        est.predict(0.0, HOVER)
    with pytest.raises(ValueError, match="finite"):
        est.predict(0.02, [0, np.nan, 0])
    est.predict(0.02, HOVER + [0.0, 0.0, PRM.mass_kg])    # 1 m/s^2 up for 10 ms
    assert est.estimate.velocity[2] == pytest.approx(0.01, abs=1e-12)


# ------------------------------------------------------------------------------ covariance
@pytest.mark.parametrize("prm, sigma_p, clean_from", [(PRM_THESIS, 0.1242, 540.0), (PRM, 0.0408, 400.0)],
                         ids=["thesis_q", "white_force_q"])
def test_covariance_spd_over_10_minutes(prm, sigma_p, clean_from):
    """Joseph form + symmetrisation: P stays symmetric PD and bounded for 10 min with 5 % of the
    fixes missing and a 2 s outage, and returns exactly to the steady state of a clean run
    (started 60 s before the end; 200 s with the white-force Q, whose P settles in ~90 s to 1e-6).
    P depends only on the fix times, so the filter is predicted at 10 Hz here."""
    rng = np.random.default_rng(7)
    est, clean = Lkfui(prm), Lkfui(prm)
    tau = PRM.tau_s
    for i in range(10, 60001, 10):
        t = i * tau
        est.predict(t, HOVER)
        if i % 10 == 0:
            fx = _fix(t, rng.normal(0, 0.5, 3), rng.normal(0, 0.033, 3))
            if t > 480.0 or (rng.random() > 0.05 and not 300.0 <= t <= 302.0):
                est.correct(fx)
                P = est.state.P_post
                assert np.array_equal(P, P.T)
                assert np.linalg.eigvalsh(P).min() > 1e-4 and np.trace(P) < np.sum(PRM.p0_diag)
            if t > clean_from:
                clean.predict(t, HOVER)
                clean.correct(fx)
    P = est.state.P_post
    assert np.sqrt(P[0, 0]) == pytest.approx(sigma_p, abs=5e-4)      # the thesis's sigma ~ 0.124 m
    assert np.allclose(P, clean.state.P_post, rtol=1e-6, atol=0) and est.state.fixes_used > 5500
    assert np.allclose(P, steady_covariance(prm), rtol=1e-6, atol=0)


def test_printed_covariance_update_loses_symmetry():
    """Why the Joseph form: (5.24) as printed, iterated without symmetrisation, diverges."""
    Q, R = np.diag(PRM.q_diag), np.diag(PRM.r_diag)
    A, G = transition(PRM.gps_period_s), input_matrix(PRM.gps_period_s, PRM.mass_kg)
    P_pr = P_jo = np.diag(PRM.p0_diag)
    asym = []
    for k in range(800):
        for form in ("printed", "joseph"):
            P = A @ (P_pr if form == "printed" else P_jo) @ A.T + Q
            L, _ = constrained_gain(P, P + R, G, G)
            if form == "printed":
                P_pr = P - L @ P.T - P @ L.T + L @ (P + R) @ L.T
            else:
                I = np.eye(6) - L
                P_jo = I @ P @ I.T + L @ R @ L.T
        asym.append(np.abs(P_pr - P_pr.T).max())
    assert asym[200] < 1e-10 and asym[-1] > 1e-2            # grows ~x10 per 4 s, P diverges near 65 s
    assert np.abs(P_jo - P_jo.T).max() < 1e-15 and np.trace(P_jo) == pytest.approx(0.04964, abs=1e-5)


# ------------------------------------------------------------------------------ accuracy
def _quantiles(seeds, duration):
    """95 % and 99.8 % quantiles per seed and axis after 2 s, for both tunings (one flight each seed)."""
    q = {"thesis": ([], []), "white": ([], [])}
    for seed in seeds:
        ts, truth, est, _ = simulate({"thesis": Lkfui(PRM_THESIS), "white": Lkfui(PRM)}, seed=seed,
                                     duration=duration)
        for k, (q95, q998) in q.items():
            e = np.abs(est[k] - truth)[ts > 2.0]
            q95.append(np.quantile(e, 0.95, axis=0))
            q998.append(np.quantile(e, 0.998, axis=0))
    return {k: (np.array(a), np.array(b)) for k, (a, b) in q.items()}


def test_point_mass_error_quantiles():
    """Thesis Q: within the thesis's 0.253 / 0.38 m. White-force Q, measured medians 95 % 0.113 /
    0.079 / 0.101 m, 99.8 % 0.130 / 0.109 / 0.153 m (cold start from p0_diag included): bounds ~15 % above."""
    q = _quantiles(range(4), 40.0)
    for k, (q95, q998) in q.items():
        med95, med998 = np.median(q95, axis=0), np.median(q998, axis=0)
        print(f"\nLKFUI ({k} Q) |x - x_hat| per axis, median of 4 seeds x 38 s: 95 % {med95}, 99.8 % {med998}")
    med95, med998 = (np.median(a, axis=0) for a in q["thesis"])
    assert np.all(med95 <= 0.253) and np.all(med998 <= 0.38)
    assert np.all(med95 > 0.12)                         # not trivially small: the GPS is noisy
    med95, med998 = (np.median(a, axis=0) for a in q["white"])
    assert np.all(med95 <= 0.13) and np.all(med998 <= 0.175)
    assert np.all(med998 < 0.7 * np.median(q["thesis"][1], axis=0))     # measured ratio <= 0.62


@pytest.mark.slow
def test_point_mass_error_quantiles_20_seeds():
    """White-force Q, measured: 95 % median 0.089 / 0.082 / 0.077 m, 99.8 % median 0.116 m per axis,
    99.8 % worst 0.265 / 0.271 / 0.181 m (the cold start): bounds ~15 % above."""
    q = _quantiles(range(20), 120.0)
    for k, (q95, q998) in q.items():
        print(f"\n{k} Q, 20 seeds x 118 s: 95 % median {np.median(q95, axis=0)} worst {q95.max(axis=0)}; "
              f"99.8 % median {np.median(q998, axis=0)} worst {q998.max(axis=0)}")
    q95, q998 = q["thesis"]
    assert np.all(np.median(q95, axis=0) <= 0.253) and np.all(np.median(q998, axis=0) <= 0.38)
    assert np.all(q998.max(axis=0) <= 0.45)
    q95, q998 = q["white"]
    assert np.all(np.median(q95, axis=0) <= 0.105) and np.all(np.median(q998, axis=0) <= 0.135)
    assert np.all(q998.max(axis=0) <= 0.31)


# Measured (benchmarks/bench_estimator_seeds.py, 20 seeds): thesis Q worst p99.8 0.345 m (seed 3, z);
# white-force Q worst 0.136 m (seed 11, z), median over seeds 0.089 / 0.098 / 0.085 m.
GPS_MEASURED = {3: ((0.075, 0.062, 0.108), (0.101, 0.090, 0.075)),
                11: ((0.062, 0.075, 0.136), (0.096, 0.090, 0.075))}


@pytest.mark.parametrize("seed", sorted(GPS_MEASURED))
def test_gps_scenario_error_quantile_and_disturbance(seed):
    """Thesis 5.5 flight (`gps`): p99.8 of |p - p_hat| per axis within ~20 % of the measured values
    (goal 0.25 m; thesis 0.38 m), the 1 s mean of d_hat within 10 % (goal 0.11 N)."""
    from sim.runner import run_scenario

    s = run_scenario("gps", seed=seed).summary()
    p998 = np.array([s["est_err"]["p998"][a] for a in "xyz"])
    d_rms = np.array([s["dist_rms_1s_mean"][a] for a in "xyz"])
    print(f"\ngps seed {seed}: p99.8 {p998} m, 1 s mean d RMS {d_rms} N")
    q_meas, d_meas = (np.array(v) for v in GPS_MEASURED[seed])
    assert s["stable"] and s["estimator"] == "lkfui"
    assert np.all(p998 <= 1.2 * max(q_meas) + 0.005) and np.all(p998 <= 0.25)
    assert np.all(d_rms <= 1.1 * d_meas) and np.all(d_rms <= 0.11)


def test_est_q_parameters_keep_the_q_model_until_set_by_hand():
    """EST_Q_POS / EST_Q_VEL show the LKFUI's Q; the registration's call with the default keeps the
    white-force Q (so the pair flies the offline runner's filter); a new value switches to diag(q)."""
    from sim.runner import build_flight, scenario_plan
    from sim.scenario import load_scenario

    plan = scenario_plan(load_scenario("gps"), "nlls", seed=0, rate_hz=None, gains=None, overrides=None,
                         uncertainty=None, substep=None, estimator=None)
    ap = build_flight(plan).autopilot.ap
    q0 = ap.estimator.params.q_matrix
    ap._set_est("q", 0, q0[0, 0])
    ap._set_est("q", 3, q0[3, 3])
    assert ap.estimator.params.q_model == "white_force" and np.array_equal(ap.estimator.params.q_matrix, q0)
    ap._set_est("q", 0, 1e-3)
    p = ap.estimator.params
    assert p.q_model == "diag" and np.allclose(np.diag(p.q_matrix), [1e-3] * 3 + [q0[3, 3]] * 3, rtol=1e-12)
