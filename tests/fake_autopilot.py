"""A stand-in autopilot for the ground-CLI tests: GcsServices + a fake vehicle on UDP.

Run as a script; it serves MAVLink on the given endpoints at 100 Hz until
killed (SIGTERM/SIGINT), after printing ``READY`` on stdout::

    python tests/fake_autopilot.py --endpoint udpin:127.0.0.1:PORT [--endpoint udpout:...]

The vehicle flies a slow circle, swings its load and streams the named values
the real autopilot will send (gamma1, gamma2, alphaR, alphaL, fR, fL, tauR,
tauL, est_sigma, jitter_ms) plus POSITION_TARGET_LOCAL_NED, so that the
dashboard, the recorder and the plot have something to show.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from pymavlink.dialects.v20 import all as mavlink  # noqa: E402

from autopilot.gcs import GcsLink, GcsServices, ParamRegistry, Telemetry  # noqa: E402
from mavlink_contract import frames, modes  # noqa: E402
from mavlink_contract.geodesy import Home  # noqa: E402

HOME = Home()
RADIUS_M, OMEGA = 2.0, 0.5


class FakeVehicle:
    """Answers like a well-behaved autopilot; state changes are visible in telemetry."""

    def __init__(self):
        self.t0 = time.monotonic()
        self.mode = int(modes.FlightMode.HOLD)
        self.armed = False
        self.mission: tuple = ()
        self.current = 0
        self.target = None
        self.takeoff_altitude = None

    def get_mode(self):
        return self.mode

    def set_mode(self, custom_mode):
        self.mode = int(custom_mode)
        return True

    def arm(self, force):
        self.armed = True
        return True

    def disarm(self, force):
        self.armed = False
        return True

    def takeoff(self, altitude_m):
        self.takeoff_altitude = altitude_m
        self.mode = int(modes.FlightMode.TAKEOFF)
        return True

    def land(self, lat_deg, lon_deg):
        self.mode = int(modes.FlightMode.LAND)
        return True

    def pause_continue(self, resume):
        self.mode = int(modes.FlightMode.MISSION if resume else modes.FlightMode.HOLD)
        return True

    def start_mission(self, first, last):
        self.mode = int(modes.FlightMode.MISSION)
        return True

    def hold(self):
        self.mode = int(modes.FlightMode.HOLD)
        return True

    def return_to_launch(self):
        self.mode = int(modes.FlightMode.RTL)
        return True

    def reposition(self, lat_deg, lon_deg, alt_m, ground_speed_m_s):
        self.target = (lat_deg, lon_deg, alt_m)
        self.mode = int(modes.FlightMode.HOLD)
        return True

    def set_mission(self, items):
        self.mission = items

    def set_mission_current(self, seq):
        self.current = seq
        return True

    def state(self, t: float):
        """Position and reference (ENU, m) at time ``t``."""
        a = OMEGA * t
        ref = (RADIUS_M * math.cos(a), RADIUS_M * math.sin(a), 10.0)
        pos = (ref[0] + 0.1 * math.sin(3 * a), ref[1] - 0.05, 10.0 + 0.05 * math.cos(a))
        return pos, ref

    def telemetry(self):
        t = time.monotonic() - self.t0
        pos, _ = self.state(t)
        a = OMEGA * t
        vel = (-RADIUS_M * OMEGA * math.sin(a), RADIUS_M * OMEGA * math.cos(a), 0.0)
        return Telemetry(
            time_boot_s=t, armed=self.armed, mode=self.mode, landed_state=int(modes.LandedState.IN_AIR), home=HOME,
            p_enu=pos, v_enu=vel, euler=(0.02 * math.sin(t), 0.03 * math.cos(t), a + math.pi / 2),
            rates_flu=(0.02 * math.cos(t), -0.03 * math.sin(t), OMEGA), airspeed_m_s=1.0,
            throttle_pct=47.0, battery_voltage_v=12.6, battery_current_a=8.0,
            battery_remaining_pct=80,
            gps_raw=dict(time_usec=int(t * 1e6), fix_type=3, lat=-198690000, lon=-439650000,
                         alt=810000, eph=80, epv=120, vel=100, cog=0, satellites_visible=12),
            servo_pwm_us=(1500, 1510, 1490, 1500),
            named_values={"gamma1": 0.05 * math.sin(2 * t), "gamma2": 0.03 * math.cos(2 * t),
                          "alphaR": 0.02 * math.sin(t), "alphaL": -0.02 * math.sin(t),
                          "fR": 8.5 + 0.2 * math.sin(t), "fL": 8.4 - 0.2 * math.sin(t),
                          "tauR": 0.01, "tauL": -0.01, "est_sigma": 0.08, "jitter_ms": 0.4})


def make_params() -> ParamRegistry:
    """A few parameters; NAV_SPEED has a setter that refuses exactly 7.5 m/s."""
    reg = ParamRegistry()
    reg.add("NAV_SPEED", 0.5, 0.1, 8.0, "cruise speed m/s",
            setter=lambda v: v != 7.5)
    reg.add("NAV_ACC_RAD", 0.2, 0.01, 10.0, "waypoint acceptance radius m")
    reg.add("LOAD_LEN", 1.0, 0.1, 5.0, "cable length m")
    reg.add("CTL_LAW", 2.0, 1.0, 6.0, "control law: 1 NLPT, 2 NLLS, 3 PENDULUM, 4 DSTABLE, 5 HINF, 6 NLSD",
            setter=lambda v: v == int(v))
    for i in range(12):
        reg.add(f"CTL_K{i:02d}", float(i), -100.0, 100.0, f"gain {i}")
    return reg


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--endpoint", action="append", required=True)
    ap.add_argument("--sysid", type=int, default=1)
    ap.add_argument("--no-target", action="store_true", help="do not send POSITION_TARGET_LOCAL_NED")
    args = ap.parse_args(argv)

    vehicle = FakeVehicle()
    link = GcsLink(args.endpoint, sysid=args.sysid)
    services = GcsServices(link, vehicle, make_params(), sysid=args.sysid,
                           rates_hz={"NAMED_VALUE_FLOAT": 5.0})
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    print("READY", flush=True)
    next_target = 0.0
    while not stop:
        now = time.monotonic()
        services.update(now)
        if not args.no_target and now >= next_target:
            next_target = now + 0.2
            t = now - vehicle.t0
            _, ref = vehicle.state(t)
            n, e, d = frames.enu_to_ned(ref)
            link.send(mavlink.MAVLink_position_target_local_ned_message(
                int(t * 1000), mavlink.MAV_FRAME_LOCAL_NED, 0b0000_1101_1111_1000,
                float(n), float(e), float(d), 0, 0, 0, 0, 0, 0, 0, 0))
        time.sleep(max(0.0, 0.01 - (time.monotonic() - now)))
    link.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
