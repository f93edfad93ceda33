"""Presets (configuration/presets.py, params/presets/*.yaml): loading, --set wins, sources, clear errors."""

import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from configuration import COMMAND_FILES, ParamError, load_config
from configuration.presets import PRESETS_DIR, builtin_presets, load_preset, with_preset

ROOT = Path(__file__).resolve().parent.parent
REALISTIC = {"sitl.attitude_sigma_rad": 1.75e-3, "sitl.gyro_sigma_rad_s": 8.7e-4, "sitl.servo_sigma_rad": 1.05e-3,
             "sitl.servo_rate_sigma_rad_s": 0.148, "sitl.load_sigma_rad": 1.05e-3,
             "sitl.load_rate_sigma_rad_s": 0.148, "vehicle.rotor_time_constant": 0.03,
             "vehicle.thrust_slew_rate": 170.0, "vehicle.servo_speed_max": 4.363}


def test_realistic_preset_loads_with_a_source_for_every_value():
    assert "realistic" in builtin_presets()
    p = load_preset("realistic")
    assert p.values == REALISTIC and p.path == PRESETS_DIR / "realistic.yaml"
    lines = p.path.read_text().splitlines()
    for key, line in p.lines.items():
        assert lines[line - 1].startswith(f"{key}:")
        assert lines[line].startswith("# ") and len(lines[line]) > 20, f"{key}: no source comment below it"
    # the servo figure is ArduPilot SITL's 0.24 s per 60 deg
    assert REALISTIC["vehicle.servo_speed_max"] == pytest.approx((60 / 180 * 3.141592653589793) / 0.24, abs=1e-3)


def test_preset_sets_the_values_and_names_its_file_and_line_as_their_source():
    ideal = load_config(command="sim")
    assert ideal.vehicle.rotor_time_constant == 0.0 and ideal.sitl.gyro_sigma_rad_s == 0.0   # thesis: ideal
    cfg = load_config(command="sim", preset="realistic")
    assert cfg.vehicle.rotor_time_constant == 0.03 and cfg.vehicle.servo_speed_max == 4.363
    assert cfg.sitl.load_rate_sigma_rad_s == 0.148 and cfg.sitl.attitude_sigma_rad == 1.75e-3
    src = cfg.loaded("sitl").sources["gyro_sigma_rad_s"]
    assert src == f"preset params/presets/realistic.yaml:{load_preset('realistic').lines['sitl.gyro_sigma_rad_s']}"
    assert cfg.loaded("vehicle").sources["m1"].startswith("params/vehicle.yaml:")      # untouched keys
    # the --set route of the flying commands gives the same values
    via_set = load_config(with_preset("realistic", []), command="sim")
    assert via_set.vehicle == cfg.vehicle and via_set.sitl == cfg.sitl


def test_explicit_set_wins_over_the_preset():
    items = with_preset("realistic", ["sitl.gyro_sigma_rad_s=0.002", "vehicle.rotor_time_constant=0.05"])
    assert items[-2:] == ["sitl.gyro_sigma_rad_s=0.002", "vehicle.rotor_time_constant=0.05"]
    cfg = load_config(items, command="sim")
    assert cfg.sitl.gyro_sigma_rad_s == 0.002 and cfg.vehicle.rotor_time_constant == 0.05
    assert cfg.sitl.servo_sigma_rad == 1.05e-3
    shown = load_config(["sitl.gyro_sigma_rad_s=0.002"], command="sim", preset="realistic")
    assert shown.sitl.gyro_sigma_rad_s == 0.002 and shown.loaded("sitl").sources["gyro_sigma_rad_s"] == "--set"
    assert with_preset(None, ["l=2"]) == ["l=2"] and with_preset("", None) == []


def test_a_command_takes_the_preset_keys_of_the_files_it_reads():
    ap = with_preset("realistic", [], COMMAND_FILES["autopilot"])
    assert ap and all(i.startswith("vehicle.") for i in ap)
    cfg = load_config(command="autopilot", preset="realistic")      # no sitl.yaml: its keys are dropped
    assert cfg.sitl is None and cfg.vehicle.rotor_time_constant == 0.03
    load_config(with_preset("realistic", [], COMMAND_FILES["sitl"]), command="sitl")


