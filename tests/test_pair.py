"""The flying pair: the real SITL and autopilot processes over MAVLink UDP on 127.0.0.1 (lockstep)."""

import json
import os
import random
import re
import signal
import socket
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from flightlog.log import read_log
from pair_helpers import AIR, free_port, run_tiltrotor, stop, tiltrotor, wait_for_text


@pytest.fixture(scope="module")
def square_flight(tmp_path_factory):
    log = tmp_path_factory.mktemp("pair") / "square.csv"
    out = run_tiltrotor("launch", "--mission", "missions/square.plan", "--duration", "25", "--json", "--log", str(log),
                        *AIR)
    assert out.returncode == 0, out.stdout + out.stderr
    return json.loads(out.stdout), log


def _log_body(path) -> list[str]:
    """The CSV rows of a flight log without its metadata line (which names the program that wrote it)."""
    return [line for line in path.read_text().splitlines() if not line.startswith("#")]


def test_sim_writes_the_lockstep_pairs_flight_log(square_flight, tmp_path):
    """One simulation path: `sim MISSION` and `launch --lockstep` of the same mission, seed and duration
    compute the same flight, so their logs' rows are byte-identical (state, input, reference, estimate)."""
    pair, pair_log = square_flight
    assert pair["stable"] and pair["items_reached"] == [1, 2, 3, 4, 5]
    assert pair["realtime_factor"] > 1.0
    sim_log = tmp_path / "sim.csv"
    out = run_tiltrotor("sim", "missions/square.plan", "--mode", "NLLS", "--duration", "25", "--json",
                        "--log", str(sim_log), *AIR)
    assert out.returncode == 0, out.stderr
    sim_rows, pair_rows = _log_body(sim_log), _log_body(pair_log)
    assert len(sim_rows) == len(pair_rows) == 2 + 2500      # header, rows at t = 0 .. 25 s
    assert sim_rows == pair_rows
    sim = json.loads(out.stdout)
    for axis in ("x", "y", "z"):       # the pair scores the CSV (9 digits), the runner the floats
        assert sim["mse"][axis] == pytest.approx(pair["mse"][axis], rel=1e-6)
    for g in ("g1", "g2"):             # both about the SITL plant's equilibrium
        assert sim["max_swing"][g] == pytest.approx(pair["max_swing"][g], rel=1e-5, abs=1e-6)


def test_sim_and_pair_agree_for_another_seed_and_law(tmp_path):
    a, b = tmp_path / "sim.csv", tmp_path / "pair.csv"
    sim = run_tiltrotor("sim", "missions/square.plan", "--mode", "NLPT", "--duration", "6", "--seed", "3",
                        "--log", str(a), "--json", *AIR)
    pair = run_tiltrotor("launch", "--mission", "missions/square.plan", "--mode", "NLPT", "--duration", "6",
                         "--seed", "3", "--json", "--log", str(b), *AIR)
    assert sim.returncode == 0 and pair.returncode == 0, sim.stderr + pair.stderr
    assert _log_body(a) == _log_body(b) and len(_log_body(a)) == 602


