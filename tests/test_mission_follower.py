"""Mission items -> reference (no sockets): waypoints, holds, loiter, speed, mode, RTL."""


import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from autopilot.mission_follower import MissionFollower, item_position_enu
from mavlink_contract.geodesy import Home, enu_to_geodetic
from mavlink_contract.mission import MissionItem

HOME = Home(-19.869, -43.965, 800.0)


def wp(seq, e, n, up, hold=0.0, radius=0.0, command=mavlink.MAV_CMD_NAV_WAYPOINT):
    lat, lon, _ = enu_to_geodetic(e, n, 0.0, HOME)
    return MissionItem.from_degrees(seq, command, float(lat), float(lon), up, frame=3, param1=hold, param2=radius)


def fly(items, t_end, dt=0.01, start=(0.0, 0.0, 10.0)):
    """Follow with a perfect vehicle (estimate = reference); collect events with their times."""
    f = MissionFollower(tuple(items), HOME, speed=1.0, radius=0.3, turn_time=1.0, rtl_altitude=10.0)
    log = {"reached": [], "current": [], "mode": [], "complete": [], "rtl": []}
    ev = f.start(0.0, np.array(start), 0.0)
    if ev.current is not None:
        log["current"].append((ev.current, 0.0))
    p = np.array(start, float)
    refs = []
    for k in range(int(round(t_end / dt)) + 1):
        t = k * dt
        ref, ev = f.update(t, p)
        p = ref.pos.copy()
        refs.append((t, ref))
        for s in ev.reached:
            log["reached"].append((s, t))
        if ev.current is not None:
            log["current"].append((ev.current, t))
        if ev.set_mode is not None:
            log["mode"].append((ev.set_mode, t))
        if ev.complete:
            log["complete"].append(t)
        if ev.rtl:
            log["rtl"].append(t)
    return f, log, refs


def test_item_position_relative_and_amsl():
    it = wp(0, 3.0, 4.0, 10.0)
    np.testing.assert_allclose(item_position_enu(it, HOME), [3.0, 4.0, 10.0], atol=0.02)
    amsl = MissionItem.from_degrees(0, mavlink.MAV_CMD_NAV_WAYPOINT, it.lat_deg, it.lon_deg, 812.0, frame=0)
    assert item_position_enu(amsl, HOME)[2] == pytest.approx(12.0, abs=0.01)


def test_waypoints_change_speed_hold_and_completion():
    items = [MissionItem.change_speed(0, 0.5), wp(1, 0, 0, 10), wp(2, 2, 0, 10), wp(3, 2, 2, 10, hold=3.0),
             wp(4, 0, 2, 10)]
    f, log, refs = fly(items, 30.0)
    seqs = [s for s, _ in log["reached"]]
    assert seqs == [1, 2, 3, 4]
    times = dict(log["reached"])
    assert times[1] == 0.0                                   # the start point
    assert times[2] == pytest.approx(4.0, abs=0.05)          # 2 m at 0.5 m/s
    assert times[3] == pytest.approx(8.0, abs=0.05)
    # hold 3 s at waypoint 3, then 2 m more at 0.5 m/s
    assert times[4] == pytest.approx(15.0, abs=0.05)
    assert log["complete"] and f.done
    assert [c for c, _ in log["current"]] == [1, 2, 3, 4]    # MISSION_CURRENT as each is approached
    np.testing.assert_allclose(refs[-1][1].pos, [0, 2, 10], atol=0.02)


def test_loiter_time_set_mode_and_rtl():
    corner = wp(1, 1, 1, 10)
    items = [wp(0, 1, 0, 10), MissionItem.loiter_time(1, corner.lat_deg, corner.lon_deg, 10.0, time_s=2.0),
             MissionItem.set_mode(2, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode=1),
             MissionItem.return_to_launch(3)]
    f, log, refs = fly(items, 20.0)
    assert [s for s, _ in log["reached"]] == [0, 1, 3]
    t_loiter = dict(log["reached"])[1]
    assert log["mode"] and log["mode"][0][1] >= t_loiter + 2.0 - 1e-6      # after the loiter time
    assert log["mode"][0][0] == 1
    assert log["rtl"] and f.done
    # the RTL item hands over to the autopilot's RTL (climb, home, land): the follower holds where it was
    np.testing.assert_allclose(refs[-1][1].pos, refs[-2][1].pos, atol=1e-9)


def test_land_item_hands_over_with_its_point():
    land = MissionItem(seq=1, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command=mavlink.MAV_CMD_NAV_LAND,
                       x=wp(1, 2, 1, 0).x, y=wp(1, 2, 1, 0).y, z=0.0)
    f = MissionFollower((wp(0, 2, 0, 10), land), HOME, speed=1.0, radius=0.3, turn_time=1.0, rtl_altitude=10.0)
    f.start(0.0, np.array([0.0, 0.0, 10.0]), 0.0)
    pos = np.array([0.0, 0.0, 10.0])
    for k in range(1, 2000):                                 # a perfect vehicle: the estimate is the reference
        ref, ev = f.update(k * 0.01, pos)
        pos = ref.pos
        if ev.land is not None:
            break
    assert f.done and 1 in ev.reached and ev.current == 1
    np.testing.assert_allclose(ev.land, [2.0, 1.0], atol=0.01)      # the item's point, ENU


def test_acceptance_radius_waits_for_the_vehicle():
    f = MissionFollower((wp(0, 2, 0, 10, radius=0.2),), HOME, speed=1.0, radius=0.3, turn_time=1.0,
                        rtl_altitude=10.0)
    f.start(0.0, np.array([0.0, 0.0, 10.0]), 0.0)
    far = np.array([1.0, 0.0, 10.0])
    for k in range(1000):                                    # the vehicle is stuck 1 m short
        ref, ev = f.update(k * 0.01, far)
        assert not ev.reached
    ref, ev = f.update(10.0, np.array([1.9, 0.0, 10.0]))
    assert ev.reached == [0]


def test_arduPilot_home_item_0_is_skipped_not_flown_into_the_ground():
    """MAVProxy's `wp load` of a WPL file uploads its home line as item 0: a waypoint on the ground at home."""
    home_item = MissionItem.from_degrees(0, mavlink.MAV_CMD_NAV_WAYPOINT, HOME.lat_deg, HOME.lon_deg, HOME.alt_m,
                                         frame=0)
    f = MissionFollower((home_item, wp(1, 2, 0, 10)), HOME, speed=1.0, radius=0.3, turn_time=1.0, rtl_altitude=10.0)
    ev = f.start(0.0, np.array([0.0, 0.0, 10.0]), 0.0)
    assert ev.current == 1
    assert min(f.traj.evaluate(t).pos[2] for t in np.linspace(0.0, 5.0, 51)) > 9.99   # never descends
    # the same point relative to home at 10 m is an ordinary waypoint, flown
    g = MissionFollower((wp(0, 0, 0, 10), wp(1, 2, 0, 10)), HOME, speed=1.0, radius=0.3, turn_time=1.0,
                        rtl_altitude=10.0)
    assert g.start(0.0, np.array([1.0, 0.0, 10.0]), 0.0).current == 0
