"""The flight cycle of the autopilot core, offline (no sockets): pre-arm, take-off, mission, pause, RTL, landing,
auto-disarm, failsafes, and the control law as a choice that survives mode changes.

The vehicle is the SITL's (cable, ground contact, landed spawn), the autopilot the real core, one control period
at a time as the lockstep pair (:func:`sim.runner.control_period`). Touchdown is what the autopilot detects from
its estimate; the SITL's contact is only used to check it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot import flight_phases as phases
from autopilot.config import load_autopilot_config
from mavlink_contract.modes import FlightMode, LandedState, Law
from sim.runner import FlightPlan, build_flight, control_period, draw_plant, plan_config

pytestmark = pytest.mark.timeout(300)


class Drive:
    """Fly the pair's two ends period by period; record flight modes, landed states and events."""

    def __init__(self, *overrides, law="NLLS"):
        conf = plan_config(list(overrides), **{"autopilot.law": law, "autopilot.estimator": "lkfui"})
        self.flight = build_flight(FlightPlan(config=conf, true_params=draw_plant(conf, 0), seed=0, law=None))
        self.v, self.ap = self.flight.sitl.v, self.flight.autopilot.ap
        self.said: list[tuple[float, str]] = []
        self.ap.say = lambda severity, text: self.said.append((round(self.v.t, 2), text))
        self.modes: list[tuple[float, str, str]] = []
        self.max_tilt_deg = 0.0

    def step(self) -> None:
        u = control_period(self.flight)
        assert u is not None
        ap = self.ap
        state = (ap.flight_mode.name, ap.landed_state.name)
        if not self.modes or self.modes[-1][1:] != state:
            self.modes.append((round(self.v.t, 2), *state))
        self.flight.sitl.advance(u)
        assert not self.v.crashed(), self.v.crash_reason
        self.max_tilt_deg = max(self.max_tilt_deg, math.degrees(max(abs(self.v.state.x[3]), abs(self.v.state.x[4]))))

    def until(self, condition, limit_s: float) -> float:
        """Step until ``condition()``; returns the sim time (fails after ``limit_s`` more seconds)."""
        end = self.v.t + limit_s
        while not condition():
            assert self.v.t < end, f"not within {limit_s} s: modes {self.modes[-4:]}, said {self.said[-4:]}"
            self.step()
        return self.v.t

    def run(self, seconds: float) -> None:
        end = self.v.t + seconds
        while self.v.t < end - 1e-9:
            self.step()

    def sequence(self) -> list[tuple[str, str]]:
        return [(m, s) for _, m, s in self.modes]


@pytest.fixture(scope="module")
def cycle():
    """Arm on the pre-arm checks, take off to 3 m, a 2 m mission, paused and continued, RTL at 4 m, landing."""
    from mavlink_contract.geodesy import enu_to_geodetic
    from mavlink_contract.mission import MissionItem

    d = Drive("autopilot.rtl_altitude_m=4")
    ap, v = d.ap, d.v
    out = {"refused_before_frame": ap.arm(False), "said_before": list(d.said)}
    d.step()
    out["prearm_at_first_frame"] = ap.prearm_failures()
    out["disarm_on_ground_ok"] = ap.disarm(False)
    assert ap.arm(False) and ap.takeoff(3.0)
    out["t_takeoff"] = v.t
    out["pause_ref_z"] = []
    d.until(lambda: isinstance(ap.phase, phases.TakeoffPhase) and ap.phase.stage == "settle", 10.0)
    out["pause"] = (v.t, float(ap.ref.pos[2]))
    out["t_hold"] = d.until(lambda: ap.flight_mode == FlightMode.HOLD, 30.0)
    d.run(1.0)
    out["hold_z"] = float(v.state.x[2])
    out["disarm_in_flight"] = ap.disarm(False)
    lat, lon, _ = enu_to_geodetic(2.0, 0.0, 0.0, ap.home)
    lat0, lon0, _ = enu_to_geodetic(0.0, 0.0, 0.0, ap.home)
    ap.set_mission(tuple(MissionItem.from_degrees(i, 16, float(a), float(o), 3.0, frame=3, param2=0.3)
                         for i, (a, o) in enumerate(((lat, lon), (lat0, lon0)))))
    assert ap.start_mission(0, 1)
    d.run(2.0)
    out["pause_ok"] = ap.pause_continue(False)
    d.run(0.05)
    out["paused_mode"] = ap.flight_mode
    paused_at = v.state.x[:2].copy()
    d.run(2.0)
    out["paused_drift_m"] = float(np.linalg.norm(v.state.x[:2] - paused_at))
    out["continue_ok"] = ap.pause_continue(True)
    d.run(0.05)
    out["continued_mode"] = ap.flight_mode
    out["law_before"] = ap.law_number
    out["t_mission_done"] = d.until(lambda: ap.flight_mode == FlightMode.HOLD, 40.0)
    out["law_after_modes"] = ap.law_number
    assert ap.return_to_launch()
    d.until(lambda: ap.landed_state == LandedState.LANDING, 40.0)
    out["landing_start"] = v.t
    out["t_landed"] = d.until(lambda: ap.landed_state == LandedState.ON_GROUND, 40.0)
    out["sitl_touchdown"] = next((tk for tk, _ in v.landings if tk > out["t_takeoff"] + 2.0), math.nan)
    out["touchdown_speeds"] = [s for tk, s in v.touchdowns if tk > out["landing_start"]]
    out["t_disarmed"] = d.until(lambda: not ap.armed, 5.0)
    d.run(0.5)
    out["end_mode"] = ap.flight_mode
    out["landing_error_true_m"] = float(np.hypot(*v.state.x[:2]))
    out["landing_error_estimate_m"] = ap.touchdown["error_m"]
    out["drive"] = d
    return out