def test_sim_and_pair_fly_the_same_cycle_from_the_ground(tmp_path):
    """The default landed start, the whole cycle: armed once the pre-arm checks pass, the mission takes off (the
    load lifts off on the climb), the square, RTL, the landing sets the load down, then the vehicle, which disarms.
    The launch's commands arrive over MAVLink a few periods after the offline pilot's, so the two flights are the
    same cycle a fraction of a second apart, not row for row (that is shown for the airborne start above)."""
    a, b = tmp_path / "sim.csv", tmp_path / "pair.csv"
    sim = run_tiltrotor("sim", "missions/square.plan", "--duration", "150", "--log", str(a), "--json")
    # capped at 10x: the launch's pilot acts on wall-clock telemetry, so uncapped (30-40x) each of its wall
    # milliseconds of latency became tens of simulated ones (a disarm 3.53 s late was seen in a fresh-clone run)
    pair = run_tiltrotor("launch", "--mission", "missions/square.plan", "--duration", "150", "--json", "--log", str(b),
                         "--set", "sitl.lockstep_speedup=10")
    assert sim.returncode == 0 and pair.returncode == 0, sim.stderr + pair.stderr
    s, p = json.loads(sim.stdout)["cycle"], json.loads(pair.stdout)["cycle"]
    for c in (s, p):
        ph = c["phases_s"]
        assert list(ph) == ["armed", "mission", "takeoff", "load_liftoff", "takeoff_done", "rtl", "vehicle_touchdown",
                            "touchdown_detected", "disarmed"], ph
        assert ph["load_liftoff"] - ph["takeoff"] < 1.5               # the cable is taut 0.65 m up (measured 1.0 s)
        assert 1.0 <= ph["touchdown_detected"] - ph["vehicle_touchdown"] < 3.5    # measured 1.25-2.8 s
        assert ph["disarmed"] - ph["touchdown_detected"] == pytest.approx(2.0, abs=0.02)
        assert c["touchdown_speed_m_s"] < 0.4 and c["landing_error_m"] < 0.15     # measured 0.06-0.25, 0.05
        assert c["liftoff_swing_deg"] < 3.0                                         # measured 1.0-1.1 deg
    # the pair's arm and mission start arrive over MAVLink after the offline pilot's, by the round trips (each wall
    # second of latency is up to 10 simulated ones here); from the take-off on, the cycle is the same within the
    # mission's own MAVLink steps (measured 0.0-0.76 s at 10x; uncapped 0.0-3.53 s)
    for key in ("takeoff_done", "rtl", "vehicle_touchdown", "disarmed"):
        lag = (p["phases_s"][key] - p["phases_s"]["takeoff"]) - (s["phases_s"][key] - s["phases_s"]["takeoff"])
        assert abs(lag) < 3.5, (key, lag)
    log = read_log(a)
    taut, on_ground = log.column("taut"), log.column("on_ground")
    assert taut[0] == 0 and on_ground[0] == 1 and on_ground[-1] == 1 and taut[-1] == 0


def test_a_speed_cap_paces_the_lockstep_pair_and_changes_no_value(square_flight, tmp_path):
    """sitl.lockstep_speedup = 4: at most 4 simulated seconds per wall second (measured 3.81x over 12 s, the start
    included; uncapped 30-40x), and the rows are the uncapped flight's."""
    _, uncapped = square_flight
    capped = tmp_path / "capped.csv"
    out = run_tiltrotor("launch", "--mission", "missions/square.plan", "--duration", "12", "--json", "--log",
                        str(capped), "--set", "sitl.lockstep_speedup=4", *AIR)
    assert out.returncode == 0, out.stderr
    rtf = json.loads(out.stdout)["realtime_factor"]
    assert 2.5 < rtf <= 4.05, rtf
    a, b = _log_body(capped), _log_body(uncapped)
    assert len(a) == 2 + 1200 and a[:-1] == b[:len(a) - 1]     # the last row (t = 12 s) ends this flight only


def test_lockstep_runs_are_reproducible(square_flight, tmp_path):
    _, first = square_flight
    second = tmp_path / "again.csv"
    out = run_tiltrotor("launch", "--mission", "missions/square.plan", "--duration", "25", "--json",
                        "--log", str(second), *AIR)
    assert out.returncode == 0
    assert first.read_bytes() == second.read_bytes()


def _pair(tmp_path, duration="60", gcs=None):
    sitl_port = free_port()
    ap_err, sitl_err = tmp_path / "ap.log", tmp_path / "sitl.log"
    gcs_args = ["--gcs", gcs] if gcs else ["--gcs", f"udpout:127.0.0.1:{free_port()}"]
    ap = tiltrotor("autopilot", "--sitl-port", str(sitl_port), *gcs_args, stderr=open(ap_err, "w"))
    time.sleep(0.5)
    sitl = tiltrotor("sitl", "--port", str(sitl_port), "--duration", duration, *AIR, stderr=open(sitl_err, "w"))
    assert wait_for_text(ap_err, "autopilot:", 30) is not None
    assert wait_for_text(sitl_err, "listening", 30) is not None
    return ap, sitl, ap_err, sitl_err, sitl_port


