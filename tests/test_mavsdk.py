"""The real MAVSDK 4.1.0 (``mavsdk.asyncio``, the ctypes binding of libcmavsdk) flies the real autopilot + SITL
pair (lockstep, 127.0.0.1, free ports): health and home before arming, arm + take-off, a mission, hold, RTL with
its landing and auto-disarm; and in a second flight take-off + land, with disarm refused in the air.

The MAVSDK side runs in its own process (tests/mavsdk_flight.py, which writes what it saw as JSON), so nothing
in the C library can hang or crash pytest; every await there has a time-out, the processes are stopped in a
``finally`` here.

Lockstep is enough: nothing in MAVSDK needs real time (its command, mission and heartbeat time-outs are wall
seconds, and the autopilot answers at once). The autopilot paces its telemetry streams by the wall clock, so
the driver asks MAVSDK for 10 Hz landed state and 20 Hz position (SET_MESSAGE_INTERVAL) to see short phases.
"""

import json
import math
import subprocess
import sys
import time

import pytest

from configuration.loader import load_file
from mavlink_contract.geodesy import field_home
from pair_helpers import ROOT, env, free_port, stop, tiltrotor, wait_for_text

pytest.importorskip("mavsdk.asyncio")

DRIVER_TIMEOUT_S = 280          # the driver's own waits add up to less than this (see SIM_S there)
M_PER_DEG = 111_320.0


def _fly(tmp_path, scenario: str, *args: str) -> tuple[dict, dict, float]:
    """Run the pair and the MAVSDK driver; return (driver record, SITL report, wall seconds of the driver)."""
    gcs, sitl_port = free_port(), free_port()
    ap_err, sitl_err, drv_err = tmp_path / "ap.log", tmp_path / "sitl.log", tmp_path / "mavsdk.log"
    out, report = tmp_path / "mavsdk.json", tmp_path / "sitl.json"
    ap = tiltrotor("autopilot", "--sitl-port", str(sitl_port), "--gcs", f"udpout:127.0.0.1:{gcs}",
                   stderr=open(ap_err, "w"))
    sitl = drv = None
    try:
        assert wait_for_text(ap_err, "ground stations", 30) is not None and ap.poll() is None, ap_err.read_text()
        # --duration: a bound, not the flight (the test stops the SITL); ground spawn (default). At most 15x real
        # time, as a ground station watching: MAVSDK's telemetry follows the wall clock, and the checks below
        # read positions from it (uncapped, the pair runs 30-40x and a 2 m leg falls between two samples).
        sitl = tiltrotor("sitl", "--port", str(sitl_port), "--duration", "3000", "--report-json", str(report),
                         "--set", "sitl.lockstep_speedup=15", stderr=open(sitl_err, "w"))
        assert wait_for_text(sitl_err, "listening", 30) is not None and sitl.poll() is None, sitl_err.read_text()
        t0 = time.monotonic()
        drv = subprocess.Popen([sys.executable, str(ROOT / "tests" / "mavsdk_flight.py"),
                                "--url", f"udpin://127.0.0.1:{gcs}", "--scenario", scenario, "--out", str(out),
                                *args], cwd=ROOT, env=env(), stdout=subprocess.DEVNULL, stderr=open(drv_err, "w"))
        code = drv.wait(DRIVER_TIMEOUT_S)
        wall = time.monotonic() - t0
    finally:
        for p in (drv, sitl, ap):
            if p is not None:
                stop(p)
    rec = json.loads(out.read_text())
    assert code == 0 and rec["error"] is None, _summary(rec) + "\n" + drv_err.read_text()[-3000:]
    for f in (ap_err, sitl_err):
        assert "Traceback" not in f.read_text(), f.read_text()[-3000:]
    sitl_rep = json.loads(report.read_text()) if report.exists() else {}
    print(f"\n{scenario}: driver wall {wall:.2f} s, SITL {sitl_rep.get('t_end')} simulated s in "
          f"{sitl_rep.get('wall_s', float('nan')):.2f} wall s (x{sitl_rep.get('realtime_factor', float('nan')):.1f})")
    print(_summary(rec))
    return rec, sitl_rep, wall


def _summary(rec: dict) -> str:
    keys = ("error", "modes", "landed", "armed", "progress", "statustext", "steps")
    return "\n".join(f"{k}: {json.dumps(rec.get(k))}" for k in keys)


def _changes(seq: list) -> list:
    """The values of a [[t, value], ...] record without MAVSDK's initial UNKNOWN."""
    vals = [v for _, v in seq]
    while vals and vals[0] == "UNKNOWN":
        vals.pop(0)
    return vals