def test_arming_waits_for_the_first_frame_and_the_checks_pass_on_the_ground(cycle):
    assert cycle["refused_before_frame"] is False
    assert any("PREARM: no sensor frame yet" in text for _, text in cycle["said_before"])
    assert cycle["prearm_at_first_frame"] == []
    assert cycle["disarm_on_ground_ok"] is True


def test_takeoff_pauses_at_the_load_clear_height_then_holds_at_the_altitude(cycle):
    d = cycle["drive"]
    t_pause, z_pause = cycle["pause"]
    assert z_pause == pytest.approx(d.ap.phase_context.clear_height, abs=1e-6) == pytest.approx(1.15)
    # 1.0 m at 0.5 m/s with 0.5 s ramps: 2.5 s after the command (measured 2.51 s)
    assert t_pause - cycle["t_takeoff"] == pytest.approx(2.5, abs=0.1)
    # settled >= 1 s at the pause, then 1.85 m more: HOLD within 9 s of the take-off (measured 7.4 s)
    assert 6.0 < cycle["t_hold"] - cycle["t_takeoff"] < 9.0
    assert cycle["hold_z"] == pytest.approx(3.0, abs=0.1)       # measured 3.00-3.03


def test_the_mode_sequence_of_a_cycle(cycle):
    seq = cycle["drive"].sequence()
    dedup = [s for i, s in enumerate(seq) if i == 0 or s != seq[i - 1]]
    assert dedup == [("STANDBY", "ON_GROUND"), ("TAKEOFF", "TAKEOFF"), ("HOLD", "IN_AIR"), ("MISSION", "IN_AIR"),
                     ("HOLD", "IN_AIR"), ("MISSION", "IN_AIR"), ("HOLD", "IN_AIR"), ("RTL", "IN_AIR"),
                     ("RTL", "LANDING"), ("RTL", "ON_GROUND"), ("STANDBY", "ON_GROUND")]


def test_disarm_in_flight_is_refused_without_force(cycle):
    assert cycle["disarm_in_flight"] is False
    assert any("disarm refused in flight" in text for _, text in cycle["drive"].said)


def test_pause_holds_and_continue_resumes_the_mission(cycle):
    assert cycle["pause_ok"] and cycle["paused_mode"] == FlightMode.HOLD
    assert cycle["paused_drift_m"] < 0.25             # paused at 0.5 m/s: it stops within 0.18 m (measured)
    assert cycle["continue_ok"] and cycle["continued_mode"] == FlightMode.MISSION


def test_the_law_survives_mode_changes(cycle):
    assert cycle["law_before"] == cycle["law_after_modes"] == Law.NLLS


def test_landing_is_detected_from_the_estimate_soon_after_the_gear_touches(cycle):
    lag = cycle["t_landed"] - cycle["sitl_touchdown"]
    assert 1.0 <= lag < 2.5                    # the detector's 1 s plus the settling (measured 1.5 s)
    assert max(cycle["touchdown_speeds"]) < 0.85   # crawl 0.2 m/s; fastest gear point (rotation too) 0.39-0.68 m/s measured
    assert cycle["landing_error_true_m"] < 0.15    # measured 0.05 m
    assert cycle["landing_error_estimate_m"] < 0.15
    assert cycle["t_disarmed"] - cycle["t_landed"] == pytest.approx(2.0, abs=0.02)    # DISARM_LAND_S
    assert cycle["end_mode"] == FlightMode.STANDBY
    assert cycle["drive"].max_tilt_deg < 15.0


