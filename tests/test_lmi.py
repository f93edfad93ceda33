"""LMI designs of chapter 3: D-stable (3.19)-(3.21), H-infinity (3.31), stored gains."""

import importlib.util
import json
import math

import numpy as np
import pytest
import scipy.linalg as sla

from autopilot.control import lmi
from autopilot.control.linear_gains import gains_path, load_gains, save_gains
from dynamics.config import ParamError, params_path
from dynamics.linearize import extend_with_integrals, linearize


@pytest.fixture(scope="module")
def lin24(model, hover):
    return extend_with_integrals(linearize(model, hover.x, hover.u))


@pytest.fixture(scope="module")
def dstable(lin24):
    return lmi.design_dstable(lin24, lmi.THESIS_REGION)


def _random_stable(rng, n, m, p):
    A = rng.normal(size=(n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + rng.uniform(0.02, 1.0)) * np.eye(n)
    return A, rng.normal(size=(n, m)), rng.normal(size=(p, n)), 0.3 * rng.normal(size=(p, m))


# ----------------------------------------------------------------------------- H-infinity norm
def test_hinf_norm_matches_frequency_sweep(rng):
    for _ in range(8):
        n, m, p = rng.integers(2, 9), rng.integers(1, 4), rng.integers(1, 4)
        A, B, C, D = _random_stable(rng, n, m, p)
        h = lmi.hinf_norm(A, B, C, D)
        w = np.concatenate([[0.0], np.logspace(-3, 3, 20000)])
        sweep = lmi.sigma_max_sweep(A, B, C, D, w).max()
        # the sweep is a lower bound; the Hamiltonian result is exact to ~1e-6
        assert sweep <= h * (1 + 1e-6)
        assert h == pytest.approx(sweep, rel=1e-4)


def test_hinf_norm_first_order_and_unstable():
    # G(s) = 3 / (s + 2): ||G|| = 1.5 at w = 0
    assert lmi.hinf_norm(np.array([[-2.0]]), np.array([[1.0]]), np.array([[3.0]]), np.zeros((1, 1))) \
        == pytest.approx(1.5, rel=1e-6)
    # lightly damped resonance: peak 1 / (2 zeta sqrt(1 - zeta^2)) for G = wn^2 / (s^2 + 2 zeta wn s + wn^2)
    z, wn = 0.01, 5.0
    A = np.array([[0.0, 1.0], [-wn ** 2, -2 * z * wn]])
    h = lmi.hinf_norm(A, np.array([[0.0], [wn ** 2]]), np.array([[1.0, 0.0]]), np.zeros((1, 1)))
    assert h == pytest.approx(1 / (2 * z * math.sqrt(1 - z * z)), rel=1e-6)
    assert lmi.hinf_norm(np.array([[0.5]]), np.eye(1), np.eye(1), np.zeros((1, 1))) == math.inf


# ----------------------------------------------------------------------------- regions
def test_in_region_three_constraints():
    reg = lmi.THESIS_REGION
    assert lmi.in_region(np.array([-3.0, -10 + 1j, -10 - 1j, -79.0]), reg)
    assert not lmi.in_region(np.array([-2.0]), reg)                    # Re(s) >= -alpha
    assert not lmi.in_region(np.array([-10 + 4j]), reg)                # outside the cone tan(18 deg) = 0.325
    assert not lmi.in_region(np.array([-81.0]), reg)                   # outside the disk
    assert lmi.Region.parse("1,40,80") == lmi.Region(1.0, math.radians(40), 80.0)


def test_thesis_weights_shapes():
    w = lmi.thesis_weights()
    assert w.Cz.shape == (24, 24) and w.Dwz.shape == (24, 10) and w.Duz.shape == (24, 4)
    assert np.allclose(w.Duz[20:], 0.0)


# ----------------------------------------------------------------------------- D-stable design
def test_dstable_design_in_region(dstable, lin24):
    d = dstable
    assert d.status == "optimal"
    assert d.K.shape == (4, 24)
    poles = np.linalg.eigvals(lin24.A + lin24.B_u @ d.K)     # recomputed, not the stored ones
    assert d.in_region and lmi.in_region(poles, lmi.THESIS_REGION)
    assert np.all(poles.real < -2.4)
    assert np.all(np.abs(poles.imag) < math.tan(math.pi / 10) * np.abs(poles.real))
    assert np.all(np.abs(poles) < 80.0)


def test_gains_roundtrip_and_fingerprint(dstable, params, hover, tmp_path):
    path = save_gains(tmp_path / "g.yaml", dstable, params, hover)
    g = load_gains(path, params)
    assert np.array_equal(g.K, dstable.K)
    assert g.fingerprint == params.fingerprint() and g.kind == "dstable"
    other = params.with_overrides({"m4": 0.06})
    with pytest.raises(ParamError, match="fingerprint"):
        load_gains(path, other)
    load_gains(path, None)          # inspection without a vehicle is allowed


def test_bad_gain_file(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("kind: dstable\nK: [[1, 2]]\nvehicle_fingerprint: abc\nregion: {}\n")
    with pytest.raises(ParamError, match="4 x 24"):
        load_gains(p)


# ----------------------------------------------------------------------------- shipped gains
@pytest.mark.parametrize("kind", ["dstable", "hinf"])
def test_shipped_gains(kind, params, lin24):
    """The continuous thesis designs, kept as the named sets ``gains_<kind>_thesis.yaml``."""
    from dynamics.config import params_path
    g = load_gains(params_path(f"gains_{kind}_thesis.yaml"), params)
    assert not g.discrete
    region = lmi.Region.from_dict(g.region)
    assert region == lmi.THESIS_REGION
    poles = np.linalg.eigvals(lin24.A + lin24.B_u @ g.K)
    assert lmi.in_region(poles, region)
    # an 'optimal_inaccurate' final stage is recorded, never hidden; the gain is verified here
    assert g.status == "optimal" if kind == "dstable" else g.status in ("optimal", "optimal_inaccurate")
    if kind == "hinf":
        w = lmi.HinfWeights.from_dict(g.weights)
        h = lmi.hinf_norm(*lmi.closed_loop(lin24.A, lin24.B_u, lin24.B_d, w.Cz, w.Duz, w.Dwz, g.K))
        assert h == pytest.approx(g.hinf, rel=1e-4)
        assert h <= g.gamma_tilde * (1 + 1e-6)       # the LMI bounds ||H|| by gamma~ itself


# ----------------------------------------------------------------------------- control law
def test_feedforward_and_control(model, hover, params):
    uR = lmi.linear_feedforward(model, hover.q)
    assert np.allclose(uR, hover.u, atol=1e-9)
    K = np.zeros((4, 24))
    K[0, 0] = -1e6
    x = np.concatenate([hover.x, np.zeros(4)])
    x[0] += 1.0
    u = lmi.linear_control(K, x, np.concatenate([hover.x, np.zeros(4)]), uR, params)
    assert u[0] == params.thrust_min and np.allclose(u[1:], uR[1:])
    # yaw error is wrapped
    x = np.concatenate([hover.x, np.zeros(4)])
    x[5] = 2 * math.pi
    K = np.zeros((4, 24))
    K[0, 5] = 1.0
    assert lmi.linear_control(K, x, np.concatenate([hover.x, np.zeros(4)]), uR)[0] == pytest.approx(uR[0])


def test_design_cmd_bad_region(capsys):
    from tiltrotor import design_cmd
    assert design_cmd.main(["dstable", "--region", "1,2", "--no-write"]) == 2
    assert "region" in capsys.readouterr().err


# ----------------------------------------------------------------------------- long
@pytest.mark.slow
def test_hinf_design(lin24):
    d = lmi.design_hinf(lin24, lmi.THESIS_REGION, lmi.thesis_weights())
    assert d.in_region
    assert d.hinf <= d.gamma_tilde * (1 + 1e-6)


@pytest.mark.slow
def test_design_cmd_json(tmp_path, capsys):
    from tiltrotor import design_cmd
    out = tmp_path / "g.yaml"
    assert design_cmd.main(["dstable", "--json", "--out", str(out)]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["in_region"] is True and d["hinf"] is None and len(d["K"]) == 4 and len(d["K"][0]) == 24
    assert set(d) >= {"K", "poles", "in_region", "hinf", "solve_s"}
    assert out.exists()


# ----------------------------------------------------------------------------- sampled loop (issue 15)
RATE = 100.0


@pytest.fixture(scope="module")
def dm(lin24):
    return lmi.discretize(lin24, RATE)


def _random_schur(rng, n, m, p):
    A = rng.normal(size=(n, n))
    A *= rng.uniform(0.3, 0.995) / np.max(np.abs(np.linalg.eigvals(A)))
    return A, rng.normal(size=(n, m)), rng.normal(size=(p, n)), 0.3 * rng.normal(size=(p, m))


def _cayley_norm(A, B, C, D):
    """Third, independent check: the bilinear map z = (1 + s)/(1 - s) keeps ||.||_inf."""
    n = A.shape[0]
    Ai = np.linalg.inv(A + np.eye(n))
    return lmi.hinf_norm((A - np.eye(n)) @ Ai, math.sqrt(2) * Ai @ B, math.sqrt(2) * C @ Ai, D - C @ Ai @ B)


def test_discrete_norms_agree(rng):
    for _ in range(8):
        n, m, p = rng.integers(2, 9), rng.integers(1, 4), rng.integers(1, 4)
        A, B, C, D = _random_schur(rng, n, m, p)
        h = lmi.dhinf_norm(A, B, C, D)
        sw, th = lmi.dhinf_sweep(A, B, C, D)
        assert 0 <= th <= math.pi
        assert sw <= h * (1 + 1e-6) and h == pytest.approx(sw, rel=1e-6)
        assert h == pytest.approx(_cayley_norm(A, B, C, D), rel=1e-5)
    # z / (z - 0.5): peak 2 at theta = 0; unstable -> inf
    assert lmi.dhinf_norm(np.array([[0.5]]), np.eye(1), np.array([[0.5]]), np.eye(1)) == pytest.approx(2.0, rel=1e-6)
    assert lmi.dhinf_norm(np.array([[1.01]]), np.eye(1), np.eye(1)) == math.inf


def test_discretize_is_the_zoh_with_accumulators(lin24, dm):
    from scipy.linalg import expm
    T = 1 / RATE
    assert np.allclose(dm.A[:20, :20], expm(lin24.A[:20, :20] * T), rtol=1e-10, atol=1e-12)
    # i_{k+1} = i_k + T [x, y, z, psi]_k, exactly what LinearController.step does
    assert np.array_equal(dm.A[20:, 20:], np.eye(4))
    assert np.allclose(dm.A[20:, :20], T * lin24.A[20:, :20])
    assert np.all(dm.B_u[20:] == 0) and np.all(dm.B_d[20:] == 0)
    assert np.allclose(dm.F, (dm.A - np.eye(24)) / T) and np.allclose(dm.G_u, dm.B_u / T)


def test_zregion_approximation_of_the_thesis_region():
    """D1 is exact, D2 matched on the real axis, D3 a cone at z = 1: 'inner' keeps ln(z)/T in
    the thesis region, 'matched' (the thesis's 18 deg) does not, far from z = 1."""
    inner = lmi.ZRegion.from_s_region(lmi.THESIS_REGION, RATE, "inner")
    matched = lmi.ZRegion.from_s_region(lmi.THESIS_REGION, RATE, "matched")
    T = 1 / RATE
    assert inner.r_decay == pytest.approx(math.exp(-2.4 * T)) and inner.rho == pytest.approx(1 - math.exp(-0.8))
    assert math.degrees(inner.cone) == pytest.approx(11.92, abs=0.01)      # measured 11.924 deg
    assert math.degrees(matched.cone) == pytest.approx(18.0)

    def sample(zr):
        pts = lmi._zregion_samples(zr.r_decay, zr.rho, zr.cone)
        return lmi.z_to_s(pts * (1 - 1e-9), RATE)
    assert lmi.region_margins(sample(inner), lmi.THESIS_REGION).min() > -1e-6
    worst = lmi.region_margins(sample(matched), lmi.THESIS_REGION).min(axis=1).min()
    assert worst < -1.0          # the matched cone leaves the thesis cone by more than 1 rad/s
    # a pole of the sampled loop and its image
    s = complex(-10.0, 2.0)
    assert inner.contains(np.exp(np.array([s]) * T)) and lmi.in_region(np.array([s]), lmi.THESIS_REGION)


_SOLVERS = ["CLARABEL"] + (["SDPA"] if importlib.util.find_spec("sdpap") else [])


@pytest.mark.parametrize("solver", _SOLVERS)
def test_rescaled_brl_is_the_discrete_norm(rng, solver):
    """(dhinf_lmi) is an exact form of the discrete bounded-real lemma: its optimum is the norm (both solvers)."""
    T = 0.01
    for _ in range(2):
        n, m, p = 4, 2, 3
        Fc = rng.normal(size=(n, n))
        Fc -= (np.max(np.linalg.eigvals(Fc).real) + 0.5) * np.eye(n)
        A = np.eye(n) + T * Fc + 0.5 * T * T * Fc @ Fc
        Bw, C, D = T * rng.normal(size=(n, m)), rng.normal(size=(p, n)), 0.3 * rng.normal(size=(p, m))
        prog = lmi._DualSDP()
        prog.sym("Q", n)
        prog.scalar("mu")
        F = (A - np.eye(n)) / T
        res = prog.solve(lambda v: [lmi.dhinf_lmi(F, np.zeros((n, 1)), Bw / T, C, np.zeros((p, 1)), D, v["Q"],
                                                  np.zeros((1, n)), v["mu"], T)], lambda v: v["mu"], solver)
        assert res["status"] == "optimal"
        assert math.sqrt(res["values"]["mu"]) == pytest.approx(lmi.dhinf_norm(A, Bw, C, D), rel=1e-5)


@pytest.mark.skipif("SDPA" not in _SOLVERS, reason="the [sdpa] extra is not installed")
def test_sdpa_lmi_form_against_a_closed_form(capfd):
    """``_solve_sdpa``: min t s.t. [[x, 1], [1, 2]] - t I <= 0 and x >= 0.5 (an LP block) has the closed form x = 0.5,
    t = lambda_max = 1.25 + sqrt(0.75^2 + 1) = 2.5; an infeasible LMI (x <= -1 and x >= 1) returns no values, and
    what SDPA prints about it goes to stderr."""
    prog = lmi._DualSDP()
    prog.scalar("x")
    prog.scalar("t")

    def lmis(v):
        return [np.array([[v["x"], 1.0], [1.0, 2.0]]) - v["t"] * np.eye(2), np.array([[0.5 - v["x"]]])]
    res = prog.solve(lmis, lambda v: v["t"], "SDPA")
    lam = 1.25 + math.sqrt(0.75 ** 2 + 1.0)                  # largest eigenvalue of [[0.5, 1], [1, 2]]
    assert res["status"] == "optimal"
    assert res["values"]["x"] == pytest.approx(0.5, abs=1e-5) and res["values"]["t"] == pytest.approx(lam, rel=1e-6)
    bad = prog.solve(lambda v: [np.array([[v["x"] + 1.0]]), np.array([[1.0 - v["x"]]])], lambda v: v["t"], "SDPA")
    assert bad["status"] in ("infeasible", "unbounded") and bad["values"] is None
    out, err = capfd.readouterr()
    assert out == "" and "pdINF" in err          # SDPA's own diagnostics go to stderr, never into --json's stdout


def test_sdpa_missing_is_a_clear_error(monkeypatch):
    """Without sdpa-python the SDPA route stops with what to install, not an ImportError deep inside."""
    import builtins
    real = builtins.__import__

    def no_sdpap(name, *a, **k):
        if name.startswith("sdpap"):
            raise ImportError(name)
        return real(name, *a, **k)
    monkeypatch.setattr(builtins, "__import__", no_sdpap)
    prog = lmi._DualSDP()
    prog.scalar("x")
    with pytest.raises(lmi.LMIError, match=r"sdpa-python.*\[sdpa\].*--solver clarabel"):
        prog.solve(lambda v: [np.array([[-v["x"]]])], lambda v: v["x"], "SDPA")


def _sampled(g, dm):
    Acl = dm.A + dm.B_u @ g.K
    return Acl, np.linalg.eigvals(Acl)


_SHIPPED = {"dstable": "gains_dstable.yaml", "dstable_margin": "gains_dstable_margin.yaml", "hinf": "gains_hinf.yaml",
            "hinf_matched": "gains_hinf_matched.yaml", "hinf_margin": "gains_hinf_margin.yaml"}
_HINF_H2_BOUND = {"hinf": 66.0, "hinf_matched": 60.0}     # measured 63.98 (inner cone), 57.75 (matched)


@pytest.mark.parametrize("name", list(_SHIPPED))
def test_shipped_discrete_gains(name, params, dm):
    """The shipped sampled-loop designs at 100 Hz (the default files of both laws, the H2 selections: D-stable's least
    H2 gain, the H-inf alternation from the least-H2 gain, with the inner and the matched z-cone; the max-margin
    D-stable; the common-certificate H-inf), verified without the solver."""
    g = load_gains(params_path(_SHIPPED[name]), params)
    kind = name.split("_")[0]
    assert g.discrete and g.rate_hz == RATE
    region = lmi.Region.from_dict(g.region)
    assert region == lmi.THESIS_REGION
    zr = lmi.ZRegion.from_s_region(region, RATE, g.z_region["cone_rule"])
    for key in ("r_decay", "rho", "cone_rad", "rate_hz"):           # the stored region is the thesis one's image
        assert zr.as_dict()[key] == pytest.approx(g.z_region[key], rel=1e-9)
    Acl, z = _sampled(g, dm)
    assert zr.contains(z)
    assert zr.margins(z).min() > 3e-4              # measured 1.57e-3 (dstable), 1.68e-3 (margin), 7.5e-4 (hinf)
    assert lmi.in_region(lmi.z_to_s(z, RATE), region)          # ln(z)/T in the thesis region (matched: 15.8 deg)
    if kind == "hinf":
        assert g.status in ("optimal", "optimal_inaccurate")   # recorded, never hidden
        w = lmi.HinfWeights.from_dict(g.weights)
        C, D = w.Cz + w.Duz @ g.K, w.Dwz
        h = lmi.dhinf_norm(Acl, dm.B_d, C, D)
        sw, _ = lmi.dhinf_sweep(Acl, dm.B_d, C, D)
        assert h == pytest.approx(sw, rel=1e-6) and h == pytest.approx(g.hinf, rel=1e-6)
        assert h == pytest.approx(g.hinf_sweep, rel=1e-6)
        assert h <= g.gamma_tilde * (1 + 1e-6)                 # the LMI certificate bounds the norm
        if name in _HINF_H2_BOUND:               # every one of the 14 SDPA stages optimal (the default: 214.35)
            stages = g_stages(g)
            assert g.status == "optimal" and all(st["status"] == "optimal" for st in stages)
            assert [st["stage"] for st in stages[:2]] == ["max-margin 1", "min H2 1"] and len(stages) == 14
            assert stages[-1]["hinf"] == pytest.approx(h, rel=1e-9)
            assert h < _HINF_H2_BOUND[name] and h < 0.3 * load_gains(params_path(_SHIPPED["hinf_margin"]), params).hinf
    else:
        assert g.status == "optimal"
    if g.h2 is not None:                                       # the default D-stable file: least H2 cost in the region
        cost = lmi.thesis_h2_cost()
        assert g.h2["name"] == cost.name and g.h2["disturbance_columns"] == list(cost.columns)
        h2 = lmi.dh2_norm(Acl, dm.B_d[:, list(cost.columns)], cost.Cz + cost.Duz @ g.K)
        assert h2 == pytest.approx(g.h2["h2"], rel=1e-9) and h2 <= g.h2["h2_bound"]       # measured 0.687, 49.4
        margin = load_gains(params_path("gains_dstable_margin.yaml"), params).K
        assert h2 < 0.5 * lmi.dh2_norm(dm.A + dm.B_u @ margin, dm.B_d[:, list(cost.columns)], cost.Cz + cost.Duz @ margin)


def g_stages(g) -> list:
    """The solver stages recorded in a gain file."""
    from dynamics.config import load_yaml_mapping
    return load_yaml_mapping(g.source)["solver"]["stages"]


def test_dstable_discrete_design_end_to_end(lin24, dm, params):
    """``tiltrotor design dstable --discrete``: max-margin, then the in-region gain of least H2 cost; reproduces the
    shipped default file (measured: every stage ``optimal``, 25 s of solver time; H2 0.687, certified 49.4).

    Reproduces it to the solver's reach on the host at hand: the three SDPs in a chain (each stage's margin
    constrains the next) end where the machine's BLAS kernels lead them. On the host that wrote the file, K to
    1e-6; on an AMD EPYC host the certified cost came out 0.15 % lower (49.36), H2 0.688 against 0.687, and K
    within 1.1 % of its largest entry: hence 1 %, 1 % and 5 % here."""
    cost = lmi.thesis_h2_cost()
    d = lmi.design_dstable_discrete(lin24, lmi.THESIS_REGION, RATE, h2=cost)
    assert d.status == "optimal" and d.discrete and d.rate_hz == RATE
    assert all(st["status"] == "optimal" for st in d.stages) and d.stages[-1]["stage"].startswith("min H2")
    Acl = dm.A + dm.B_u @ d.K
    z = np.linalg.eigvals(Acl)
    assert d.z_region.contains(z) and d.in_region
    assert lmi.in_region(lmi.z_to_s(z, RATE), lmi.THESIS_REGION)
    h2 = lmi.dh2_norm(Acl, dm.B_d[:, list(cost.columns)], cost.Cz + cost.Duz @ d.K)
    assert h2 == pytest.approx(d.h2, rel=1e-9) and h2 <= d.h2_bound
    s = d.summary()
    assert s["discrete"] is True and s["rate_hz"] == RATE and s["s_in_region"] is True
    assert s["h2"]["h2"] == pytest.approx(h2) and s["h2"]["disturbance_columns"] == [0, 1, 2]
    shipped = load_gains(gains_path("dstable"), params)
    assert d.h2_bound == pytest.approx(shipped.h2["h2_bound"], rel=0.01)
    assert h2 == pytest.approx(shipped.h2["h2"], rel=0.01)
    assert np.abs(d.K - shipped.K).max() <= 0.05 * np.abs(shipped.K).max()


def test_dh2_lmis_are_exact_at_the_gramian(dm, params):
    """For the shipped D-stable gain, Q = the controllability Gramian (x (1 + 1e-6)) and W = C Q C^T satisfy both
    H2 LMIs (largest eigenvalue 6e-14 against entries of 700) with trace W = ||H||_2^2; 0.999 x the Gramian
    violates the first."""
    cost = lmi.thesis_h2_cost()
    K = load_gains(gains_path("dstable"), params).K
    cols = list(cost.columns)
    Acl, Bw, C = dm.A + dm.B_u @ K, dm.B_d[:, cols], cost.Cz + cost.Duz @ K
    Wc = sla.solve_discrete_lyapunov(Acl, Bw @ Bw.T)

    def worst(Q):
        W = C @ Q @ C.T + 1e-9 * np.eye(C.shape[0])
        gram, cost_lmi = lmi.dh2_lmis(dm.F, dm.G_u, dm.G_d[:, cols], cost.Cz, cost.Duz, Q, K @ Q, W, dm.T)
        return [float(np.linalg.eigvalsh((M + M.T) / 2).max()) / float(np.abs(M).max()) for M in (gram, cost_lmi)], W

    (g_ok, c_ok), W = worst(Wc * (1 + 1e-6))
    assert g_ok < 1e-12 and c_ok < 1e-12
    assert math.sqrt(np.trace(C @ Wc @ C.T)) == pytest.approx(lmi.dh2_norm(Acl, Bw, C), rel=1e-12)
    assert worst(Wc * (1 - 1e-3))[0][0] > 1e-9
    assert lmi.dh2_norm(np.array([[0.5]]), np.array([[1.0]]), np.array([[2.0]])) == pytest.approx(2 / math.sqrt(0.75))


def test_noise_gain_lmis_hold_exactly_when_the_peaks_are_within_the_bound():
    """NoiseBound.gain_lmis is affine in K and exact: s K passes iff s * peaks(K) <= du (checked at 0.99 and 1.01 of
    the first input's limit, and with a cross-correlated covariance like the LKFUI's)."""
    cov = np.diag([0.041 ** 2] * 3 + [0.0333 ** 2] * 3)
    cov[0, 3] = cov[3, 0] = 6e-5
    nb = lmi.NoiseBound((0, 1, 2, 10, 11, 12), cov, np.array([6.0, 6.0, 0.6, 0.6]), c=3.0)
    K = np.zeros((4, 24))
    K[0, 0], K[0, 10], K[1, 1], K[2, 0] = 30.0, 12.0, -25.0, 0.01
    p = nb.peaks(K)
    for scale, holds in ((0.99 * 6.0 / p[0], True), (1.01 * 6.0 / p[0], False)):
        worst = max(np.linalg.eigvalsh(M).max() for M in nb.gain_lmis(scale * K))
        assert bool(worst <= 1e-12) == holds
    L = nb.gain_lmis(K)
    assert len(L) == 4 and all(M.shape == (7, 7) for M in L)


@pytest.mark.parametrize("kind", ["dstable", "hinf"])
def test_the_shipped_noise_aware_gains(kind, params, dm):
    """The linear modes' gain files (``tiltrotor design dstable --discrete --noise-aware --region 1.5,40,60``,
    ``... hinf ... --region 1,40,20 --noise-du 4,0.6``): sampled loop in their z-region at 100 Hz, and the 3-sigma
    response to the LKFUI's steady error within the file's bound (6 N / 0.6 N m; H-inf 4 N / 0.6 N m), recomputed
    from the filter's covariance, not read from the file (measured 4.82, 4.82 N for D-stable, 3.43, 3.43 N for
    H-inf). H-inf (the default route: from the least-H2 gain, ||H||_inf 1104.9, 3-sigma 3.71 N, 4 SDPA rounds
    within it): sampled ||H||_inf 618.16 by bisection and sweep, below its certified 669.7, all 14 stages optimal."""
    from autopilot.estimation.lkfui import load_estimator, steady_covariance

    name, alpha, radius = {"dstable": ("gains_dstable_a1p5_c40_r60_lkfui.yaml", 1.5, 60.0),
                           "hinf": ("gains_hinf_a1_c40_r20_lkfui.yaml", 1.0, 20.0)}[kind]
    g = load_gains(params_path(name), params, kind=kind)
    assert g.discrete and g.rate_hz == RATE and g.status == "optimal"
    region = lmi.Region.from_dict(g.region)
    assert (region.alpha, round(math.degrees(region.cone)), region.radius) == (alpha, 40, radius)
    zr = lmi.ZRegion.from_s_region(region, RATE, g.z_region["cone_rule"])
    Acl, z = _sampled(g, dm)
    assert zr.contains(z) and lmi.in_region(lmi.z_to_s(z, RATE), region)
    du = {"dstable": [6.0, 6.0, 0.6, 0.6], "hinf": [4.0, 4.0, 0.6, 0.6]}[kind]
    assert g.noise["du"] == du
    nb = lmi.NoiseBound((0, 1, 2, 10, 11, 12), steady_covariance(load_estimator()), np.array(du))
    peaks = nb.peaks(g.K)
    assert np.all(peaks <= nb.du * (1 + 1e-6)) and peaks[:2].max() > 0.8 * du[0]      # the bound is used, not idle
    assert np.abs(g.K[:2, :3]).max() > 15.0          # position gains of N per m (measured 27.8 and 19.2), not ~0
    if kind == "hinf":
        w = lmi.HinfWeights.from_dict(g.weights)
        C, D = w.Cz + w.Duz @ g.K, w.Dwz
        h = lmi.dhinf_norm(Acl, dm.B_d, C, D)
        assert h == pytest.approx(lmi.dhinf_sweep(Acl, dm.B_d, C, D)[0], rel=1e-6)
        assert h == pytest.approx(618.16, rel=1e-4) and h <= g.gamma_tilde * (1 + 1e-6)
        stages = g_stages(g)
        assert len(stages) == 14 and all(st["status"] == "optimal" for st in stages)


@pytest.mark.slow
def test_noise_aware_dstable_design_end_to_end(lin24, dm):
    """The synthesis reproduces the shipped gain's figures: optimal, in the region, peaks within the bound."""
    from autopilot.estimation.lkfui import load_estimator, steady_covariance

    nb = lmi.NoiseBound((0, 1, 2, 10, 11, 12), steady_covariance(load_estimator()), np.array([6.0, 6.0, 0.6, 0.6]))
    d = lmi.design_dstable_discrete(lin24, lmi.Region.parse("1.5,40,60"), RATE, noise=nb)
    assert d.status == "optimal" and d.in_region
    assert np.all(nb.peaks(d.K) <= nb.du * (1 + 1e-6))
    assert [s["stage"] for s in d.stages][-2:] == ["noise bound 1: certificate", "noise bound 1: gain"]


def test_design_cmd_discrete_bad_arguments(capsys):
    from tiltrotor import design_cmd
    assert design_cmd.main(["dstable", "--rate", "200", "--no-write"]) == 2
    assert "--rate" in capsys.readouterr().err
    assert design_cmd.main(["dstable", "--noise-aware", "--no-write"]) == 2
    assert "--noise-aware" in capsys.readouterr().err
    assert design_cmd.main(["dstable", "--discrete", "--rate", "-5", "--no-write"]) == 2
    for argv in (["dstable", "--select", "margin"], ["hinf", "--select", "h2"],
                 ["dstable", "--discrete", "--noise-aware", "--select", "h2"]):
        assert design_cmd.main(argv + ["--no-write"]) == 2
        assert "--select: only with --discrete (and for dstable without --noise-aware)" in capsys.readouterr().err
    assert design_cmd.main(["hinf", "--solver", "sdpa", "--no-write"]) == 2
    err = capsys.readouterr().err
    assert "--solver" in err and "only with --discrete" in err


def test_design_cmd_default_files_name_the_selection():
    from dynamics.config import params_path
    from tiltrotor import design_cmd
    out = design_cmd._default_out
    assert out("dstable", lmi.THESIS_REGION, False, True, select="h2") == params_path("gains_dstable.yaml")
    assert out("dstable", lmi.THESIS_REGION, False, True, select="margin") == params_path("gains_dstable_margin.yaml")
    assert out("dstable", lmi.THESIS_REGION, False, False) == params_path("gains_dstable_thesis.yaml")
    assert out("hinf", lmi.THESIS_REGION, False, True, select="h2") == params_path("gains_hinf.yaml")
    assert out("hinf", lmi.THESIS_REGION, False, True, select="margin") == params_path("gains_hinf_margin.yaml")
    assert out("hinf", lmi.THESIS_REGION, False, True, select="h2", cone="matched") == \
        params_path("gains_hinf_matched.yaml")                  # --cone matched never overwrites the default
    assert out("hinf", lmi.Region(1.0, math.radians(40), 20.0), True, True, noise=True, select="h2") == \
        params_path("gains_hinf_a1_c40_r20_lkfui.yaml")


@pytest.mark.slow
def test_design_cmd_discrete_json(tmp_path, capsys, params):
    from tiltrotor import design_cmd
    out = tmp_path / "g.yaml"
    assert design_cmd.main(["dstable", "--discrete", "--rate", "100", "--json", "--out", str(out)]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["discrete"] is True and d["rate_hz"] == 100.0 and d["in_region"] is True and d["status"] == "optimal"
    assert set(d) >= {"K", "poles", "in_region", "hinf", "solve_s", "z_region", "s_poles", "h2"}
    assert d["h2"]["h2"] <= d["h2"]["h2_bound"]
    g = load_gains(out, params)
    assert g.discrete and g.rate_hz == 100.0 and np.allclose(g.K, d["K"])


def test_the_noise_aware_default_is_the_lkfuis_steady_covariance():
    """Without --noise-sigma the bound takes the LKFUI's steady P (0.041 m, 0.033 m/s and their cross terms), the
    filter's own figure, not a copy of it; --noise-sigma gives a diagonal one; a bad value is a clear error."""
    import argparse

    from autopilot.estimation.lkfui import load_estimator, steady_covariance
    from tiltrotor import design_cmd

    args = argparse.Namespace(noise_sigma=None, noise_du="6,0.6")
    nb = design_cmd._noise_bound(args, lmi)
    np.testing.assert_array_equal(nb.cov, steady_covariance(load_estimator()))
    assert np.sqrt(nb.cov[0, 0]) == pytest.approx(0.0408, abs=2e-4) and nb.cov[0, 3] > 0
    assert nb.states == (0, 1, 2, 10, 11, 12) and nb.du.tolist() == [6.0, 6.0, 0.6, 0.6]
    args.noise_sigma = "0.1,0.02"
    np.testing.assert_allclose(np.diag(design_cmd._noise_bound(args, lmi).cov), [0.01] * 3 + [4e-4] * 3)
    args.noise_sigma = "0.1"
    with pytest.raises(ParamError, match="two numbers"):
        design_cmd._noise_bound(args, lmi)


def test_noise_bound_peaks():
    """NoiseBound.peaks is c sqrt(K_i E cov E^T K_i^T): the largest |K_i E e| over the c-sigma ellipsoid."""
    cov = np.diag([0.124 ** 2] * 3 + [0.0333 ** 2] * 3)
    nb = lmi.NoiseBound((0, 1, 2, 10, 11, 12), cov, np.array([6.0, 6.0, 0.6, 0.6]), c=3.0)
    K = np.zeros((4, 24))
    K[0, 0], K[0, 10], K[1, 1] = 10.0, 4.0, -20.0
    p = nb.peaks(K)
    assert p[0] == pytest.approx(3 * math.hypot(10 * 0.124, 4 * 0.0333)) and p[1] == pytest.approx(3 * 20 * 0.124)
    assert p[2] == p[3] == 0.0
