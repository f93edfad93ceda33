"""The chapter-3 linear laws flown by the offline runner (thesis 3.4 and 4.4.2).

The default gain files ``params/gains_hinf.yaml`` and ``params/gains_dstable.yaml`` are the
sampled-loop designs at 100 Hz (``tiltrotor design hinf|dstable --discrete``, issue 15); the
continuous thesis designs are the named sets ``params/gains_hinf_thesis.yaml`` and
``params/gains_dstable_thesis.yaml``. The D-stable default is the in-region gain of least H2
cost; it flies ``harsh``, which the max-margin one (``params/gains_dstable_margin.yaml``) does not
(it diverges at the first 2 N step).

Which H-infinity gain flies where (docs/linear_results.md):

- ``params/gains_hinf_thesis.yaml`` (thesis region Re s < -2.4, cone 18 deg, |s| < 80): its
  continuous closed loop is in the region, but under the 100 Hz zero-order hold the
  sampled loop is *linearly unstable* (largest |z| = 1.66; gains up to 4.3e3 N/m). It
  diverges at 100 Hz on every scenario, cleanly reported. At 200 Hz the sampled loop
  is stable (|z| 0.987) and it flies; the thesis comparison (Tables 3.1, 3.2, 4.7,
  4.8) is therefore asserted with the thesis gains at 200 Hz.
- ``params/gains_hinf_a1_c40_r40.yaml`` (documented variant: Re s < -1, cone 40 deg,
  |s| < 40): stable under the 100 Hz ZOH (|z| 0.988), the H-infinity law for the
  100 Hz SITL. The D-stable thesis gains fly at 100 Hz (|z| 0.974).

"Hold the disturbance steps": at every edge of a force step (on and off) the
position error max(|x - x_ref|, |y - y_ref|, |z - z_ref|) peaks below 5 cm within
the 5 s after the edge and is back within 1.5 cm from 3 s to 5 s after it.
"""

import numpy as np
import pytest
from scipy.linalg import expm

import sim.runner as runner
from autopilot.control.linear import LinearController
from autopilot.control.linear_gains import load_gains
from dynamics.config import params_path
from dynamics.equilibrium import hover_equilibrium
from dynamics.linearize import extend_with_integrals, linearize
from sim.runner import run_scenario
from sim.scenario import load_scenario

HINF_100 = str(params_path("gains_hinf_a1_c40_r40.yaml"))      # the H-infinity variant that flies at 100 Hz
DSTABLE_MILD = str(params_path("gains_dstable_a1_c40_r80.yaml"))
DSTABLE_THESIS = str(params_path("gains_dstable_thesis.yaml"))  # continuous thesis-region designs
DSTABLE_MARGIN = str(params_path("gains_dstable_margin.yaml"))   # the max-margin 100 Hz sampled-loop D-stable design
HINF_THESIS = str(params_path("gains_hinf_thesis.yaml"))

HOLD_PEAK = 0.05        # m, peak error within 5 s of a step edge
HOLD_BACK = 0.015       # m, error from 3 s to 5 s after the edge

_cache: dict = {}


def fly(scenario, controller, gains=None, rate_hz=100.0, **kw):
    key = (scenario, controller, gains, rate_hz, tuple(sorted(kw.items())))
    if key not in _cache:
        _cache[key] = run_scenario(scenario, controller, gains=gains, rate_hz=rate_hz, **kw)
    return _cache[key]


def assert_diverged_cleanly(res, duration):
    assert not res.stable
    assert res.status.value in ("diverged", "nonfinite")
    assert "at t =" in res.reason and res.t_end < duration
    s = res.summary()
    assert s["stable"] is False and s["reason"] == res.reason
    assert np.all(np.isfinite(res.log.x))


def step_edges(name):
    sc = load_scenario(name)
    return sorted({s.start for s in sc.disturbances} | {s.end for s in sc.disturbances})


def assert_holds_steps(res, name="disturbed"):
    e = np.abs(res.log.x[:, :3] - res.log.ref_pos).max(axis=1)
    for te in step_edges(name):
        peak = e[(res.log.t >= te) & (res.log.t < te + 5)].max()
        back = e[(res.log.t >= te + 3) & (res.log.t < te + 5)].max()
        assert peak < HOLD_PEAK, f"edge {te}: peak error {peak:.4f} m"
        assert back < HOLD_BACK, f"edge {te}: error {back:.4f} m 3-5 s after"