def test_killing_the_sitl_is_reported_by_the_autopilot(tmp_path):
    ap, sitl, ap_err, sitl_err, _ = _pair(tmp_path, duration="3600")
    try:
        time.sleep(2.0)
        sitl.send_signal(signal.SIGKILL)
        sitl.wait(10)
        waited = wait_for_text(ap_err, "SITL silent", 5)
        assert waited is not None and waited < 2.0
        assert ap.poll() is None            # fails safe (stops commanding), keeps serving ground stations
    finally:
        stop(ap)
        stop(sitl)
    assert "Traceback" not in ap_err.read_text()


def test_killing_the_autopilot_is_reported_by_the_sitl(tmp_path):
    ap, sitl, ap_err, sitl_err, _ = _pair(tmp_path, duration="3600")    # still flying at 2 s (lockstep: 30-40x)
    try:
        time.sleep(2.0)
        ap.send_signal(signal.SIGKILL)
        ap.wait(10)
        t0 = time.monotonic()
        code = sitl.wait(10)
        assert time.monotonic() - t0 < 3.0
        assert code == 4
        assert "autopilot silent" in sitl_err.read_text()
    finally:
        stop(ap)
        stop(sitl)
    assert "Traceback" not in sitl_err.read_text()


def _garbage(rng: random.Random, mav) -> list[bytes]:
    good = mav.heartbeat_encode(6, 8, 0, 0, 4).pack(mav)
    att = mav.attitude_encode(5, float("nan"), 0, 0, 0, 0, 0).pack(mav)
    act = mav.hil_actuator_controls_encode(123, [float("nan")] * 16, 0, 0).pack(mav)
    out = [bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 300))) for _ in range(200)]
    out += [good[: rng.randint(1, len(good) - 1)] for _ in range(50)]           # truncated packets
    out += [good, att, act, mav.param_request_list_encode(1, 1).pack(mav)] * 20  # valid but unexpected
    corrupted = bytearray(good)
    corrupted[-1] ^= 0xFF                                                        # bad CRC
    out += [bytes(corrupted)] * 20
    return out


def test_garbage_on_both_ports_neither_crashes_nor_stalls(tmp_path):
    gcs_port = free_port()
    ap, sitl, ap_err, sitl_err, sitl_port = _pair(tmp_path, duration="20", gcs=f"udpin:127.0.0.1:{gcs_port}")
    rng = random.Random(1)
    mav = mavlink.MAVLink(None, srcSystem=77, srcComponent=1)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        time.sleep(0.5)
        packets = _garbage(rng, mav)
        for i in range(10000):                              # a flood, to both ports
            sock.sendto(packets[i % len(packets)], ("127.0.0.1", sitl_port if i % 2 else gcs_port))
        code = sitl.wait(120)                               # the flight still completes its 20 s
        assert code == 0, sitl_err.read_text()
        assert "completed at t=20.00" in sitl_err.read_text()
        assert ap.poll() is None
    finally:
        sock.close()
        stop(ap)
        stop(sitl)
    for f in (ap_err, sitl_err):
        assert "Traceback" not in f.read_text()


def test_realtime_loop_keeps_its_period(tmp_path):
    """A short real-time flight; the 60 s drift check lives in benchmarks/bench_realtime.py."""
    out = run_tiltrotor("launch", "--realtime", "--duration", "4", "--json", "--estimator", "truth", *AIR, timeout=120)
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["stable"]
    assert 0.7 < data["realtime_factor"] < 1.2
    assert data["jitter_ms"]["late_p50"] < 2.0


def _gcs(port: int):
    from pymavlink import mavutil

    os.environ["MAVLINK20"] = "1"
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190,
                                      dialect="all")
    assert conn.wait_heartbeat(timeout=30) is not None
    return conn


