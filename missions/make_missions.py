#!/usr/bin/env python3
"""Generate the shipped missions in all three formats (.plan, .waypoints, .yaml).

Run from anywhere: ``python missions/make_missions.py`` (writes next to this file).

Home is the thesis's university (UFMG, Belo Horizonte): lat -19.8690,
lon -43.9650, 800 m AMSL. Waypoints are given in a local tangent plane at home,
x east, y north, z up (the simulator's ENU world frame), and converted to
latitude/longitude with a flat-earth step using the WGS-84 radii of curvature
at home::

    lat = lat0 + dN / (R_M + h)            R_M = a (1 - e^2) / (1 - e^2 sin^2 lat0)^1.5
    lon = lon0 + dE / ((R_N + h) cos lat0) R_N = a / sqrt(1 - e^2 sin^2 lat0)

with h the height of the point above the ellipsoid (home altitude + relative
altitude). Over 100 m the neglected terms are below 1 mm (they grow as d^2/R);
the degE7 storage itself quantises positions to about 1.1 cm north and 1.0 cm
east, which dominates. Altitudes are relative to home
(MAV_FRAME_GLOBAL_RELATIVE_ALT, 3); speeds are DO_CHANGE_SPEED with speed type 1
(ground speed), meant as the speed along the path.

Missions:

* ``square`` (thesis 4.4.1): 2.5 m square at 10 m relative altitude,
  DO_CHANGE_SPEED 0.5 m/s (one side, 2.5 m, in 5 s), then the start corner
  (home), 3 more corners (east, north-east, north) and back to the start.
* ``pendulum-line``: a straight line from the start point (home, 10 m relative)
  3 m along x, y and z at 0.05 m/s per axis, i.e. DO_CHANGE_SPEED
  0.05 * sqrt(3) = 0.0866 m/s then one waypoint at (3, 3, 13). The vehicle is
  assumed to be hovering at the start point (it spawns airborne there).
* ``survey``: lawn-mower over a 20 m (east) x 10 m (north) area from home at
  10 m relative altitude, 6 lanes 2 m apart = 12 waypoints at 1 m/s, a 5 s
  hold at the first waypoint, then RETURN_TO_LAUNCH.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from ground.missionfile import Home, Mission, save_mission  # noqa: E402
from mavlink_contract.mission import MissionItem  # noqa: E402

HOME = Home(-19.8690, -43.9650, 800.0)
WGS84_A = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)


def local_to_geodetic(x_east: float, y_north: float, z_up: float, home: Home = HOME):
    """Flat-earth ENU offset (m) from home -> (lat deg, lon deg, relative alt m)."""
    phi = math.radians(home.lat)
    s2 = math.sin(phi) ** 2
    r_m = WGS84_A * (1.0 - WGS84_E2) / (1.0 - WGS84_E2 * s2) ** 1.5  # meridian
    r_n = WGS84_A / math.sqrt(1.0 - WGS84_E2 * s2)                   # prime vertical
    h = home.alt + z_up
    lat = home.lat + math.degrees(y_north / (r_m + h))
    lon = home.lon + math.degrees(x_east / ((r_n + h) * math.cos(phi)))
    return lat, lon, z_up


def _build(spec: list) -> list[MissionItem]:
    items = []
    for entry in spec:
        kind = entry[0]
        seq = len(items)
        if kind == "speed":
            items.append(MissionItem.change_speed(seq, entry[1]))
        elif kind == "wp":
            (x, y, z), opts = entry[1], entry[2] if len(entry) > 2 else {}
            lat, lon, alt = local_to_geodetic(x, y, z)
            items.append(MissionItem.waypoint(seq, lat, lon, alt, **opts))
        elif kind == "rtl":
            items.append(MissionItem.return_to_launch(seq))
        else:
            raise ValueError(kind)
    return items


ALT = 10.0


def square() -> Mission:
    side, speed, r = 2.5, 0.5, 0.2
    corners = [(0, 0), (side, 0), (side, side), (0, side), (0, 0)]
    spec = [("speed", speed)] + [("wp", (x, y, ALT), {"accept_radius": r}) for x, y in corners]
    return Mission(_build(spec), HOME, cruise_speed=speed, hover_speed=speed,
                   description="thesis 4.4.1: 2.5 m square at 10 m, 0.5 m/s (2.5 m in 5 s)")


def pendulum_line() -> Mission:
    speed = 0.05 * math.sqrt(3.0)
    spec = [("speed", speed), ("wp", (3.0, 3.0, ALT + 3.0), {"accept_radius": 0.2})]
    return Mission(_build(spec), HOME, cruise_speed=speed, hover_speed=speed,
                   description="line from the start point (home, 10 m) +3 m in x, y, z "
                               "at 0.05 m/s per axis (0.0866 m/s along the line)")


def survey() -> Mission:
    length, width, spacing, speed = 20.0, 10.0, 2.0, 1.0
    spec = [("speed", speed)]
    lanes = int(round(width / spacing)) + 1
    for k in range(lanes):
        y = k * spacing
        xs = (0.0, length) if k % 2 == 0 else (length, 0.0)
        for j, x in enumerate(xs):
            opts = {"accept_radius": 0.5}
            if k == 0 and j == 0:
                opts["hold"] = 5.0
            spec.append(("wp", (x, y, ALT), opts))
    spec.append(("rtl",))
    return Mission(_build(spec), HOME, cruise_speed=speed, hover_speed=speed,
                   description="lawn-mower survey of 20 m x 10 m at 10 m, 1 m/s, "
                               "5 s hold at the first waypoint, then RTL")


MISSIONS = {"square": square, "pendulum-line": pendulum_line, "survey": survey}


def main(out_dir: Path = HERE) -> list[Path]:
    written = []
    for name, make in MISSIONS.items():
        mission = make()
        for ext in (".plan", ".waypoints", ".yaml"):
            path = Path(out_dir) / f"{name}{ext}"
            save_mission(mission, path)
            written.append(path)
    return written


if __name__ == "__main__":
    for p in main(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE):
        print(p)