# ------------------------------------------------------------------ sampled-data stability
def _zoh_max_abs_z(model, K, rate_hz):
    eq = hover_equilibrium(model)
    lin = extend_with_integrals(linearize(model, eq.x, eq.u))
    A, B = lin.A, lin.B_u
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M / rate_hz)
    return float(np.abs(np.linalg.eigvals(E[:n, :n] + E[:n, n:] @ K)).max())


def test_thesis_hinf_is_unstable_under_the_100hz_hold(model):
    """Continuous design in the region, sampled loop unstable at 100 Hz, stable at 200 Hz."""
    hinf = load_gains(HINF_THESIS, model.params, kind="hinf")
    assert np.abs(hinf.K).max() > 4e3
    assert _zoh_max_abs_z(model, hinf.K, 100) > 1.5
    assert _zoh_max_abs_z(model, hinf.K, 200) < 1.0
    for g in (load_gains(DSTABLE_THESIS, model.params, kind="dstable"), load_gains(HINF_100, model.params, kind="hinf")):
        assert _zoh_max_abs_z(model, g.K, 100) < 0.99
    variant = load_gains(HINF_100, model.params, kind="hinf")
    assert variant.region["radius"] == 40.0 and variant.region["alpha"] == 1.0
    assert np.abs(variant.K).max() < 600


# ------------------------------------------------------------------ disturbed (3.4, 4.4.2)
def test_dstable_flies_disturbed_and_holds_the_steps():
    res = fly("disturbed", "dstable", DSTABLE_THESIS)
    assert res.stable and res.t_end == pytest.approx(85.0)
    assert res.scores["saturation_s"] == 0.0
    assert_holds_steps(res)


@pytest.mark.parametrize("gains,rate", [(HINF_THESIS, 200.0), (HINF_100, 100.0)], ids=["thesis@200Hz", "r40@100Hz"])
def test_hinf_flies_disturbed_and_holds_the_steps(gains, rate):
    res = fly("disturbed", "hinf", gains, rate)
    assert res.stable and res.t_end == pytest.approx(85.0)
    assert res.scores["saturation_s"] == 0.0
    assert_holds_steps(res)


def test_thesis_hinf_at_100hz_diverges_cleanly_on_disturbed():
    res = fly("disturbed", "hinf", HINF_THESIS)
    assert_diverged_cleanly(res, 85.0)
    # The sampled loop is unstable (|z| = 1.66), so the time to diverge is set by when rounding first excites
    # the unstable mode: 52.09 s with the compiled plant, 9.85 s with Pinocchio's ABA, 17.13 s with the float64
    # offline loop before the runner used the link's codec. What holds is a clean stop before the end.
    assert 5.0 < res.t_end < 85.0


def test_tables_3_1_3_2_hinf_tracks_better_at_higher_effort():
    """Thesis: H-inf MSE x, y, psi below D-stable, IAVU of every input above (thesis gains, 200 Hz)."""
    d, h = fly("disturbed", "dstable", DSTABLE_THESIS), fly("disturbed", "hinf", HINF_THESIS, 200.0)
    for k in ("x", "y", "psi"):
        assert h.scores["mse"][k] < d.scores["mse"][k]
    for k in ("fR", "fL", "tauR", "tauL"):
        assert h.scores["iavu"][k] > d.scores["iavu"][k]


def test_hinf_variant_at_100hz_against_dstable():
    """The r40 variant beats D-stable on x and psi at higher effort; on y both hold the 1e-5 m^2 level.

    Measured MSE y: H-inf r40 1.176e-5, D-stable 9.41e-6 (ratio 1.25): no ordering on y
    is claimed, each is bounded ~28 % above its measured value and the ratio below 1.6.
    """
    d, h = fly("disturbed", "dstable", DSTABLE_THESIS), fly("disturbed", "hinf", HINF_100)
    assert h.scores["mse"]["x"] < d.scores["mse"]["x"]
    assert h.scores["mse"]["psi"] < d.scores["mse"]["psi"]
    assert h.scores["mse"]["y"] < 1.5e-5 and d.scores["mse"]["y"] < 1.2e-5
    assert h.scores["mse"]["y"] < 1.6 * d.scores["mse"]["y"]
    for k in ("fR", "fL", "tauR", "tauL"):
        assert h.scores["iavu"][k] > d.scores["iavu"][k]


