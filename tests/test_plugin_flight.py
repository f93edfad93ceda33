"""A user's law (examples/hover_track.py) flown like the built-in ones: offline, in the pair, chosen by CTL_LAW."""

import json

import numpy as np
import pytest

from pair_helpers import AIR, run_tiltrotor

from autopilot.config import load_autopilot_config
from autopilot.core import Autopilot
from autopilot.gcs.services import GcsServices
from dynamics.model import TiltrotorModel
from dynamics.params import load_vehicle
from mavlink_contract import modes
from mavlink_contract.geodesy import field_home
from sim.runner import run_scenario

EXAMPLE = "examples/hover_track.py:HoverTrack"


def test_the_example_law_flies_the_square_offline():
    res = run_scenario("square", EXAMPLE)
    assert res.stable and res.controller == "hover_track"
    # measured: MSE x 3.38e-3, y 3.45e-3 m^2, swing 1.32 / 1.71 deg after 5 s (margin ~30 %)
    assert res.scores["mse"]["x"] < 4.5e-3 and res.scores["mse"]["y"] < 4.5e-3
    assert max(res.scores["max_swing"].values()) < 2.3
    assert np.all(res.log.u[:, :2] <= 17.0)


def test_the_example_law_flies_the_mission_in_the_pair_as_offline(tmp_path):
    pair_log, sim_log = tmp_path / "pair.csv", tmp_path / "sim.csv"
    pair = run_tiltrotor("launch", "--mission", "missions/square.plan", "--controller", EXAMPLE, "--duration", "12",
                         "--json", "--log", str(pair_log), *AIR)
    assert pair.returncode == 0, pair.stderr
    summary = json.loads(pair.stdout)
    assert summary["stable"] and summary["items_reached"][:2] == [1, 2]
    sim = run_tiltrotor("sim", "missions/square.plan", "--controller", EXAMPLE, "--duration", "12",
                        "--log", str(sim_log), "--json", *AIR)
    assert sim.returncode == 0, sim.stderr
    rows = [[line for line in p.read_text().splitlines() if not line.startswith("#")] for p in (pair_log, sim_log)]
    assert rows[0] == rows[1] and len(rows[0]) == 1202


def test_a_plugin_is_numbered_after_the_builtin_laws_and_selected_by_ctl_law():
    from autopilot.gcs.params import ParamRegistry

    ap = Autopilot(load_autopilot_config(), TiltrotorModel(load_vehicle()), field_home(), law=EXAMPLE)
    info = modes.LAW_BY_NAME["HOVER_TRACK"]
    assert int(info.number) >= modes.FIRST_PLUGIN_LAW and ap.law_number == int(info.number)
    assert ap.law_name == "hover_track"
    reg = ParamRegistry()
    param = ap.register_law_parameter(reg)
    assert param.value == info.number and param.max == info.number and "HOVER_TRACK" in param.description
    assert reg.set("CTL_LAW", float(modes.Law.NLLS)) == (True, "") and ap.law_name == "nlls"
    assert reg.set("CTL_LAW", float(info.number))[0] and ap.law_name == "hover_track"
    ok, why = reg.set("CTL_LAW", 2.5)
    assert not ok and "no law 2.5" in why and ap.law_name == "hover_track"




@pytest.mark.parametrize("spec, words", [("nosuch.module:Law", "not found"),
                                         ("examples/hover_track.py:Nope", "no class 'Nope'")])
def test_a_bad_plugin_is_a_one_line_error_in_every_command(spec, words):
    for cmd in (["sim", "hover", "--controller", spec], ["sweep", "hover", "--runs", "1", "--controller", spec]):
        out = run_tiltrotor(*cmd, timeout=120)
        assert out.returncode == 2 and words in out.stderr and "Traceback" not in out.stderr, out.stderr
