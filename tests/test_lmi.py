"""LMI designs of chapter 3: D-stable (3.19)-(3.21), H-infinity (3.31), stored gains."""

import json
import math

import numpy as np
import pytest

from autopilot.control import lmi
from autopilot.control.linear_gains import gains_path, load_gains, save_gains
from dynamics.config import ParamError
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
    g = load_gains(gains_path(kind), params)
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