def test_tables_4_7_4_8_hinf_against_nlls():
    """Thesis: H-inf tracks x, y better, NLLS tracks z better, H-inf needs far more input variation."""
    n, h = fly("disturbed", "nlls"), fly("disturbed", "hinf", HINF_THESIS, 200.0)
    assert n.stable
    for k in ("x", "y"):
        assert h.scores["mse"][k] < 0.1 * n.scores["mse"][k]
    assert n.scores["mse"]["z"] < h.scores["mse"]["z"]
    for k in ("fR", "fL", "tauR", "tauL"):
        assert h.scores["iavu"][k] > n.scores["iavu"][k]


# ------------------------------------------------------------------ beyond the linear range (4.4.2)
@pytest.mark.parametrize("controller,gains,rate", [("dstable", DSTABLE_THESIS, 100.0), ("dstable", DSTABLE_MILD, 100.0),
                                                   ("hinf", HINF_THESIS, 100.0), ("hinf", HINF_THESIS, 200.0),
                                                   ("hinf", HINF_100, 100.0)])
def test_linear_laws_diverge_cleanly_on_recover(controller, gains, rate):
    res = fly("recover", controller, gains, rate)
    assert_diverged_cleanly(res, 20.0)
    assert res.t_end < 2.0


def test_nlls_holds_recover_fast_harsh():
    """Measured peak position errors after 5 s: recover 0.07 m, fast 0.26 m, harsh 1.00 m (2 N steps)."""
    for name, dur, bound in (("recover", 20.0, 0.15), ("fast", 65.0, 0.5), ("harsh", 85.0, 1.2)):
        res = fly(name, "nlls")
        assert res.stable and res.t_end == pytest.approx(dur), name
        err = np.abs(res.log.x[:, :3] - res.log.ref_pos)[res.log.t > 5.0].max()
        assert err < bound, (name, err)


def test_fast_and_harsh_with_the_linear_laws_at_100hz():
    """Measured (differs from the thesis, see docs/linear_results.md): the D-stable thesis gains
    and the H-inf r40 variant fly both; the thesis H-inf gains diverge at 100 Hz (the ZOH, not
    the scenario); the milder D-stable variant flies `fast` but diverges at the first 2 N step
    of `harsh`, as the thesis's linear law did."""
    for name, dur in (("fast", 65.0), ("harsh", 85.0)):
        for ctl, g in (("dstable", DSTABLE_THESIS), ("hinf", HINF_100)):
            res = fly(name, ctl, g)
            assert res.stable and res.t_end == pytest.approx(dur), (name, ctl, g)
        assert_diverged_cleanly(fly(name, "hinf", HINF_THESIS), dur)
    assert fly("fast", "dstable", DSTABLE_MILD).stable
    mild = fly("harsh", "dstable", DSTABLE_MILD)
    assert_diverged_cleanly(mild, 85.0)
    assert 10.0 < mild.t_end < 20.0          # first step (2 N on x) at t = 10 s


@pytest.mark.slow
def test_thesis_hinf_at_200hz_flies_fast_and_harsh():
    for name in ("fast", "harsh"):
        assert fly(name, "hinf", HINF_THESIS, 200.0).stable


@pytest.mark.slow
@pytest.mark.parametrize("controller,gains,rate", [("dstable", DSTABLE_THESIS, 100.0), ("hinf", HINF_THESIS, 200.0),
                                                   ("hinf", HINF_100, 100.0), ("nlls", None, 100.0)])
def test_disturbed_with_30_percent_uncertainty(controller, gains, rate):
    res = fly("disturbed", controller, gains, rate, uncertainty=0.3, seed=0)
    assert res.stable


# ------------------------------------------------------------------ input peaks from an offset
def _offset_run(kind, gains, rate, **initial):
    import dataclasses
    sc = dataclasses.replace(load_scenario("hover"), name="hover-offset", initial=initial, duration=10.0)
    res = run_scenario(sc, kind, gains=gains, rate_hz=rate)
    assert isinstance(res.law.controller, LinearController)
    return res, res.law.controller