def test_gps_outage_holds_then_lands(tmp_path):
    """Failsafes: a DGPS outage > 1 s -> hold on the estimate and warn; > 5 s -> land on the barometer's height,
    touch down, disarm: a controlled landing, not a descent into the ground."""
    sitl_port, gcs_port = free_port(), free_port()
    ap_err, sitl_err, log = tmp_path / "ap.log", tmp_path / "sitl.log", tmp_path / "f.csv"
    ap = tiltrotor("autopilot", "--sitl-port", str(sitl_port), "--gcs", f"udpout:127.0.0.1:{gcs_port}",
                   stderr=open(ap_err, "w"))
    time.sleep(0.5)
    sitl = tiltrotor("sitl", "--port", str(sitl_port), "--duration", "45", "--log", str(log),
                     "--set", "outages=[[2.0, 45.0]]", "--set", "sitl.spawn_altitude_m=4", *AIR,
                     stderr=open(sitl_err, "w"))
    try:
        assert sitl.wait(120) == 0, sitl_err.read_text()
    finally:
        stop(ap)
        stop(sitl)
    text = ap_err.read_text()
    assert "holding on the estimate" in text and "GPS lost 5.0 s: landing" in text
    assert "landed" in text and "disarmed" in text
    from flightlog.log import read_log

    flight = read_log(log)
    z, t = flight.x[:, 2], flight.t
    assert np.all(np.abs(z[t < 7.0] - 4.0) < 0.6)           # held while predicting through the gap
    on_ground = flight.column("on_ground") > 0.5
    assert on_ground[-1] and np.all(z > 0.1)               # on its gear at the end, never below it
    assert "CRASH" not in sitl_err.read_text()


def test_crash_below_ground_is_reported_by_both(tmp_path):
    """A forced disarm in flight: the vehicle falls; z < 0 is a crash that both processes report."""
    sitl_port, gcs_port = free_port(), free_port()
    ap_err, sitl_err = tmp_path / "ap.log", tmp_path / "sitl.log"
    ap = tiltrotor("autopilot", "--sitl-port", str(sitl_port), "--gcs", f"udpout:127.0.0.1:{gcs_port}",
                   stderr=open(ap_err, "w"))
    try:
        gcs = _gcs(gcs_port)
        gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0, 0, 0, 0, 0)
        ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=10)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
        sitl = tiltrotor("sitl", "--port", str(sitl_port), "--duration", "30", *AIR, stderr=open(sitl_err, "w"))
        assert sitl.wait(60) == 3                            # SitlExit.CRASHED
        assert wait_for_text(ap_err, "CRASH", 5) is not None
    finally:
        stop(ap)
    # disarmed at 10 m: it falls and hits the ground at sqrt(2 g 10) = 14 m/s, beyond the 1.5 m/s limit
    assert re.search(r"CRASH: touchdown at 1[34]\.\d\d m/s \(limit 1\.5\)", sitl_err.read_text())


def test_signed_ground_station_link(tmp_path):
    """--signing-key signs every packet to the ground station; a bad key is a clear error."""
    from pymavlink import mavutil

    key = bytes(range(32))
    gcs_port = free_port()
    err = tmp_path / "ap.log"
    ap = tiltrotor("autopilot", "--sitl-port", str(free_port()), "--gcs", f"udpout:127.0.0.1:{gcs_port}",
                   "--signing-key", key.hex(), stderr=open(err, "w"))
    try:
        os.environ["MAVLINK20"] = "1"
        conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", dialect="all")
        conn.setup_signing(key, sign_outgoing=True)
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=30)
        assert hb is not None and hb.get_signed()
    finally:
        stop(ap)
    bad = run_tiltrotor("autopilot", "--signing-key", "abc", timeout=60)
    assert bad.returncode == 2 and "64 hexadecimal digits" in bad.stderr and "Traceback" not in bad.stderr


def test_launch_refuses_a_malformed_mission_before_starting_anything(tmp_path):
    bad = tmp_path / "bad.plan"
    bad.write_text("{ not json")
    out = run_tiltrotor("launch", "--mission", str(bad), timeout=60)
    assert out.returncode == 2
    assert str(bad) in out.stderr and "line 1" in out.stderr and "Traceback" not in out.stderr
