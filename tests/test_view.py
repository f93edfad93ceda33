"""The 3-D view (``tiltrotor view``, ``--view-save``) and the animation (``tiltrotor animate``), headless.

Recordings are read back with Rerun's own reader (``rerun.chunk.RrdReader``),
animations with PIL.
"""

from __future__ import annotations

import collections
import os

import numpy as np
import pytest

from dynamics.params import load_vehicle
from flightlog.log import FlightLog, read_log
from flightview.scene import CABLE_POINTS, build_scene, cable_polyline
from tiltrotor import cli

MISSION = "missions/square.plan"
SECONDS = 2.0
ROWS = 201            # 2 s at 100 Hz: 200 control periods and the final row
FIXES = 20            # 10 Hz DGPS, t = 0.0 ... 1.9 s (the final row at 2.0 s is logged after the last frame)


def _rows(path) -> tuple[dict, dict, dict]:
    """Per entity: timeline rows, static rows, and the record batches of the timeline chunks."""
    from rerun.chunk import RrdReader

    timed, static, batches = collections.Counter(), collections.Counter(), collections.defaultdict(list)
    for c in RrdReader(path).stream().to_chunks():
        path_ = c.entity_path.lstrip("/")
        if c.is_static:
            static[path_] += c.num_rows
        elif "sim_time" in c.timeline_names:
            timed[path_] += c.num_rows
            batches[path_].append(c.to_record_batch())
    return timed, static, batches


def _column(batches, name: str) -> list:
    out = []
    for b in batches:
        out += b.column(b.schema.get_field_index(name)).to_pylist()
    return out


@pytest.fixture(scope="module")
def flight_csv(tmp_path_factory):
    """A 2 s flight of the square mission, flown offline with a live --view-save recording beside its CSV."""
    pytest.importorskip("rerun")
    d = tmp_path_factory.mktemp("view")
    csv, rrd = d / "sq.csv", d / "live.rrd"
    assert cli.main(["sim", MISSION, "--duration", str(SECONDS), "--log", str(csv), "--view-save", str(rrd),
                     "--json", "--set", "sitl.spawn=air"]) == 0
    return csv, rrd


def test_view_save_holds_every_entity_once_per_step(flight_csv, tmp_path, capsys):
    from flightview.rerun_view import row_entities

    csv, _ = flight_csv
    rrd = tmp_path / "replay.rrd"
    capsys.readouterr()
    assert cli.main(["view", str(csv), "--save", str(rrd), "--json"]) == 0
    assert f'"rows": {ROWS}' in capsys.readouterr().out
    log = read_log(csv)
    assert len(log) == ROWS
    timed, static, batches = _rows(rrd)
    for entity in row_entities(has_estimate=True):
        assert timed[entity] == ROWS, entity
    assert timed["world/dgps"] == FIXES
    for entity in ("world", "world/ground", "world/vehicle/body", "world/vehicle/arms", "world/vehicle/axes",
                   "world/vehicle/rotor_R/disc", "world/vehicle/rotor_L/disc", "world/reference_path"):
        assert static[entity] == 1, entity
    # The body pose is the logged one; the load hangs at l = 0.5 m from the body origin (2.1).
    xi = np.array(_column(batches["world/vehicle"], "Transform3D:translation")).reshape(-1, 3)
    assert np.allclose(xi, log.x[:, :3], atol=1e-5)          # float32 in the recording
    load = np.array([p[0] for p in _column(batches["world/load"], "Points3D:positions")])
    assert np.allclose(np.linalg.norm(load - log.x[:, :3], axis=1), 0.5, atol=1e-5)
    thrust = np.array([v[0] for v in _column(batches["world/vehicle/rotor_R/thrust"], "Arrows3D:vectors")])
    assert np.allclose(thrust[:, 2], 0.04 * log.u[:, 0], atol=1e-5) and np.allclose(thrust[:, :2], 0.0)
    swing = np.array(_column(batches["plots/load_swing/gamma_1"], "Scalars:scalars")).ravel()
    assert np.allclose(swing, np.degrees(log.x[:, 8]), atol=1e-9)


