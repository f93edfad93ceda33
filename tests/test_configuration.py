"""One configuration: schema per file, namespaced --set, one home per number, sources, package data."""

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import numpy as np
import pytest
import yaml

from autopilot.config import load_autopilot_config
from autopilot.estimation.lkfui import load_estimator
from configuration import (AUTOPILOT_GPS_KEYS, COMMAND_FILES, NAMESPACES, ParamError, check_consistency, data_path,
                           load_config, split_set)
from configuration.loader import load_file
from configuration.schema import REQUIRED, SPECS
from dynamics.config import PARAMS_DIR
from mavlink_contract.sim_link import SITL_PORT
from sitl.config import load_sitl_config

ROOT = Path(__file__).resolve().parent.parent


def _file(ns):
    return yaml.safe_load((PARAMS_DIR / SPECS[ns].filename).read_text())


# ------------------------------------------------------------------ schema vs files
@pytest.mark.parametrize("ns", NAMESPACES)
def test_every_file_key_is_in_its_schema_and_every_required_key_in_its_file(ns):
    data, spec = _file(ns), SPECS[ns]
    assert set(data) <= set(spec.by_name)
    for key in spec.keys:
        assert key.name in data or key.default is not REQUIRED, f"{ns}.{key.name}"
        assert key.type in ("float", "int", "bool", "str", "choice", "vector", "windows", "points", "path", "tree")


def test_a_number_lives_in_one_file():
    assert "rate_hz" not in _file("controllers") and "tau_s" not in _file("estimator")
    assert "gps_period_s" not in _file("estimator") and "r_diag" not in _file("estimator")
    assert "spawn_altitude_m" not in _file("autopilot") and "spawn_altitude_m" in _file("sitl")
    assert "port" not in _file("sitl") and "sitl_port" not in _file("autopilot")
    assert load_sitl_config().port == SITL_PORT == load_autopilot_config().sitl_port == 14560


# ------------------------------------------------------------------ split_set
def test_split_set_namespaces_shorthands_and_aliases():
    per = split_set(["vehicle.l=2", "uncertainty=0.3", "sensors.latency_s=0.05", "gps.rate_hz=5", "filter=lkf",
                     "gains=thesis", "controllers.gain_sets.default.nlls.x.kp=-3", "seed=4"])
    assert per == {"vehicle": {"l": 2}, "gps": {"latency_s": 0.05, "rate_hz": 5},
                   "sitl": {"uncertainty": 0.3, "seed": 4}, "autopilot": {"gains": "thesis"},
                   "estimator": {"filter": "lkf"}, "controllers": {"gain_sets.default.nlls.x.kp": -3}}
    assert split_set({"l": 2.0}, ("vehicle",)) == {"vehicle": {"l": 2.0}}


@pytest.mark.parametrize("item, files, needles", [
    ("rate_hz=50", NAMESPACES, ("ambiguous", "gps.rate_hz", "sitl.rate_hz", "autopilot.rate_hz")),
    ("rate_hz=50", ("vehicle",), ("ambiguous",)),            # the same meaning (none) in every command
    ("lenght=2", NAMESPACES, ("lenght", "unknown parameter")),
    ("vehicle.lenght=2", NAMESPACES, ("vehicle.lenght", "no such key in params/vehicle.yaml")),
    ("sitl.rate_hz=200", COMMAND_FILES["autopilot"], ("does not read params/sitl.yaml",)),
    ("latency_s=0.1", ("vehicle",), ("does not read params/sensors.yaml",)),
    ("autopilot.spawn_altitude_m=3", NAMESPACES, ("sitl.spawn_altitude_m",)),
    ("l", NAMESPACES, ("expected key=value",)),
])
def test_split_set_errors_name_the_key_and_the_candidates(item, files, needles):
    with pytest.raises(ParamError) as err:
        split_set([item], files, "x")
    assert str(err.value).startswith("--set: ")
    for n in needles:
        assert n in str(err.value)


def test_sitl_rate_no_longer_changes_the_gps_rate():
    cfg = load_config(["sitl.rate_hz=50", "autopilot.rate_hz=50"], command="sim")
    assert cfg.sitl.rate_hz == 50 and cfg.gps.rate_hz == 10 and cfg.autopilot.rate_hz == 50
    assert cfg.estimator.tau_s == pytest.approx(0.02) and cfg.estimator.h == 5
    sitl = load_config(["sitl.rate_hz=50"], command="sitl")
    assert sitl.sitl.rate_hz == 50 and sitl.gps.rate_hz == 10 and sitl.autopilot is None