def _t(seq: list, value, after: float = -1.0) -> float:
    return next(t for t, v in seq if v == value and t > after)


def _alts(rec: dict, t0: float, t1: float) -> list[float]:
    return [a[1] for a in rec["alt"] if t0 <= a[0] <= t1 and a[1] is not None]


def _dist_m(lat, lon, home) -> float:
    return math.hypot((lat - home.lat_deg) * M_PER_DEG,
                      (lon - home.lon_deg) * M_PER_DEG * math.cos(math.radians(home.lat_deg)))


def _check_preflight(rec: dict, home) -> None:
    assert rec["mavsdk_version"].startswith("v4.1.0")
    assert rec["system"]["sysid"] == 1 and rec["system"]["autopilot"] == "GENERIC"
    pre = rec["samples"]["preflight"]
    assert all(pre["health"].values()), pre["health"]          # gyro/accel/mag calibration, positions, home, armable
    assert pre["health_all_ok"] is True
    assert (pre["flight_mode"], pre["landed_state"], pre["in_air"], pre["armed"]) == ("READY", "ON_GROUND",
                                                                                       False, False)
    h = pre["home"]                      # HOME_POSITION = home of params/sensors.yaml (float32 altitude)
    assert h["latitude_deg"] == pytest.approx(home.lat_deg, abs=1e-7)
    assert h["longitude_deg"] == pytest.approx(home.lon_deg, abs=1e-7)
    assert h["absolute_altitude_m"] == pytest.approx(home.alt_m, abs=0.01)
    p = pre["position"]                  # the spawn point: at home, on the gear (0.16 m measured)
    assert _dist_m(p["latitude_deg"], p["longitude_deg"], home) < 0.3
    assert 0.0 <= p["relative_altitude_m"] < 0.4
    assert p["absolute_altitude_m"] - p["relative_altitude_m"] == pytest.approx(home.alt_m, abs=0.01)


def _check_takeoff(rec: dict, alt: float, t_hold: float, t_next: float) -> None:
    t_takeoff = _t(rec["modes"], "TAKEOFF")
    assert rec["samples"]["takeoff_altitude"]["value"] == alt
    assert rec["samples"]["after_takeoff"]["in_air"] is True
    climb = _alts(rec, t_takeoff, t_hold)
    assert max(climb) < alt + 0.3, max(climb)                   # no overshoot beyond 0.3 m
    hover = _alts(rec, t_hold, t_next)                          # HOLD after the take-off, until the next command
    assert len(hover) >= 5
    assert min(hover) > alt - 0.2 and max(hover) < alt + 0.2, (min(hover), max(hover))
    print(f"take-off to {alt} m: climb max {max(climb):.3f} m, HOLD {min(hover):.3f}..{max(hover):.3f} m "
          f"({len(hover)} samples), TAKEOFF -> HOLD {t_hold - t_takeoff:.2f} wall s")


