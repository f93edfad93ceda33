"""A user's law (examples/hover_track.py) flown like the built-in ones: offline, in the pair, listed as a mode."""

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


def test_a_plugin_is_listed_and_selected_as_a_mode():
    ap = Autopilot(load_autopilot_config(), TiltrotorModel(load_vehicle()), field_home(), law=EXAMPLE)
    info = modes.MODE_BY_NAME["HOVER_TRACK"]
    assert int(info.mode) >= modes.FIRST_PLUGIN_MODE and ap.get_mode() == int(info.mode)
    listed = {int(m.custom_mode): m.mode_name for m in GcsServices.available_modes_msgs()}
    names = [n.decode() if isinstance(n, bytes) else n for n in listed.values()]
    assert names[:5] == ["NLPT", "NLLS", "PENDULUM", "DSTABLE", "HINF"]
    assert names[listed_index(listed, int(info.mode))] == "HOVER_TRACK"
    assert ap.set_mode(int(modes.CustomMode.NLLS)) and ap.law_name == "nlls"
    assert ap.set_mode(int(info.mode)) and ap.law_name == "hover_track"
    assert not ap.set_mode(99)


def listed_index(listed: dict, number: int) -> int:
    return list(listed).index(number)


@pytest.mark.parametrize("spec, words", [("nosuch.module:Law", "not found"),
                                         ("examples/hover_track.py:Nope", "no class 'Nope'")])
def test_a_bad_plugin_is_a_one_line_error_in_every_command(spec, words):
    for cmd in (["sim", "hover", "--controller", spec], ["sweep", "hover", "--runs", "1", "--controller", spec]):
        out = run_tiltrotor(*cmd, timeout=120)
        assert out.returncode == 2 and words in out.stderr and "Traceback" not in out.stderr, out.stderr