# ------------------------------------------------------------------ derived values
def test_estimator_follows_the_rate_the_gps_and_the_vehicle():
    base = load_config(command="autopilot").estimator
    assert (base.tau_s, base.gps_period_s, base.h) == (0.01, 0.1, 10)
    np.testing.assert_allclose(base.r_diag, [0.25] * 3 + [(0.1 / 3) ** 2] * 3, rtol=1e-15)   # section 5.5
    cfg = load_config(["autopilot.rate_hz=200", "gps.rate_hz=5", "gps.pos_sigma3_m=3", "vehicle.m4=0.1"],
                      command="autopilot")
    e = cfg.estimator
    assert e.tau_s == 0.005 and e.gps_period_s == 0.2 and e.h == 40
    assert e.r_diag[:3] == (1.0, 1.0, 1.0) and e.mass_kg == pytest.approx(1.643)
    assert cfg.controllers.rate_hz == 200
    own = load_config(["estimator.r_diag=[1, 1, 1, 0.01, 0.01, 0.01]", "gps.pos_sigma3_m=3"], command="autopilot")
    assert own.estimator.r_diag == (1.0, 1.0, 1.0, 0.01, 0.01, 0.01)                   # an override wins
    assert load_estimator(sensors=cfg.gps, autopilot=cfg.autopilot).h == 40


def test_tau_s_is_not_settable(tmp_path):
    with pytest.raises(ParamError, match=r"tau_s: derived .* set autopilot.rate_hz"):
        load_estimator(overrides={"tau_s": 0.02})
    with pytest.raises(ParamError, match="tau_s: derived"):
        load_config(["estimator.tau_s=0.02"])
    f = tmp_path / "estimator.yaml"
    f.write_text((PARAMS_DIR / "estimator.yaml").read_text() + "tau_s: 0.01\n")
    with pytest.raises(ParamError, match=f"{f}: tau_s: derived"):
        load_estimator(f)


@pytest.mark.parametrize("ns, extra, needle", [
    ("autopilot", "spawn_altitude_m: 10.0\n", "spawn_altitude_m: the spawn altitude lives in params/sitl.yaml"),
    ("controllers", "rate_hz: 100\n", "rate_hz: the control rate lives in params/autopilot.yaml"),
])
def test_moved_keys_say_where_they_live(tmp_path, ns, extra, needle):
    f = tmp_path / SPECS[ns].filename
    f.write_text((PARAMS_DIR / SPECS[ns].filename).read_text() + extra)
    with pytest.raises(ParamError) as err:
        load_file(ns, f)
    assert str(err.value) == f"{f}: {needle}" + str(err.value).split(needle, 1)[1]


# ------------------------------------------------------------------ cross-file check
def test_cross_file_check_refuses_inconsistent_files():
    with pytest.raises(ParamError) as err:
        load_config(["sitl.rate_hz=50"], command="sim")
    msg = str(err.value)
    assert "sitl.yaml" in msg and "rate_hz: 50 Hz differs from the control rate 100 Hz" in msg
    assert "params/autopilot.yaml:" in msg
    with pytest.raises(ParamError, match=r"sensors.yaml.*rate_hz: 30 Hz does not divide the control rate 100 Hz"):
        load_config(["gps.rate_hz=30", "estimator.gps_period_s=0.1"], command="sim")
    cfg = load_config(["sitl.rate_hz=50"], command="sim", check=False)
    with pytest.raises(ParamError, match="differs"):
        check_consistency(cfg)
    for command in COMMAND_FILES:
        check_consistency(load_config(command=command))          # the shipped files agree


# ------------------------------------------------------------------ sources
def test_every_value_has_its_source_with_the_right_line():
    cfg = load_config(["vehicle.l=2", "sitl.uncertainty=0.3"], command="sim", scenario="harsh")
    seen = set()
    for e in cfg.entries():
        seen.add(f"{e.namespace}.{e.key}")
        if e.source.startswith("params/") and ":" in e.source:
            path, line = e.source.rsplit(":", 1)
            text = (ROOT / path).read_text().splitlines()[int(line) - 1]
            assert f'{e.key.rsplit(".", 1)[-1]}:' in text.split("#")[0], (e, text)     # flow maps: one line
        else:
            assert e.source in ("--set", "default: mavlink_contract.sim_link.SITL_PORT") or \
                e.source.startswith("derived: ") or (e.source == "scenario params/scenarios/harsh.yaml"
                                                     and e.key in ("tether", "spawn")), e
    src = {f"{e.namespace}.{e.key}": e.source for e in cfg.entries()}
    assert src["vehicle.l"] == "--set" and src["sitl.uncertainty"] == "--set"
    assert src["estimator.tau_s"] == "derived: 1 / autopilot.rate_hz"
    assert src["sitl.port"] == "default: mavlink_contract.sim_link.SITL_PORT"
    assert src["controllers.gain_sets.default.nlls.x.kp"].startswith("params/controllers.yaml:")
    assert len([k for k in seen if k.startswith("controllers.gain_sets.")]) > 80
    pend = {f"{e.namespace}.{e.key}": e.source for e in load_config(command="sim", scenario="pendulum").entries()}
    assert pend["vehicle.l"] == "scenario params/scenarios/pendulum.yaml"
    # a scenario flies the thesis's rod from the hover spawn unless it says otherwise
    assert src["vehicle.tether"] == src["sitl.spawn"] == "scenario params/scenarios/harsh.yaml"
    cycle = load_config(command="sim", scenario="ground-cycle")
    assert (cycle.vehicle.tether, cycle.sitl.spawn) == ("cable", "ground")