@pytest.mark.timeout(DRIVER_TIMEOUT_S + 60)
def test_mavsdk_takeoff_mission_hold_rtl(tmp_path):
    home = field_home()
    rtl_alt = load_file("autopilot").values["rtl_altitude_m"]
    rec, _, _ = _fly(tmp_path, "full", "--alt", "5", "--leg", "2")
    _check_preflight(rec, home)

    # The ordered sequences MAVSDK reported (subscriptions in background tasks). MISSION ends in HOLD by itself
    # (the autopilot holds at the mission's end), so Action.hold is HOLD -> HOLD; RTL stays RETURN_TO_LAUNCH
    # through its landing (no LAND mode), READY after the auto-disarm.
    assert _changes(rec["modes"]) == ["READY", "TAKEOFF", "HOLD", "MISSION", "HOLD", "RETURN_TO_LAUNCH", "READY"]
    assert _changes(rec["landed"]) == ["ON_GROUND", "TAKING_OFF", "IN_AIR", "LANDING", "ON_GROUND"]
    assert [a for _, a in rec["armed"]] == [False, True, False]
    steps = {s["step"]: s["result"] for s in rec["steps"] if "step" in s}
    for name in ("set_takeoff_altitude", "arm", "takeoff", "upload_mission", "start_mission", "hold",
                 "return_to_launch", "set_rate_landed_state(10)", "set_rate_position(20)"):
        assert steps[name] == "SUCCESS", (name, steps[name])

    # Take-off to 5 m, HOLD at 5 m.
    t_hold = _t(rec["modes"], "HOLD")
    t_mission = _t(rec["modes"], "MISSION")
    _check_takeoff(rec, 5.0, t_hold, t_mission)

    # Mission: 2 waypoints (MAVSDK adds a DO_CHANGE_SPEED: 3 items on the wire), progress to 2/2, finished.
    assert any("mission of 3 items accepted" in s[2] for s in rec["statustext"])
    assert rec["progress"][0][1:] == [0, 2] and rec["progress"][-1][1:] == [2, 2]
    assert [c for _, c, _ in rec["progress"]] == sorted(c for _, c, _ in rec["progress"])
    assert rec["samples"]["mission_end"]["finished"] is True
    far = rec["samples"]["mission_max_distance_m"]["value"]
    assert 1.0 <= far <= 2.5, far                               # the 2 m leg, reached within its 1 m radius
    t_mission_end = _t(rec["modes"], "HOLD", after=t_mission)
    leg = _alts(rec, t_mission, t_mission_end)
    assert min(leg) > 4.7 and max(leg) < 5.3, (min(leg), max(leg))

    # Disarm in the air: refused, still armed.
    assert rec["samples"]["disarm_in_air"]["result"] == "COMMAND_DENIED"
    assert rec["samples"]["disarm_in_air"]["armed"] is True

    # RTL: climb to RTL_ALT, come home, land (landed_state LANDING while still in RETURN_TO_LAUNCH), disarm.
    t_rtl, t_ready = _t(rec["modes"], "RETURN_TO_LAUNCH"), _t(rec["modes"], "READY", after=t_hold)
    t_landing = _t(rec["landed"], "LANDING")
    assert t_rtl < t_landing < _t(rec["landed"], "ON_GROUND", after=t_landing) <= t_ready + 0.2
    rtl = _alts(rec, t_rtl, t_ready)
    assert rtl_alt - 0.3 < max(rtl) < rtl_alt + 0.3, max(rtl)
    # LANDING starts at the top: MAVSDK's sample of it lags a few wall ms, at ~18x real time a metre of descent
    # (measured 8.88 m once, 9.5-10 m at 11-14x)
    assert rec["samples"]["landing_starts"]["rel_alt"] > rtl_alt - 2.0
    end = rec["samples"]["after_rtl"]
    assert end["in_air"] is False and 0.0 <= end["rel_alt"] < 0.4
    assert _dist_m(end["position"]["latitude_deg"], end["position"]["longitude_deg"], home) < 0.5

    print("battery:", rec["samples"]["preflight"]["battery"], "| after RTL:", end["battery"])
    print(f"hover 5 m: {min(_alts(rec, t_hold, t_mission)):.3f}..{max(_alts(rec, t_hold, t_mission)):.3f} m; "
          f"mission leg {min(leg):.3f}..{max(leg):.3f} m, farthest {far:.3f} m; RTL max {max(rtl):.3f} m; "
          f"landed at {end['rel_alt']:.3f} m")


@pytest.mark.timeout(DRIVER_TIMEOUT_S + 60)
def test_mavsdk_takeoff_and_land_disarm_refused_in_the_air(tmp_path):
    rec, _, _ = _fly(tmp_path, "land", "--alt", "3")
    _check_preflight(rec, field_home())
    assert _changes(rec["modes"]) == ["READY", "TAKEOFF", "HOLD", "LAND", "READY"]
    assert _changes(rec["landed"]) == ["ON_GROUND", "TAKING_OFF", "IN_AIR", "LANDING", "ON_GROUND"]
    # armed, auto-disarmed 2 s after touchdown, then armed on the ground and disarmed by MAVSDK
    assert [a for _, a in rec["armed"]] == [False, True, False, True, False]
    t_hold = _t(rec["modes"], "HOLD")
    _check_takeoff(rec, 3.0, t_hold, _t(rec["modes"], "LAND"))
    steps = {s["step"]: s["result"] for s in rec["steps"] if "step" in s}
    assert steps["land"] == "SUCCESS"
    assert rec["samples"]["disarm_in_air"]["result"] == "COMMAND_DENIED"       # in HOLD at 3 m
    assert rec["samples"]["disarm_landing"]["result"] == "COMMAND_DENIED"      # descending in LAND
    assert rec["samples"]["disarm_in_air"]["armed"] and rec["samples"]["disarm_landing"]["armed"]
    assert rec["samples"]["disarm_on_ground"]["result"] == "SUCCESS"           # on the ground: accepted
    assert rec["samples"]["after_land"]["in_air"] is False and 0.0 <= rec["samples"]["after_land"]["rel_alt"] < 0.4