def test_pendulum_is_refused_on_the_ground_with_a_reason():
    d = Drive(law="NLLS")
    d.step()
    ap = d.ap
    assert ap.set_law(int(Law.PENDULUM)) == "PENDULUM cannot fly on the ground" and ap.law_number == Law.NLLS
    assert ap.set_law(int(Law.NLPT)) == "" and ap.law_name == "nlpt"
    d2 = Drive(law="PENDULUM")
    d2.step()
    assert "PENDULUM cannot fly on the ground" in d2.ap.prearm_failures()
    assert d2.ap.arm(False) is False


def test_prearm_reasons():
    cfg = load_autopilot_config()
    base = dict(have_frame=True, fix_age_s=0.05, gps_required=True, sigma_m=0.04, euler=np.zeros(3),
                rates=np.zeros(3), on_ground=True, law_problem="", cfg=cfg)
    assert phases.prearm_failures(**base) == []
    assert phases.prearm_failures(**{**base, "fix_age_s": None}) == ["no DGPS fix"]
    assert phases.prearm_failures(**{**base, "fix_age_s": 3.0}) == ["DGPS fix 3.0 s old"]
    assert phases.prearm_failures(**{**base, "sigma_m": 0.5}) == ["estimate not converged (0.50 m)"]
    assert phases.prearm_failures(**{**base, "euler": np.array([0.0, math.radians(20), 0.0])}) == ["tilted 20 deg"]
    assert phases.prearm_failures(**{**base, "on_ground": False}) == ["not landed"]
    assert phases.prearm_failures(**{**base, "gps_required": False, "fix_age_s": None, "sigma_m": math.nan}) == []


def test_armed_on_the_ground_without_a_takeoff_disarms_after_the_preflight_time():
    d = Drive("autopilot.disarm_preflight_s=1.5")
    d.step()
    assert d.ap.arm(False)
    t0 = d.v.t
    t = d.until(lambda: not d.ap.armed, 3.0)
    assert t - t0 == pytest.approx(1.5, abs=0.02)
    assert d.v.state.x[2] < 0.2                     # never left the ground: motors idle while armed


def test_gps_loss_in_the_air_holds_then_lands_and_disarms():
    """DGPS gone at 10 s for good: HOLD after 1 s, LAND after 5 s on the IMU-propagated estimate, touchdown, disarm."""
    d = Drive("gps.outages=[[10.0, 1000.0]]")
    d.step()
    assert d.ap.arm(False) and d.ap.takeoff(3.0)
    d.until(lambda: d.ap.flight_mode == FlightMode.HOLD, 20.0)
    d.until(lambda: d.ap.flight_mode == FlightMode.LAND, 10.0)
    t_land = d.v.t
    d.until(lambda: not d.ap.armed, 40.0)
    said = [text for _, text in d.said]
    assert any(text.startswith("GPS lost") and "holding" in text for text in said)
    assert any(text.startswith("GPS lost") and "landing" in text for text in said)
    assert 14.5 < t_land < 16.0                      # the 5 s of FS_GPS_LAND_S after the last fix
    assert d.v.on_ground() and not d.v.crashed() and d.max_tilt_deg < 20.0


def test_a_mission_from_the_ground_takes_off_with_its_takeoff_item_and_lands_with_its_land_item():
    """NAV_TAKEOFF (3 m) -> a waypoint 2 m east -> NAV_LAND there: the mission is the whole cycle."""
    from mavlink_contract.geodesy import enu_to_geodetic
    from mavlink_contract.mission import MissionItem

    d = Drive()
    ap = d.ap
    d.step()
    lat0, lon0, _ = enu_to_geodetic(0.0, 0.0, 0.0, ap.home)
    lat, lon, _ = enu_to_geodetic(2.0, 0.0, 0.0, ap.home)
    items = (MissionItem.from_degrees(0, 22, float(lat0), float(lon0), 3.0, frame=3),
             MissionItem.from_degrees(1, 16, float(lat), float(lon), 3.0, frame=3, param2=0.3),
             MissionItem.from_degrees(2, 21, float(lat), float(lon), 0.0, frame=3))
    ap.set_mission(items)
    assert ap.arm(False) and ap.start_mission(0, 2)
    d.until(lambda: not ap.armed, 80.0)
    seq = [s for i, s in enumerate(d.sequence()) if i == 0 or s != d.sequence()[i - 1]]
    assert seq == [("STANDBY", "ON_GROUND"), ("MISSION", "TAKEOFF"), ("MISSION", "IN_AIR"), ("MISSION", "LANDING"),
                   ("MISSION", "ON_GROUND"), ("STANDBY", "ON_GROUND")]
    x = d.v.state.x
    assert np.hypot(x[0] - 2.0, x[1]) < 0.15 and d.v.on_ground()       # landed at the item's point (measured 0.05 m)
    reached = [v for k, v in ap.events if k == "reached"]
    assert reached == [1, 2]                                               # the take-off item is the take-off