@pytest.mark.parametrize("kind,gains", [("dstable", DSTABLE_THESIS), ("hinf", HINF_100)], ids=["dstable", "hinf-r40"])
def test_input_peaks_from_5_and_20_cm(kind, gains):
    """Measured at 100 Hz: from 5 cm in y both converge, though the thrust command already dips
    below zero (D-stable -13.7 N, r40 -11.7 N, saturated for 0.02 s); from 20 cm in y both
    command hundreds of newtons (D-stable -301 N .. +351 N) and diverge. 20 cm in z: D-stable
    asks -27 N and converges."""
    res, c = _offset_run(kind, gains, 100.0, y=0.05)
    assert res.stable and c.raw_min[:2].min() < 0
    assert np.abs(res.log.x[-1, :3] - res.log.ref_pos[-1]).max() < 1e-2
    res, c = _offset_run(kind, gains, 100.0, y=0.20)
    assert_diverged_cleanly(res, 10.0)
    assert max(-c.raw_min[:2].min(), c.raw_max[:2].max()) > 100
    if kind == "dstable":
        res, c = _offset_run(kind, gains, 100.0, z=0.20)
        assert res.stable and c.raw_min[:2].min() < -20


def test_thesis_hinf_diverges_from_a_5_cm_offset_even_at_200hz():
    res, c = _offset_run("hinf", HINF_THESIS, 200.0, x=0.05)
    assert_diverged_cleanly(res, 10.0)
    assert np.abs(c.raw_max[:2]).max() > 1e3 or np.abs(c.raw_min[:2]).max() > 1e3


# ------------------------------------------------------------------ sampled-loop designs (issue 15)
def test_the_100hz_sampled_loop_designs_are_in_the_z_region(model):
    from autopilot.control.lmi import discretize
    eq = hover_equilibrium(model)
    dm = discretize(extend_with_integrals(linearize(model, eq.x, eq.u)), 100.0)   # accumulators, as flown
    for kind, path in (("dstable", None), ("dstable", DSTABLE_MARGIN), ("hinf", None)):
        g = load_gains(path, model.params, kind=kind)
        assert g.discrete and g.rate_hz == 100.0
        z = np.abs(np.linalg.eigvals(dm.A + dm.B_u @ g.K)).max()
        assert z < 0.9763    # inside |z| < e^(-2.4 T); measured 0.9747 (dstable), 0.9746 (margin), 0.9756 (hinf)


def test_sampled_loop_designs_fly_disturbed_and_fast_at_100hz():
    """Measured (100 Hz, truth), the default files: D-stable disturbed MSE x 6.33e-6, y 2.98e-6, psi 3.76e-5;
    fast x 1.84e-5; H-inf (||H||inf 63.98) disturbed x 1.95e-5, y 3.20e-6, psi 5.49e-6; fast x 4.48e-5. Bounds
    ~30 % above."""
    bounds = {("dstable", "disturbed"): {"x": 8.2e-6, "y": 3.9e-6, "psi": 4.9e-5},
              ("dstable", "fast"): {"x": 2.4e-5},
              ("hinf", "disturbed"): {"x": 2.5e-5, "y": 4.2e-6, "psi": 7.2e-6},
              ("hinf", "fast"): {"x": 5.8e-5}}
    for (ctl, name), b in bounds.items():
        res = fly(name, ctl)
        assert res.stable and res.t_end == pytest.approx(85.0 if name == "disturbed" else 65.0), (ctl, name)
        assert res.scores["saturation_s"] == 0.0
        for k, v in b.items():
            assert res.scores["mse"][k] < v, (ctl, name, k, res.scores["mse"][k])
    assert_holds_steps(fly("disturbed", "hinf"))


def test_sampled_loop_designs_on_harsh_at_100hz():
    """Both default files fly the 2 N steps of `harsh` (measured MSE x: H-inf 2.19e-4; D-stable 5.59e-5, psi
    4.79e-4; bounds ~30 % above). The max-margin D-stable gain, whose only objective is the region, diverges at the
    first step (t = 10.53 s): in the linear ZOH response to that step its yaw peaks at 2.09 rad, the H2 selection's
    at 0.11 rad."""
    h = fly("harsh", "hinf")
    assert h.stable and h.t_end == pytest.approx(85.0)
    assert h.scores["mse"]["x"] < 2.8e-4
    d = fly("harsh", "dstable")
    assert d.stable and d.t_end == pytest.approx(85.0)
    assert d.scores["mse"]["x"] < 7.3e-5 and d.scores["mse"]["psi"] < 6.3e-4
    m = fly("harsh", "dstable", DSTABLE_MARGIN)
    assert_diverged_cleanly(m, 85.0)
    assert 10.0 < m.t_end < 12.0


