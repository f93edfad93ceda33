"""Vehicle parameter file: validation errors name the file, the key and the problem."""

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

from dynamics.config import ParamError, params_path
from dynamics.params import load_vehicle


def write(tmp_path, data, name="vehicle.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture
def nominal():
    return yaml.safe_load(params_path("vehicle.yaml").read_text())


def test_nominal_table_2_1(params):
    assert params.mass == pytest.approx(1.593)
    assert params.l == 0.5 and params.beta == pytest.approx(np.radians(5))
    assert params.mu[8:] == (0.005, 0.005) and set(params.mu[:8]) == {0.0}
    np.testing.assert_array_equal(params.u_max, [17, 17, 1, 1])
    np.testing.assert_array_equal(params.u_min, [0, 0, -1, -1])


@pytest.mark.parametrize("mutate, key, problem", [
    (lambda d: d.pop("m2"), "m2", "missing key"),
    (lambda d: d.update(m4=-0.05), "m4", "must be positive"),
    (lambda d: d.update(I1=[0.01, 0.0, 0.01]), "I1[1]", "must be positive"),
    (lambda d: d.update(d1=[0.0, 0.1]), "d1", "expected 3 numbers"),
    (lambda d: d.update(l="long"), "l", "expected a number"),
    (lambda d: d.update(mass_typo=1.0), "mass_typo", "unknown key"),
    (lambda d: d.update(mu=[0.0] * 9), "mu", "expected 10 numbers"),
    (lambda d: d.update(thrust_max=-1.0), "thrust_max", "must be positive"),
])
def test_bad_file_names_file_key_and_problem(tmp_path, nominal, mutate, key, problem):
    mutate(nominal)
    path = write(tmp_path, nominal)
    with pytest.raises(ParamError) as err:
        load_vehicle(path)
    msg = str(err.value)
    assert str(path) in msg and key in msg and problem in msg


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(ParamError, match="cannot read file"):
        load_vehicle(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("m1: [1, 2\n")
    with pytest.raises(ParamError, match="invalid YAML at line"):
        load_vehicle(bad)
    bad.write_text("- 1\n- 2\n")
    with pytest.raises(ParamError, match="top level must be a mapping"):
        load_vehicle(bad)


def test_overrides_without_editing_the_file(params):
    p = load_vehicle(overrides=["l=2.0", "m4=0.1"])
    assert p.l == 2.0 and p.m4 == 0.1 and p.m1 == params.m1
    assert p.fingerprint() != params.fingerprint()
    assert load_vehicle().fingerprint() == params.fingerprint()
    with pytest.raises(ParamError, match="unknown vehicle parameter"):
        load_vehicle(overrides=["lenght=2"])
    with pytest.raises(ParamError, match="expected key=value"):
        load_vehicle(overrides=["l"])
    with pytest.raises(ParamError, match="must be positive"):
        load_vehicle(overrides={"I2": [1e-5, -1e-5, 1e-5]})


def _factors(p, nominal):
    """The 16 scale factors of a draw: m1..m4, then I1..I4 per axis."""
    return np.array([getattr(p, k) / getattr(nominal, k) for k in ("m1", "m2", "m3", "m4")]
                    + [r for k in ("I1", "I2", "I3", "I4")
                       for r in np.array(getattr(p, k)) / np.array(getattr(nominal, k))])


def test_perturbed_masses_and_inertias_stay_within_fraction(params):
    rng = np.random.default_rng(3)
    all_f = []
    for _ in range(20):
        p = params.perturbed(0.3, rng)
        f = _factors(p, params)
        assert np.all((0.7 <= f) & (f <= 1.3))
        assert np.count_nonzero(f != 1.0) == 16                # every mass and inertia was drawn
        assert p.l == params.l and p.d1 == params.d1 and p.mu == params.mu and p.k_tau == params.k_tau
        all_f.append(f)
    all_f = np.array(all_f)
    # 320 independent U(0.7, 1.3) draws: they fill the interval (P(min > 0.72) = (1 - 0.02/0.6)^320 < 2e-5)
    assert all_f.min() < 0.72 and all_f.max() > 1.28
    # the factors are the generator's own draws, in order: masses, then inertias axis by axis
    expected = np.random.default_rng(7).uniform(0.7, 1.3, size=16)
    a = params.perturbed(0.3, np.random.default_rng(7))
    np.testing.assert_allclose(_factors(a, params), expected, rtol=1e-12)
    assert a == params.perturbed(0.3, np.random.default_rng(7))       # reproducible by seed
    assert a != params.perturbed(0.3, np.random.default_rng(8))       # and a different seed draws differently
    assert params.perturbed(0.0, np.random.default_rng(7)) == params  # no uncertainty: the nominal vehicle
    with pytest.raises(ParamError, match="must be in"):
        params.perturbed(1.0, rng)


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "tiltrotor.cli", *args], capture_output=True, text=True,
                          timeout=120)


def test_equilibrium_command_json():
    out = run_cli("equilibrium", "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert len(data["q"]) == 10 and len(data["u"]) == 4 and data["residual"] < 1e-9
    assert data["q"][4] == pytest.approx(0.0352664, rel=1e-4)
    assert data["u"][0] == pytest.approx(8.006746, rel=1e-5)


def test_equilibrium_command_psi_and_overrides():
    data = json.loads(run_cli("equilibrium", "--psi", "0.5", "--set", "l=2", "--json").stdout)
    assert data["q"][5] == 0.5
    table = run_cli("equilibrium")
    assert table.returncode == 0 and "thesis (3.37)" in table.stdout and "0.0352664" in table.stdout


def test_equilibrium_command_bad_override_is_a_clear_error():
    out = run_cli("equilibrium", "--set", "m1=-1")
    assert out.returncode == 2
    assert "m1: must be positive" in out.stderr and "Traceback" not in out.stderr
