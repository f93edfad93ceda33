"""The ground CLI driven as a user would: ``python -m ground ...`` against a fake autopilot.

The fake autopilot (``tests/fake_autopilot.py``: the real ``autopilot.gcs``
services with a fake vehicle) runs in its own process on free 127.0.0.1 UDP
ports: a ``udpin`` endpoint the CLI reaches with ``--url udpout:...`` and a
``udpout`` endpoint towards a port the CLI listens on with ``--url udpin:...``.
Every wait is bounded.
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ground.missionfile import load_mission, save_mission
from mavlink_contract.mission import items_equal, items_equal_on_wire

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = ROOT / "missions"
NAMES = ("square", "pendulum-line", "survey")
EXTS = (".plan", ".waypoints", ".yaml")
ENV = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
           MAVLINK20="1", COLUMNS="160")


def free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def ground(*argv, timeout_s: float = 20.0) -> subprocess.CompletedProcess:
    """Run ``python -m ground ARGV`` and return the finished process."""
    return subprocess.run([sys.executable, "-m", "ground", *map(str, argv)], cwd=ROOT, env=ENV,
                          capture_output=True, text=True, timeout=timeout_s)




def assert_clean_error(p, code: int, *words):
    """Exit ``code``, a one-line error naming ``words``, no traceback."""
    assert p.returncode == code, (p.returncode, p.stdout, p.stderr)
    assert "Traceback" not in p.stderr and "Traceback" not in p.stdout
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, p.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])


@pytest.fixture(scope="module")
def ap():
    """The fake autopilot; yields (url for commands, udpin url for listening verbs)."""
    inport, outport = free_port(), free_port()
    proc = subprocess.Popen(
        [sys.executable, str(ROOT / "tests" / "fake_autopilot.py"),
         "--endpoint", f"udpin:127.0.0.1:{inport}", "--endpoint", f"udpout:127.0.0.1:{outport}"],
        cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.strip() == "READY", proc.stderr.read() if proc.poll() is not None else line
        yield (f"udpout:127.0.0.1:{inport}", f"udpin:127.0.0.1:{outport}")
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)


def G(ap, *argv, **kw):
    """Run a verb against the fake autopilot (connection options after the verb)."""
    return ground(*argv, "--url", ap[0], "--timeout", "4", **kw)


# --- missions ------------------------------------------------------------------------------

@pytest.mark.parametrize("name", NAMES)
def test_upload_download_every_format(ap, tmp_path, name):
    for ext in EXTS:
        src = MISSIONS / f"{name}{ext}"
        p = G(ap, "mission", "upload", src)
        assert p.returncode == 0, p.stderr
        assert "MISSION_ACK: accepted" in p.stdout
        want = load_mission(src)
        assert f"{len(want.items)}/{len(want.items)}" in p.stdout      # the progress bar ended full
        out = tmp_path / f"down-{name}{ext}"
        p = G(ap, "mission", "download", out)
        assert p.returncode == 0, p.stderr
        got = load_mission(out)
        assert len(got.items) == len(want.items)
        for a, b in zip(want.items, got.items):
            assert items_equal_on_wire(a, b), (src, a, b)
        assert got.home is not None          # from HOME_POSITION


def test_download_prints_table_clear_and_current(ap):
    assert G(ap, "mission", "upload", MISSIONS / "square.yaml").returncode == 0
    p = G(ap, "mission", "current", 2)
    assert p.returncode == 0 and "COMMAND_ACK DO_SET_MISSION_CURRENT: accepted" in p.stdout
    p = G(ap, "mission", "current", 99)
    assert p.returncode == 1 and "failed" in p.stdout
    p = G(ap, "mission", "download")
    assert p.returncode == 0 and "WAYPOINT" in p.stdout and "CHANGE_SPEED" in p.stdout
    p = G(ap, "mission", "clear")
    assert p.returncode == 0 and "MISSION_ACK: accepted" in p.stdout
    p = G(ap, "start")
    assert p.returncode == 1 and "denied" in p.stdout and "no mission" in p.stdout


def test_round_trip_plan_yaml_wpl_plan(tmp_path):
    for name in NAMES:
        a, b, c, d = (tmp_path / f"{name}{e}" for e in (".plan", ".yaml", ".waypoints", ".2.plan"))
        save_mission(load_mission(MISSIONS / f"{name}.plan"), a)
        for src, dst in ((a, b), (b, c), (c, d)):
            p = ground("mission", "convert", src, dst)
            assert p.returncode == 0, p.stderr
        first, last = load_mission(a), load_mission(d)
        assert len(first.items) == len(last.items) and first.home == last.home
        assert all(items_equal(x, y) for x, y in zip(first.items, last.items))


def test_mission_show_offline():
    p = ground("mission", "show", MISSIONS / "pendulum-line.waypoints")
    assert p.returncode == 0, p.stderr
    n = len(load_mission(MISSIONS / "pendulum-line.waypoints").items)
    assert f"wpl, {n} items" in p.stdout and "WAYPOINT" in p.stdout


def test_bad_mission_files_exit_2_nothing_sent(ap, tmp_path):
    wpl = tmp_path / "bad.waypoints"
    wpl.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t0\t0\t0\t1\n"
                   "1\t0\t3\t16\t0\t0\t0\t0\t95.0\t-43.9\t10\t1\n")
    p = G(ap, "mission", "upload", wpl)
    assert_clean_error(p, 2, str(wpl), "line 3", "latitude")
    assert "MISSION_ACK" not in p.stdout
    junk = tmp_path / "mission.xyz"
    junk.write_text("hello\n")
    assert_clean_error(G(ap, "mission", "upload", junk), 2, str(junk), "unknown format")
    bad_yaml = tmp_path / "m.yaml"
    bad_yaml.write_text("items:\n  - {command: WAYPOINT, lat: 1, lon: 2}\n  - [oops\n")
    assert_clean_error(ground("mission", "show", bad_yaml), 2, str(bad_yaml), "line")
    assert_clean_error(ground("mission", "show", tmp_path / "missing.plan"), 2, "missing.plan")
    # The autopilot still has the mission uploaded before (nothing was sent).
    assert G(ap, "mission", "upload", MISSIONS / "square.plan").returncode == 0
    p = G(ap, "mission", "upload", wpl)
    p = G(ap, "mission", "download", tmp_path / "after.yaml")
    assert len(load_mission(tmp_path / "after.yaml").items) == len(load_mission(MISSIONS / "square.plan").items)


# --- modes and commands --------------------------------------------------------------------------

def test_mode_changes_heartbeat(ap):
    p = ground("mode", "RTL", "--url", ap[0], "--timeout", "4")
    assert p.returncode == 0, p.stderr
    assert "COMMAND_ACK DO_SET_MODE: accepted" in p.stdout and "HEARTBEAT: mode RTL" in p.stdout
    p = ground("--url", ap[0], "mode", "loiter")        # options before the verb, any case, PX4's word
    assert p.returncode == 0 and "HEARTBEAT: mode HOLD" in p.stdout
    p = ground("watch", "--once", "--url", ap[1], "--timeout", "4")
    assert p.returncode == 0 and "HOLD" in p.stdout
    assert_clean_error(G(ap, "mode", "TURBO"), 2, "unknown mode", "TURBO")


def test_law_and_mode_law_set_ctl_law(ap):
    p = G(ap, "law", "PENDULUM")
    assert p.returncode == 0 and "law NLLS -> PENDULUM (accepted)" in p.stdout, p.stdout + p.stderr
    p = G(ap, "mode", "hinf")                            # a law's name: the law, as users know it
    assert p.returncode == 0 and "law PENDULUM -> HINF (accepted)" in p.stdout
    p = G(ap, "param", "get", "CTL_LAW")
    assert p.returncode == 0 and "CTL_LAW = 5" in p.stdout
    p = G(ap, "law", "9")                                 # out of the parameter's range
    assert p.returncode == 1 and "refused" in p.stdout and "still HINF" in p.stdout
    assert_clean_error(G(ap, "law", "TURBO"), 2, "unknown law", "TURBO")


def test_takeoff_land_pause_continue_print_ack(ap):
    for verb, cmd in ((("takeoff", "4"), "NAV_TAKEOFF"), (("land",), "NAV_LAND"), (("pause",), "DO_PAUSE_CONTINUE"),
                      (("continue",), "DO_PAUSE_CONTINUE"), (("takeoff",), "NAV_TAKEOFF")):
        p = G(ap, *verb)
        assert p.returncode == 0 and f"COMMAND_ACK {cmd}: accepted" in p.stdout, (verb, p.stdout + p.stderr)
    assert_clean_error(G(ap, "takeoff", "-3"), 2, "takeoff", "-3")


def test_commands_print_ack(ap):
    for verb, cmd in (("arm", "COMPONENT_ARM_DISARM"), ("disarm", "COMPONENT_ARM_DISARM"),
                      ("hold", "NAV_LOITER_UNLIM"), ("rtl", "NAV_RETURN_TO_LAUNCH")):
        p = G(ap, verb)
        assert p.returncode == 0, p.stderr
        assert f"COMMAND_ACK {cmd}: accepted" in p.stdout
    p = G(ap, "goto", "-19.8695", "-43.9655", "12", "--relative")
    assert p.returncode == 0 and "COMMAND_ACK DO_REPOSITION: accepted" in p.stdout
    assert_clean_error(G(ap, "goto", "-19.8", "-190", "10"), 2, "longitude", "-190")
    assert_clean_error(G(ap, "goto", "north", "-43.9", "10"), 2, "latitude", "not a number")


# --- parameters -----------------------------------------------------------------------------------

def test_param_set_get_and_refusals(ap):
    p = G(ap, "param", "set", "NAV_ACC_RAD", "0.35")
    assert p.returncode == 0 and "(accepted)" in p.stdout, p.stdout + p.stderr
    p = G(ap, "param", "get", "NAV_ACC_RAD")
    assert p.returncode == 0 and "NAV_ACC_RAD = 0.35" in p.stdout
    p = G(ap, "param", "set", "NAV_SPEED", "70")              # out of range
    assert p.returncode == 1 and "refused" in p.stdout and "outside" in p.stdout
    p = G(ap, "param", "set", "NAV_SPEED", "7.5")             # the setter refuses it
    assert p.returncode == 1 and "refused" in p.stdout and "rejected" in p.stdout
    assert_clean_error(G(ap, "param", "set", "NAV_SPEED", "fast"), 2, "not a number", "fast")
    assert_clean_error(G(ap, "param", "set", "NO_SUCH", "1"), 2, "unknown parameter", "NO_SUCH")
    assert_clean_error(G(ap, "param", "get", "NO_SUCH"), 2, "unknown parameter")
    p = G(ap, "param", "list", "ctl_k0*")
    assert p.returncode == 0 and "CTL_K09" in p.stdout and "NAV_SPEED" not in p.stdout
    assert "10 of 16 parameters" in p.stdout


def test_param_save_load(ap, tmp_path):
    f = tmp_path / "params.yaml"
    p = G(ap, "param", "save", f)
    assert p.returncode == 0 and "saved 16 parameters" in p.stdout
    text = f.read_text()
    assert "LOAD_LEN: 1.0" in text
    f.write_text(text.replace("LOAD_LEN: 1.0", "LOAD_LEN: 1.5").replace("CTL_K03: 3.0", "CTL_K03: 500"))
    p = G(ap, "param", "load", f)
    assert p.returncode == 1, p.stdout + p.stderr          # CTL_K03 = 500 is out of range
    assert "LOAD_LEN" in p.stdout and "1.5" in p.stdout and "refused" in p.stdout
    assert G(ap, "param", "get", "LOAD_LEN").stdout.strip().endswith("1.5")
    bad = tmp_path / "bad.yaml"
    bad.write_text("LOAD_LEN: 1.2\nNAV_SPEED: quick\n")
    assert_clean_error(G(ap, "param", "load", bad), 2, str(bad), "line 2", "NAV_SPEED", "not a number")
    unknown = tmp_path / "unknown.yaml"
    unknown.write_text("LOAD_LEN: 1.2\nWHAT: 3\n")
    assert_clean_error(G(ap, "param", "load", unknown), 2, "line 2", "unknown parameter WHAT")
    assert G(ap, "param", "get", "LOAD_LEN").stdout.strip().endswith("1.5")   # nothing written


# --- telemetry --------------------------------------------------------------------------------------

def test_watch_once_shows_every_field(ap):
    p = ground("watch", "--once", "--url", ap[1], "--timeout", "4")
    assert p.returncode == 0, p.stderr
    for label in ("Mode", "Armed", "Position NED", "Reference NED", "Tracking error", "Load swing",
                  "Rotor tilt", "Inputs", "Estimator bound", "GPS", "Link", "Loop jitter"):
        assert label in p.stdout, label
    assert "γ1" in p.stdout and "3D, 12 sats" in p.stdout and "|e|" in p.stdout
    assert "0.080 m" in p.stdout and "0.40 ms" in p.stdout


def test_watch_duration_quits(ap):
    t0 = time.monotonic()
    p = ground("watch", "--duration", "1.5", "--url", ap[0], "--timeout", "4")
    assert p.returncode == 0, p.stderr
    assert time.monotonic() - t0 < 8 and "Tracking error" in p.stdout


def test_record_and_plot(ap, tmp_path):
    tlog, png = tmp_path / "flight.tlog", tmp_path / "flight.png"
    p = ground("record", tlog, "--duration", "3", "--url", ap[1], "--timeout", "4")
    assert p.returncode == 0, p.stderr
    assert tlog.stat().st_size > 1000
    from pymavlink import mavutil
    conn = mavutil.mavlink_connection(str(tlog), dialect="all")
    kinds = set()
    while (m := conn.recv_match()) is not None:
        kinds.add(m.get_type())
    conn.close()
    assert {"HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED", "NAMED_VALUE_FLOAT",
            "POSITION_TARGET_LOCAL_NED"} <= kinds
    p = ground("plot", tlog, "-o", png)
    assert p.returncode == 0, p.stderr
    for panel in ("Path: flown vs reference", "Tracking error", "Body attitude", "Rotor tilt",
                  "Load swing", "Inputs"):
        assert panel in p.stdout, panel
    import matplotlib.image as mpimg
    img = mpimg.imread(png)
    assert img.shape[0] > 500 and img[..., :3].std() > 0.05       # not blank
    assert_clean_error(ground("plot", tmp_path / "none.tlog", "-o", png), 2, "none.tlog")


# --- no autopilot, argument errors, registration -------------------------------------------------------

def test_no_autopilot_times_out_cleanly(tmp_path):
    port = free_port()
    for argv in (("arm",), ("mission", "upload", MISSIONS / "square.plan"), ("param", "list"),
                 ("record", tmp_path / "x.tlog", "--duration", "1")):
        t0 = time.monotonic()
        p = ground(*argv, "--url", f"udpin:127.0.0.1:{port}", "--timeout", "0.6")
        assert time.monotonic() - t0 < 6
        assert_clean_error(p, 1, "no HEARTBEAT", "0.6 s")
    assert not (tmp_path / "x.tlog").exists()


def test_bad_options_exit_2():
    p = ground("arm", "--timeout", "-3")
    assert p.returncode == 2 and "Traceback" not in p.stderr
    p = ground("arm", "--url", "carrier-pigeon")
    assert p.returncode == 2 and "Traceback" not in p.stderr


def test_registers_as_subcommand_and_imports_no_autopilot():
    from ground import cli
    top = argparse.ArgumentParser(prog="tiltrotor")
    sub = top.add_subparsers(dest="command")
    cli.add_arguments(sub.add_parser("ground"))
    args = top.parse_args(["ground", "mission", "show", str(MISSIONS / "square.yaml"),
                           "--timeout", "2"])
    assert args.timeout == 2.0 and args.url == "udpin:0.0.0.0:14550"
    assert cli.run(args) == 0
    code = ("import sys, ground.cli, ground.client, ground.dashboard, ground.record; "
            "bad = [m for m in sys.modules if m.split('.')[0] in ('autopilot', 'sitl', 'sim')]; "
            "print(bad); sys.exit(1 if bad else 0)")
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=ENV, capture_output=True,
                       text=True, timeout=20)
    assert p.returncode == 0, p.stdout + p.stderr


def test_a_long_statustext_arrives_whole():
    """The autopilot chunks a reason beyond 50 characters (STATUSTEXT id, chunk_seq); the client joins them."""
    from pymavlink.dialects.v20 import all as mavlink

    from autopilot.gcs.services import statustext_msgs
    from ground.client import Client

    c = Client("udpin:127.0.0.1:0")
    text = "PARAM refused: CTL_LAW: rejected (PENDULUM cannot fly on the ground)"
    for m in statustext_msgs(mavlink.MAV_SEVERITY_WARNING, text, chunk_id=7) + \
            statustext_msgs(mavlink.MAV_SEVERITY_INFO, "short one"):
        c._statustext(m)
    assert [t for _, _, t in c.statustexts] == [text, "short one"]