@pytest.mark.parametrize("file,bounds", [
    ("gains_hinf_matched.yaml", {"disturbed": {"x": 1.9e-5, "y": 5.2e-6, "psi": 5.7e-6}, "fast": {"x": 4.5e-5},
                                 "harsh": {"x": 2.0e-4}}),
    ("gains_hinf_margin.yaml", {"disturbed": {"x": 2.2e-6, "y": 1.7e-6, "psi": 3.0e-5}, "fast": {"x": 8.0e-6},
                                "harsh": {"x": 1.4e-5}})], ids=["matched", "margin"])
def test_the_other_sampled_loop_hinf_files_fly_disturbed_fast_and_harsh(file, bounds):
    """``params/gains_hinf_matched.yaml`` (the default route with the 18 deg z-cone, ||H||inf 57.75) and
    ``gains_hinf_margin.yaml`` (the common-certificate design, 214.4): measured MSE x / y / psi on disturbed
    1.43e-5 / 3.97e-6 / 4.36e-6 and 1.70e-6 / 1.27e-6 / 2.30e-5, fast x 3.43e-5 and 6.15e-6, harsh x 1.56e-4 and
    1.03e-5, no saturation (bounds ~30 % above). The 214.4 gain tracks x 5.6-21x better than the default (63.98),
    psi 4x worse on disturbed: a lower norm with the thesis weights is not better x tracking."""
    gains = str(params_path(file))
    for name, b in bounds.items():
        res = fly(name, "hinf", gains)
        assert res.stable and res.scores["saturation_s"] == 0.0, name
        for k, v in b.items():
            assert res.scores["mse"][k] < v, (name, k, res.scores["mse"][k])
        if file == "gains_hinf_margin.yaml":
            assert 4 * res.scores["mse"]["x"] < fly(name, "hinf").scores["mse"]["x"], name


def test_sampled_loop_gain_flown_at_another_rate_warns(model):
    from autopilot.control.cascade import RefPoint
    eq = hover_equilibrium(model)
    c = LinearController(model, "hinf")
    with pytest.warns(RuntimeWarning, match="designed for 100 Hz flown at 200 Hz"):
        c.step(eq.x.copy(), RefPoint(pos=eq.q[:3].copy(), psi=0.0), 1 / 200)
    c = LinearController(model, "hinf")
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        c.step(eq.x.copy(), RefPoint(pos=eq.q[:3].copy(), psi=0.0), 1 / 100)