def test_live_recording_matches_the_replay(flight_csv, tmp_path):
    """--view-save of sim streams the same samples as view --save of its log, DGPS fixes included."""
    csv, live = flight_csv
    replay = tmp_path / "replay.rrd"
    assert cli.main(["view", str(csv), "--save", str(replay)]) == 0
    t_live, _, b_live = _rows(live)
    t_replay, _, b_replay = _rows(replay)
    for entity, n in t_replay.items():
        if entity != "events":
            assert t_live[entity] == n, entity
    for entity, col in (("world/load", "Points3D:positions"), ("world/dgps", "Points3D:positions")):
        a, b = np.array(_column(b_live[entity], col)), np.array(_column(b_replay[entity], col))
        assert a.shape == b.shape and np.allclose(a, b, atol=1e-5), entity
    events = [e[0] for e in _column(b_live["events"], "TextLog:text")]
    assert events[1:] == ["NLLS, mission, in_air, mission item 1", "NLLS, mission, in_air, mission item 2"]   # as they change


def test_redrawn_dgps_fixes_are_the_receivers(monkeypatch, tmp_path):
    """The fixes re-drawn from a log are the ones the SITL's receiver delivered in that flight."""
    from sim.runner import run_mission
    from sitl.gps import DgpsEmulator
    from flightview.sources import dgps_fixes

    seen: dict = collections.defaultdict(list)
    real = DgpsEmulator.sample

    def spy(self, t, p, v):
        out = real(self, t, p, v)
        seen[id(self)].extend((f.t_available, f.p_enu) for f in out)
        return out
    monkeypatch.setattr(DgpsEmulator, "sample", spy)
    csv = tmp_path / "f.csv"
    run_mission(MISSION, duration=SECONDS, seed=3, log_path=str(csv))
    (flown,) = seen.values()
    monkeypatch.undo()
    redrawn = dgps_fixes(read_log(csv))
    assert len(flown) == len(redrawn) == FIXES
    assert [t for t, _ in flown] == pytest.approx([t for t, _ in redrawn], abs=1e-12)
    assert np.allclose([p for _, p in flown], [p for _, p in redrawn], atol=1e-6)   # CSV's 9 digits


def _synthetic(n: int = 5, tension=None) -> FlightLog:
    x = np.zeros((n, 20))
    x[:, 2] = 10.0
    x[:, 8] = np.linspace(0.0, 0.4, n)              # gamma_1
    log = FlightLog(t=np.arange(n) * 0.01, x=x, u=np.full((n, 4), 7.8), ref_pos=x[:, :3], ref_psi=np.zeros(n),
                    dist=np.zeros((n, 3)), meta={"source": "test"})
    if tension is not None:
        log.tension = np.asarray(tension, float)
    return log