@pytest.mark.parametrize("text, key, needle", [
    ("sitl.gyro_sigma_rad_s: -1.0\n", "sitl.gyro_sigma_rad_s", "non-negative"),
    ("sitl.gyro_sigma_rad_s: fast\n", "sitl.gyro_sigma_rad_s", "expected a number"),
    ("gyro_sigma_rad_s: 0.001\n", "gyro_sigma_rad_s", "expected namespace.key"),
    ("imu.gyro_sigma_rad_s: 0.001\n", "imu.gyro_sigma_rad_s", "expected namespace.key"),
    ("sitl.gyro_sigma: 0.001\n", "sitl.gyro_sigma", "no such key in params/sitl.yaml"),
    ("vehicle.tether: chain\n", "vehicle.tether", "must be one of rod, cable"),
    ("estimator.tau_s: 0.02\n", "estimator.tau_s", "derived"),
    ("vehicle.rotor_time_constant: {a: 1}\n", "vehicle.rotor_time_constant", "got a mapping"),
])
def test_a_bad_preset_is_a_one_line_error_naming_the_file_and_the_key(tmp_path, text, key, needle):
    path = tmp_path / "bad.yaml"
    path.write_text("# a user's preset\n" + text)
    with pytest.raises(ParamError) as exc:
        with_preset(str(path), ["l=2"])
    msg = str(exc.value)
    assert "\n" not in msg and str(path) in msg and f": {key}: " in msg and needle in msg, msg


def test_unknown_or_malformed_preset_files(tmp_path):
    with pytest.raises(ParamError, match=r"^--preset: realism: no such preset \(built-in: realistic"):
        load_preset("realism")
    with pytest.raises(ParamError, match=r"^--preset: .*nothere\.yaml: no such file$"):
        load_preset(str(tmp_path / "nothere.yaml"))
    (tmp_path / "empty.yaml").write_text("# nothing\n")
    with pytest.raises(ParamError, match="empty.yaml: top level must be a mapping"):
        load_preset(str(tmp_path / "empty.yaml"))
    (tmp_path / "braces.yaml").write_text("{}\n")
    with pytest.raises(ParamError, match="braces.yaml: empty preset"):
        load_preset(str(tmp_path / "braces.yaml"))
    (tmp_path / "list.yaml").write_text("- sitl.seed: 1\n")
    with pytest.raises(ParamError, match="list.yaml"):
        load_preset(str(tmp_path / "list.yaml"))
    (tmp_path / "mine.yaml").write_text("sitl.gyro_sigma_rad_s: 0.01   # my IMU\n")
    assert load_config(command="sitl", preset=str(tmp_path / "mine.yaml")).sitl.gyro_sigma_rad_s == 0.01


def test_presets_ship_in_the_wheel():
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "presets/*.yaml" in data["tool"]["setuptools"]["package-data"]["params"]


def run_cli(*args):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "tiltrotor.cli", *args], capture_output=True, text=True,
                          timeout=120, env=env)


def test_config_show_names_the_preset_and_a_bad_one_exits_2(tmp_path):
    out = run_cli("config", "show", "--command", "sitl", "--preset", "realistic", "--set",
                  "sitl.servo_sigma_rad=0.002", "--json")
    assert out.returncode == 0, out.stderr
    sitl = json.loads(out.stdout)["files"]["sitl"]["values"]
    assert sitl["gyro_sigma_rad_s"]["value"] == 8.7e-4
    assert sitl["gyro_sigma_rad_s"]["source"].startswith("preset params/presets/realistic.yaml:")
    assert sitl["servo_sigma_rad"] == {"value": 0.002, "unit": "rad", "source": "--set"}
    (tmp_path / "bad.yaml").write_text("vehicle.servo_speed_max: -4\n")
    for cmd in (["config", "show"], ["sim", "hover"], ["sweep", "hover", "--runs", "1"], ["sitl"]):
        bad = run_cli(*cmd, "--preset", str(tmp_path / "bad.yaml"))
        assert bad.returncode == 2 and "Traceback" not in bad.stderr, bad.stderr
        assert bad.stderr.strip().count("\n") == 0 and "vehicle.servo_speed_max: must be non-negative" in bad.stderr


def test_sim_flies_with_the_preset():
    """One second of hover with the realistic sensors and actuators: the noise and the lag act, it stays up."""
    out = run_cli("sim", "hover", "--duration", "1", "--preset", "realistic", "--json")
    assert out.returncode == 0, out.stderr
    s = json.loads(out.stdout)
    ideal = json.loads(run_cli("sim", "hover", "--duration", "1", "--json").stdout)
    assert s["stable"] and s["mse"] != ideal["mse"]


def test_launch_passes_the_preset_to_each_child_before_its_set():
    from tiltrotor.cli import build_parser
    from tiltrotor.launch_cmd import child_overrides

    args = build_parser().parse_args(["launch", "--preset", "realistic", "--set", "sitl.gyro_sigma_rad_s=0.002"])
    ap, sitl = child_overrides(with_preset(args.preset, args.overrides))
    assert ap == ["vehicle.rotor_time_constant=0.03", "vehicle.thrust_slew_rate=170.0", "vehicle.servo_speed_max=4.363"]
    assert "sitl.gyro_sigma_rad_s=0.002" in sitl and "sitl.gyro_sigma_rad_s=0.00087" not in sitl
    assert "sitl.load_rate_sigma_rad_s=0.148" in sitl and set(ap) < set(sitl)