# ------------------------------------------------------------------ the law at any reference yaw
def test_the_linear_law_at_a_yawed_reference_is_the_design_rotated(model):
    """The model does not change under a rotation about the vertical, so the law about a reference at yaw psi_ref
    is the psi = 0 law of the rotated scene: rotating the state, the reference, the world integrals and the
    reference's velocity and acceleration by the same angle gives the same command (to rounding)."""
    from autopilot.control.cascade import RefPoint

    rng = np.random.default_rng(3)

    def rot(v, a):
        c, s = np.cos(a), np.sin(a)
        return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])

    for gains in (DSTABLE_MILD, HINF_100):
        kind = "dstable" if "dstable" in gains else "hinf"
        x = hover_equilibrium(model).x.copy()
        x[:3] += rng.normal(0, 0.2, 3)
        x[3:5] += rng.normal(0, 0.02, 2)
        x[5] = 0.1
        x[10:13] = rng.normal(0, 0.3, 3)
        integ = rng.normal(0, 0.05, 4)
        ref = RefPoint(pos=np.array([0.3, -0.2, 1.0]), vel=np.array([0.4, 0.1, 0.0]), acc=np.array([0.2, -0.3, 0.0]),
                       psi=0.0, psi_dot=0.05, psi_ddot=0.0)
        base = LinearController(model, kind, gains)
        base.integ = integ.copy()
        u0 = base.step(x, ref, 0.01)
        for a in (0.7, np.pi / 2, -2.5):
            xr = x.copy()
            xr[0:3], xr[10:13], xr[5] = rot(x[0:3], a), rot(x[10:13], a), x[5] + a
            refr = RefPoint(pos=rot(ref.pos, a), vel=rot(ref.vel, a), acc=rot(ref.acc, a), psi=a, psi_dot=0.05,
                            psi_ddot=0.0)
            c = LinearController(model, kind, gains)
            c.integ = np.concatenate([rot(integ[:3], a), integ[3:]])
            np.testing.assert_allclose(c.step(xr, refr, 0.01), u0, rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(c.integ[:3], rot(base.integ[:3], a), atol=1e-12)   # world-frame integrals


@pytest.mark.parametrize("mode", ["DSTABLE", "HINF"])
def test_the_linear_modes_fly_the_square_mission_on_the_lkfui(mode):
    """The square mission turns the yaw by 90 deg at each corner. With the law taken about the reference's yaw the
    linear modes the autopilot flies (params/autopilot.yaml) follow it on the LKFUI; about psi = 0 both diverged
    within 9 s (the x error commanded a pitch that moved the vehicle along y). Measured over 30 s, airborne start (the
    noise-aware designs) MSE x, y: DSTABLE 0.0237, 0.0176 m^2 (the previous variant: 0.057, 0.051), HINF 0.0133,
    0.0078 m^2 (the previous variant: 0.017, 0.010, its thrust on a limit half the time), both with the thrust off
    its limits in every period; bounds 1.5x."""
    res = runner.run_mission("missions/square.plan", mode.lower(), duration=30.0, overrides=["sitl.spawn=air"])
    assert res.stable, res.reason
    s = res.summary()
    bound = {"DSTABLE": (0.036, 0.027), "HINF": (0.020, 0.0117)}[mode]
    assert s["mse"]["x"] < bound[0] and s["mse"]["y"] < bound[1], s["mse"]
    assert s["thrust_inside_limits"] >= 0.999
    yaw = res.log.ref_psi
    assert np.ptp(yaw) > np.pi / 2                      # the reference did turn


def test_a_mission_flies_the_gain_file_and_rate_it_is_given():
    """``sim MISSION --gains FILE --rate HZ`` flies that gain file at that rate (both were silently ignored): the
    flight equals the one with the keys set through ``--set``, and differs from the default variant's at 100 Hz.
    (The thesis D-stable gain diverges at 50 Hz, so the rate given is 200 Hz.)"""
    thesis = str(params_path("gains_dstable_thesis.yaml"))
    kw = dict(duration=3.0, overrides=["sitl.spawn=air"], estimator="truth")
    given = runner.run_mission("missions/square.plan", "dstable", gains=thesis, rate_hz=200.0, **kw)
    kw["overrides"] = kw["overrides"] + [f"autopilot.dstable_gains={thesis}", "autopilot.rate_hz=200"]
    by_set = runner.run_mission("missions/square.plan", "dstable", **kw)
    default = runner.run_mission("missions/square.plan", "dstable", duration=3.0, overrides=["sitl.spawn=air"],
                                 estimator="truth")
    assert given.stable and given.rate_hz == 200.0 and len(given.log.t) == len(by_set.log.t) == 601
    np.testing.assert_array_equal(given.log.u, by_set.log.u)
    assert np.abs(given.log.u[:600:2] - default.log.u[:300]).max() > 1e-3
    assert runner.mission_gain_key("hinf") == "autopilot.hinf_gains"
    assert runner.mission_gain_key("NLLS") == "autopilot.gains"


@pytest.mark.parametrize("mode", ["dstable", "hinf"])
def test_the_noise_aware_gains_hold_a_minute_on_the_lkfui_inside_the_thrust_limits(mode):
    """Issue 15's goal for the gains the linear modes fly (params/autopilot.yaml), 60 s hover on the LKFUI: thrust
    off its limits in >= 99.9 % of the periods (measured 100 % for both), MSE x, y, z (bounds 1.5x):
    DSTABLE 4.80e-3, 8.8e-4, 9.3e-4 m^2, HINF 4.77e-3, 9.5e-4, 9.4e-4 (the previous variants' 5.33e-3, 8.63e-4,
    9.15e-4 with 99.98 %, and 4.59e-3, 1.44e-3, 3.35e-3 with 54 %)."""
    from dataclasses import replace

    from configuration import data_path, load_config
    from sim.scenario import load_scenario

    flown = str(data_path(getattr(load_config({}, command="sim").autopilot, f"{mode}_gains")))
    assert flown.endswith({"dstable": "gains_dstable_a1p5_c40_r60_lkfui.yaml",
                           "hinf": "gains_hinf_a1_c40_r20_lkfui.yaml"}[mode])
    res = runner.run_scenario(replace(load_scenario("hover"), duration=60.0), mode, gains=flown, estimator="lkfui")
    assert res.stable, res.reason
    s = res.summary()
    assert s["thrust_inside_limits"] >= 0.999, s["thrust_inside_limits"]
    assert s["mse"]["x"] < 7.5e-3 and s["mse"]["y"] < 1.45e-3 and s["mse"]["z"] < 1.5e-3, s["mse"]