def test_slack_cable_is_drawn_sagging_and_in_another_colour(tmp_path):
    params = load_vehicle()
    log = _synthetic(tension=[3.0, 0.0, 0.5, -1.0, 2.0])
    scene = build_scene(log, params)
    assert scene.slack.tolist() == [False, True, False, True, False]
    assert len(scene.cable(0)) == 2 and len(scene.cable(1)) == CABLE_POINTS
    # A slack cable between points 0.3 m apart keeps its 0.5 m length (within 1 %) by sagging 0.186 m.
    p0, p1 = np.array([0.0, 0.0, 10.0]), np.array([0.3, 0.0, 10.0])
    c = cable_polyline(p0, p1, 0.5, slack=True, n=200)
    assert np.sum(np.linalg.norm(np.diff(c, axis=0), axis=1)) == pytest.approx(0.5, rel=0.01)
    assert 10.0 - c[:, 2].min() == pytest.approx(0.186, abs=0.002)     # measured 0.1858; margin 2 mm
    assert np.all(build_scene(_synthetic(), params).slack == False)     # noqa: E712 (no column: taut)
    pytest.importorskip("rerun")
    from flightview.rerun_view import log_flight, open_recording
    from flightview.scene import SLACK_RGB, TAUT_RGB

    rrd = tmp_path / "slack.rrd"
    rec = open_recording("slack", save=str(rrd))
    log_flight(rec, log, params)
    rec.disconnect()
    _, _, batches = _rows(rrd)
    strips = _column(batches["world/cable"], "LineStrips3D:strips")
    assert [len(s[0]) for s in strips] == [2, CABLE_POINTS, 2, CABLE_POINTS, 2]
    colors = [c[0] for c in _column(batches["world/cable"], "LineStrips3D:colors")]
    rgba = [int.from_bytes(bytes(list(TAUT_RGB) + [255]), "big"), int.from_bytes(bytes(list(SLACK_RGB) + [255]),
                                                                                 "big")]
    assert colors == [rgba[0], rgba[1], rgba[0], rgba[1], rgba[0]]


def test_animate_writes_the_expected_frames(flight_csv, tmp_path, capsys):
    from PIL import Image

    csv, _ = flight_csv
    gif = tmp_path / "f.gif"
    assert cli.main(["animate", str(csv), "-o", str(gif), "--fps", "5", "--duration", "2", "--size", "320x160"]) == 0
    with Image.open(gif) as im:
        assert im.n_frames == 10 and im.size == (320, 160)
    assert "10 frames at 5 fps" in capsys.readouterr().out
    assert cli.main(["animate", str(csv), "-o", str(tmp_path / "f.avi")]) == 2
    assert "expected .gif or .mp4" in capsys.readouterr().err


def test_mp4_without_ffmpeg_is_a_clear_error(flight_csv, tmp_path, capsys, monkeypatch):
    import shutil

    monkeypatch.setattr(shutil, "which", lambda name: None)
    csv, _ = flight_csv
    assert cli.main(["animate", str(csv), "-o", str(tmp_path / "f.mp4")]) == 2
    assert "needs ffmpeg on the PATH" in capsys.readouterr().err
    assert not (tmp_path / "f.mp4").exists()


def test_frame_rows_span_the_flight():
    from flightview.animate import frame_rows

    t = np.arange(2501) * 0.01
    rows = frame_rows(t, 48)
    assert rows[0] == 0 and rows[-1] == 2500 and np.all(np.diff(rows) > 0)


def test_view_errors_are_one_line(flight_csv, tmp_path, capsys, monkeypatch):
    csv, _ = flight_csv
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert cli.main(["view", str(csv)]) == 2
    assert "no display" in capsys.readouterr().err
    assert cli.main(["view", str(tmp_path / "none.csv")]) == 2
    assert "none.csv: no such file" in capsys.readouterr().err
    assert cli.main(["sim", MISSION, "--duration", "1", "--view"]) == 2        # refused before flying
    err = capsys.readouterr().err
    assert err.startswith("tiltrotor sim: --view: no display") and len(err.strip().splitlines()) == 1


def test_without_the_extra_commands_say_how_to_get_it(monkeypatch, capsys, tmp_path):
    import importlib.util
    import sys

    monkeypatch.setitem(sys.modules, "rerun", None)          # import rerun -> ImportError
    assert cli.main(["sim", MISSION, "--duration", "1", "--view-save", str(tmp_path / "x.rrd")]) == 2
    assert "pip install -e '.[view]'" in capsys.readouterr().err
    assert not os.path.exists(tmp_path / "x.rrd")
    from tiltrotor.demo import _view_hint

    monkeypatch.setattr(importlib.util, "find_spec", lambda name: None)
    assert "pip install -e '.[view]'" in _view_hint("demo-square.csv")