def test_the_autopilot_sees_only_what_a_vehicle_is_told_of_the_gps():
    keys = {e.key for e in load_config(command="autopilot").entries() if e.namespace == "gps"}
    assert keys == set(AUTOPILOT_GPS_KEYS)
    assert "sitl" not in COMMAND_FILES["autopilot"]


def run_cli(*args, cwd=None):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "tiltrotor.cli", *args], capture_output=True, text=True,
                          timeout=120, cwd=cwd, env=env)


def test_config_show_json_and_errors(tmp_path):
    out = run_cli("config", "show", "--command", "sitl", "--set", "uncertainty=0.3", "--set", "gps.rate_hz=5",
                  "--json", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["command"] == "sitl" and set(data["files"]) == {"vehicle", "gps", "sitl"}
    assert data["files"]["sitl"]["values"]["uncertainty"] == {"value": 0.3, "unit": "1", "source": "--set"}
    assert data["files"]["gps"]["values"]["rate_hz"]["value"] == 5
    assert data["files"]["sitl"]["values"]["rate_hz"]["source"].startswith("params/sitl.yaml:")
    bad = run_cli("config", "show", "--set", "rate_hz=50")
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert "ambiguous" in bad.stderr and "sitl.rate_hz" in bad.stderr and "autopilot.rate_hz" in bad.stderr
    table = run_cli("config", "show", "--command", "equilibrium")
    assert table.returncode == 0 and "vehicle.thrust_max" in table.stdout and "params/vehicle.yaml:24" in table.stdout


def test_shipped_missions_are_found_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert data_path("missions/square.plan") == ROOT / "missions" / "square.plan"
    (tmp_path / "missions").mkdir()
    (tmp_path / "missions" / "square.plan").write_text("{}")
    assert data_path("missions/square.plan") == Path("missions/square.plan")     # the user's own file first


# ------------------------------------------------------------------ the wheel
@pytest.mark.timeout(300)
def test_wheel_installs_without_editable_and_runs_from_any_directory(tmp_path):
    """python -m build, install the wheel (no -e, deps from this venv) into a fresh venv, run from tmp.

    Measured: 25 s alone, 77 s beside the suite's other worker (its first command compiles the installed copy's
    kernels). The time-outs only catch a hang; how long it takes is no property of the wheel.
    """
    pytest.importorskip("build")
    pytest.importorskip("wheel")
    dist = tmp_path / "dist"
    b = subprocess.run([sys.executable, "-m", "build", "--no-isolation", "--outdir", str(dist), str(ROOT)],
                       capture_output=True, text=True, timeout=110)
    assert b.returncode == 0, b.stdout[-2000:] + b.stderr[-2000:]
    (whl,) = dist.glob("tiltrotor_sitl-*.whl")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=60)
    py = venv / "bin" / "python"
    purelib = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                             capture_output=True, text=True, check=True).stdout.strip()
    # dependencies from this venv (not its editable project finder), pinocchio's paths via cmeel
    deps = sysconfig.get_paths()["purelib"]
    cmeel = "import cmeel_pth\n" if (Path(deps) / "cmeel_pth").exists() or (Path(deps) / "cmeel_pth.py").exists() \
        else ""
    Path(purelib, "deps.pth").write_text(f"{deps}\n{cmeel}")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps", "--no-index",
                    str(whl)], check=True, timeout=110, capture_output=True, env=env)
    run = tmp_path / "run"
    run.mkdir()
    tr = str(venv / "bin" / "tiltrotor")
    eq = subprocess.run([tr, "equilibrium", "--json"], cwd=run, env=env, capture_output=True, text=True, timeout=60)
    assert eq.returncode == 0, eq.stderr
    assert json.loads(eq.stdout)["u"][0] == pytest.approx(8.006746, rel=1e-5)
    show = subprocess.run([tr, "config", "show", "--json"], cwd=run, env=env, capture_output=True, text=True,
                          timeout=60)
    assert show.returncode == 0, show.stderr
    assert json.loads(show.stdout)["files"]["autopilot"]["values"]["rate_hz"]["source"] == "params/autopilot.yaml:2"
    where = subprocess.run([str(py), "-c", "import dynamics.config as c, configuration as k; "
                            "print(c.PARAMS_DIR); print(k.data_path('missions/square.plan'))"],
                           cwd=run, env=env, capture_output=True, text=True, timeout=60).stdout.split()
    assert where[0].startswith(purelib) and Path(where[1]).is_file() and where[1].startswith(purelib)
    shutil.rmtree(venv)


def test_the_configuration_page_lists_every_key():
    """Each file's table in docs/configuration.md is the schema's, key for key (configuration.schema.markdown_table)."""
    from configuration.schema import markdown_table

    page = (ROOT / "docs" / "configuration.md").read_text()
    for ns, spec in SPECS.items():
        assert f"### `{ns}` — `params/{spec.filename}`" in page
        section = page.split(f"### `{ns}`", 1)[1].split("\n### ", 1)[0]
        assert markdown_table(spec) in section, f"{ns}: regenerate its table from configuration.schema"
        for key in spec.keys:
            assert f"| `{key.name}` |" in section, f"{ns}.{key.name}"
