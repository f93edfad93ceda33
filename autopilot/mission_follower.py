"""The mission follower: mission items -> the smooth reference of the cascade.

Runs of consecutive NAV_WAYPOINT (and NAV_TAKEOFF, flown as a waypoint in the
air; on the ground the autopilot flies it as its take-off first) become one
rest-to-rest minimum-snap trajectory (:mod:`autopilot.control.reference`) at the
current speed, yaw along the path unless the item gives one; a run ends at a
waypoint with a hold time, a NAV_LOITER_TIME, a DO_* item, or a
NAV_RETURN_TO_LAUNCH / NAV_LAND, which end the mission and hand over to the
autopilot's RTL or landing (:attr:`FollowerEvents.rtl`, :attr:`FollowerEvents.land`).
DO_CHANGE_SPEED sets the speed of the following legs, DO_SET_MODE asks for a
flight mode when reached.

A waypoint is reached when the reference has arrived at it and the estimate is
within its acceptance radius (param2, or the default); an intermediate waypoint
also counts as reached (passed) once the reference arrives at the next one. The
last waypoint of a run is waited for, then its hold time (param1) is flown.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from autopilot.control.reference import Reference, Trajectory, from_waypoints
from mavlink_contract.geodesy import Home, geodetic_to_enu
from mavlink_contract.mission import RELATIVE_ALT_FRAMES, MissionItem

NAV_POINT = {mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_TAKEOFF}


def is_home_item(item: MissionItem, home: Home) -> bool:
    """ArduPilot's item 0: a waypoint on the ground at home in an absolute frame (MAVProxy's ``wp load``).

    QGroundControl and PX4 number a mission from its first real item; ArduPilot's
    ground stations upload the home position as item 0. Flown, it would be a
    landing at home: the follower skips it instead.
    """
    if item.seq != 0 or item.command != mavlink.MAV_CMD_NAV_WAYPOINT or item.frame in RELATIVE_ALT_FRAMES:
        return False
    p = item_position_enu(item, home)
    return bool(np.hypot(p[0], p[1]) < 1.0 and abs(p[2]) < 0.5)


def item_position_enu(item: MissionItem, home: Home) -> np.ndarray:
    """ENU point (m, relative to home) of a positional item; relative-altitude frames add home."""
    alt = item.z + home.alt_m if item.frame in RELATIVE_ALT_FRAMES else item.z
    e, n, u = geodetic_to_enu(item.lat_deg, item.lon_deg, alt, home)
    return np.array([float(e), float(n), float(u)])


def _xyz(p) -> list:
    """The first three values of a position (an array or a sequence) as floats."""
    return p[:3].tolist() if type(p) is np.ndarray else [float(v) for v in p[:3]]


@dataclass
class _Target:
    seq: int
    point: np.ndarray
    radius: float
    hold: float
    reached: bool = False
    arrival: float = 0.0


@dataclass
class FollowerEvents:
    """What happened in one update (the autopilot turns these into MAVLink messages)."""

    current: int | None = None
    reached: list[int] = field(default_factory=list)
    set_mode: int | None = None
    complete: bool = False
    rtl: bool = False
    land: object = None        # NAV_LAND reached: True (land where the vehicle is) or the (x, y) ENU point


class MissionFollower:
    """Flies ``items`` from ``first``; ``update`` returns the reference and the events of the step."""

    def __init__(self, items: tuple[MissionItem, ...], home: Home, speed: float, radius: float, turn_time: float,
                 rtl_altitude: float):
        self.items = items
        self.home = home
        self.speed = speed
        self.radius = radius
        self.turn_time = turn_time
        self.rtl_altitude = rtl_altitude
        self.index = 0
        self.traj: Trajectory | None = None
        self.targets: list[_Target] = []
        self.done = False
        self._hold_until: float | None = None
        self._last_current: int | None = None

    def start(self, t: float, pos: np.ndarray, psi: float, first: int = 0) -> FollowerEvents:
        self.index = max(0, min(first, len(self.items)))
        if self.index == 0 and self.items and is_home_item(self.items[0], self.home):
            self.index = 1                   # ArduPilot's home line, not a place to fly to
        self.done = False
        ev = FollowerEvents()
        self._plan(t, np.asarray(pos, float), psi, ev)
        return ev

    # ------------------------------------------------------------------
    def _plan(self, t: float, pos: np.ndarray, psi: float, ev: FollowerEvents) -> None:
        """Execute DO items and build the trajectory of the next run of nav items."""
        self.targets, self._hold_until = [], None
        while self.index < len(self.items):
            it = self.items[self.index]
            if it.command == mavlink.MAV_CMD_DO_CHANGE_SPEED:
                if it.param2 > 0:
                    self.speed = float(it.param2)
                self.index += 1
                continue
            if it.command == mavlink.MAV_CMD_DO_SET_MODE:
                ev.set_mode = int(it.param2)
                self.index += 1
                continue
            break
        if self.index >= len(self.items):
            self._finish(t, pos, psi, ev)
            return
        yaw_fixed = None
        while self.index < len(self.items):
            it = self.items[self.index]
            if it.command in NAV_POINT or it.command == mavlink.MAV_CMD_NAV_LOITER_TIME:
                radius = it.param2 if it.command == mavlink.MAV_CMD_NAV_WAYPOINT and it.param2 > 0 else self.radius
                hold = it.param1 if it.command in (mavlink.MAV_CMD_NAV_WAYPOINT,
                                                   mavlink.MAV_CMD_NAV_LOITER_TIME) else 0.0
                self.targets.append(_Target(it.seq, item_position_enu(it, self.home), radius, max(0.0, hold)))
                if it.command == mavlink.MAV_CMD_NAV_WAYPOINT and math.isfinite(it.param4):
                    yaw_fixed = math.pi / 2 - math.radians(it.param4)     # NED heading (deg) -> ENU psi
                self.index += 1
                if hold > 0 or it.command == mavlink.MAV_CMD_NAV_LOITER_TIME:
                    break
                nxt = self.items[self.index] if self.index < len(self.items) else None
                if nxt is None or nxt.command not in NAV_POINT:
                    break
                continue
            if it.command in (mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, mavlink.MAV_CMD_NAV_LAND) and not self.targets:
                self._hand_over(t, pos, psi, it, ev)
                return
            break
        if not self.targets:          # an item we do not fly: skip it
            self.index += 1
            self._plan(t, pos, psi, ev)
            return
        points = [pos]
        for tg in self.targets:
            if np.linalg.norm(tg.point - points[-1]) > 1e-6:
                points.append(tg.point)
        if len(points) == 1:
            points.append(pos + np.array([0.0, 0.0, 1e-6]))
        kw = dict(yaw="fixed", psi0=yaw_fixed) if yaw_fixed is not None else dict(yaw="along_path", psi0=psi)
        self.traj = from_waypoints(points, speed=self.speed, start_time=t, turn_time=self.turn_time,
                                   min_duration=0.5, **kw)
        arrivals = list(self.traj.arrival_times)[1:]
        k = 0
        for tg in self.targets:
            # a target on the start point is reached at once; others at their leg's arrival
            if np.linalg.norm(tg.point - pos) <= 1e-6 and k == 0:
                tg.arrival = t
            else:
                tg.arrival = arrivals[min(k, len(arrivals) - 1)]
                k += 1
        self._emit_current(ev)

    def _hand_over(self, t: float, pos: np.ndarray, psi: float, item: MissionItem, ev: FollowerEvents) -> None:
        """NAV_RETURN_TO_LAUNCH or NAV_LAND: the autopilot's RTL or landing flies it; the mission ends here."""
        self.index += 1
        if item.seq != self._last_current:
            ev.current = self._last_current = item.seq
        ev.reached.append(item.seq)              # executed: the autopilot takes it from here
        if item.command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            ev.rtl = True
        else:
            given = math.isfinite(item.lat_deg) and math.isfinite(item.lon_deg) and (item.lat_deg, item.lon_deg) != (0, 0)
            ev.land = item_position_enu(item, self.home)[:2] if given else True
        self.done = True
        self.traj = from_waypoints([pos], yaw="fixed", psi0=psi, start_time=t)

    def _emit_current(self, ev: FollowerEvents) -> None:
        pending = [tg.seq for tg in self.targets if not tg.reached]
        cur = pending[0] if pending else (self.index if self.index < len(self.items) else None)
        if cur is not None and cur != self._last_current:
            ev.current = cur
            self._last_current = cur

    def _finish(self, t, pos, psi, ev) -> None:
        self.done = True
        ev.complete = True
        self.traj = from_waypoints([pos], yaw="fixed", psi0=psi, start_time=t)

    def update(self, t: float, p_est: np.ndarray) -> tuple[Reference, FollowerEvents]:
        ev = FollowerEvents()
        ref = self.traj.evaluate(t)
        if self.done:
            return ref, ev
        for i, tg in enumerate(self.targets):
            if tg.reached:
                continue
            arrived = t >= tg.arrival - 1e-9
            (px, py, pz), (qx, qy, qz) = _xyz(p_est), tg.point.tolist()
            dx, dy, dz = px - qx, py - qy, pz - qz
            close = math.sqrt(dx * dx + dy * dy + dz * dz) <= tg.radius    # np.linalg.norm's sum, in its order
            passed = i + 1 < len(self.targets) and t >= self.targets[i + 1].arrival - 1e-9
            if arrived and (close or passed):
                tg.reached = True
                ev.reached.append(tg.seq)
                if i == len(self.targets) - 1:
                    self._hold_until = t + tg.hold
            break
        if self.targets and self.targets[-1].reached and self._hold_until is not None and t >= self._hold_until:
            self._plan(t, ref.pos.copy(), ref.psi, ev)
            ref = self.traj.evaluate(t)
        self._emit_current(ev)
        return ref, ev