def test_ground_station_loss_in_the_air_returns_and_lands():
    d = Drive("autopilot.gcs_loss_s=2", "autopilot.rtl_altitude_m=3")
    ap = d.ap
    d.step()
    ap.gcs_silence(0.5)
    assert ap.arm(False) and ap.takeoff(3.0)
    d.until(lambda: ap.flight_mode == FlightMode.HOLD, 20.0)
    d.run(1.0)
    assert ap.flight_mode == FlightMode.HOLD
    ap.gcs_silence(2.5)                                                    # no GCS HEARTBEAT for 2.5 s
    d.run(0.05)
    assert ap.flight_mode == FlightMode.RTL and ap.failsafe == "gcs"
    assert any("ground station lost" in text for _, text in d.said)
    d.until(lambda: not ap.armed, 40.0)
    assert d.v.on_ground() and np.hypot(*d.v.state.x[:2]) < 0.15


def test_sys_status_bits_say_what_the_vehicle_has_and_whether_it_may_arm():
    from pymavlink.dialects.v20 import common as mavlink

    d = Drive()
    present, enabled, health = d.ap.sensors()
    assert not health & mavlink.MAV_SYS_STATUS_PREARM_CHECK              # no frame yet
    d.step()
    present, enabled, health = d.ap.sensors()
    have = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_GPS
            | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | mavlink.MAV_SYS_STATUS_PREARM_CHECK)
    assert present & have == have and enabled & have == have and health & have == have
    absent = (mavlink.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE | mavlink.MAV_SYS_STATUS_SENSOR_OPTICAL_FLOW
              | mavlink.MAV_SYS_STATUS_SENSOR_RC_RECEIVER | mavlink.MAV_SYS_STATUS_SENSOR_BATTERY)
    assert not present & absent
    assert not enabled & mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS       # disarmed
    t = d.ap.telemetry()
    assert t.landed_state == LandedState.ON_GROUND and t.mode == FlightMode.STANDBY
    assert math.isnan(t.battery_voltage_v) and t.battery_remaining_pct == -1   # unknown, as the spec encodes it


def test_while_the_cable_is_slack_the_law_is_told_the_load_hangs_at_rest():
    """The load lying 0.4 m aside: the slack cable reads gamma_2 = -69.6 deg. Until the cable comes taut (the
    height and the measured angle say so, flight_phases.cable_tautness) the law sees gamma_eq and no rate, and
    the take-off flies (measured: HOLD 8.9 s after the command; the largest tilt, 21.0 deg, comes after the
    lift-off, as the load swings in from the side)."""
    from autopilot.flight_phases import cable_tautness

    d = Drive("sitl.spawn_load_offset_m=[0.4, 0.0]", law="NLLS")
    ap = d.ap
    d.step()
    assert abs(np.degrees(ap.x_hat[9]) + 69.6) < 1.0
    law = ap.law()
    seen = []
    step = law.step
    law.step = lambda x, ref, model, dt: (seen.append((ap.x_hat.copy(), x.copy())), step(x, ref, model, dt))[1]
    assert ap.arm(False) and ap.takeoff(3.0)
    t0 = d.v.t
    t = d.until(lambda: ap.flight_mode == FlightMode.HOLD, 20.0)
    slack = [(est, given) for est, given in seen if cable_tautness(est[2], est[8:10], ap.model.params.l) == 0.0]
    assert len(slack) >= 15                     # 0.19 s of the climb (measured 19 periods)
    assert all(np.allclose(g[8:10], ap.phase_context.gamma_eq) and not g[18:20].any() for _, g in slack)
    taut = [(est, given) for est, given in seen if cable_tautness(est[2], est[8:10], ap.model.params.l) == 1.0]
    assert taut and all(np.array_equal(est, given) for est, given in taut)
    assert t - t0 < 11.0 and d.max_tilt_deg < 25.0
