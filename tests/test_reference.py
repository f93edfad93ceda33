"""Tests for the smooth reference generator (autopilot.control.reference)."""

import dataclasses
import math

import numpy as np
import pytest

from autopilot.control.reference import (
    Reference,
    Trajectory,
    from_waypoints,
    line_path,
    square_path,
)

DERIVS = ("pos", "vel", "acc", "jerk", "snap")
ZIGZAG = [[0.0, 0.0, 1.0], [2.0, 0.5, 1.5], [3.0, 2.5, 1.0], [1.0, 3.0, 2.0],
          [-1.0, 1.0, 1.0]]


def _samples(traj, n=60, margin=1e-3, seed=0):
    """Random times inside the pieces, away from knots by ``margin``."""
    rng = np.random.default_rng(seed)
    knots = np.unique(np.concatenate([traj.arrival_times, traj.departure_times]))
    ts = rng.uniform(knots[0], knots[-1], size=n)
    keep = np.min(np.abs(ts[:, None] - knots[None, :]), axis=1) > margin
    return ts[keep]


def _fd_errors(traj, ts, h=1e-5):
    """Max relative error of each derivative against a central difference."""
    errs = {}
    for k in range(1, len(DERIVS)):
        lo, hi = DERIVS[k - 1], DERIVS[k]
        scale = max(1.0, max(np.abs(getattr(traj(t), hi)).max() for t in ts))
        worst = 0.0
        for t in ts:
            fd = (getattr(traj(t + h), lo) - getattr(traj(t - h), lo)) / (2 * h)
            worst = max(worst, np.abs(fd - getattr(traj(t), hi)).max() / scale)
        errs[hi] = worst
    return errs


def _all_trajectories():
    return {
        "rest-snap": from_waypoints(ZIGZAG, speed=1.0, yaw="along_path"),
        "rest-jerk": from_waypoints(ZIGZAG, speed=1.0, order="jerk",
                                    yaw="along_path", hold=[0, 1.0, 0, 0.5, 0]),
        "pass-snap": from_waypoints(ZIGZAG, durations=[2, 3, 2.5, 2],
                                    mode="pass", yaw="along_path"),
        "pass-jerk": from_waypoints(ZIGZAG, durations=2.0, mode="pass",
                                    order="jerk", hold=[0, 0, 1.0, 0, 0]),
        "square": square_path(),
        "line": line_path(duration=20.0),
    }


# ----------------------------------------------------------------------------
# Derivative consistency and continuity
# ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(_all_trajectories()))
def test_derivatives_match_finite_differences(name):
    traj = _all_trajectories()[name]
    errs = _fd_errors(traj, _samples(traj))
    assert all(e < 1e-6 for e in errs.values()), errs


@pytest.mark.parametrize("name", ["rest-snap", "square", "pass-snap"])
def test_yaw_derivatives_match_finite_differences(name):
    traj = _all_trajectories()[name]
    h = 1e-5
    for t in _samples(traj, n=200):
        r = traj(t)
        fd1 = (traj(t + h).psi - traj(t - h).psi) / (2 * h)
        fd2 = (traj(t + h).psi_dot - traj(t - h).psi_dot) / (2 * h)
        assert abs(fd1 - r.psi_dot) < 1e-6 * max(1.0, abs(r.psi_dot))
        assert abs(fd2 - r.psi_ddot) < 1e-5 * max(1.0, abs(r.psi_ddot))


@pytest.mark.parametrize("name", list(_all_trajectories()))
def test_continuity_at_piece_boundaries(name):
    traj = _all_trajectories()[name]
    eps = 1e-9
    knots = np.unique(np.concatenate([traj.arrival_times, traj.departure_times]))
    # Minimum-jerk legs are C2 only: the jerk jumps when starting from rest.
    fields = ("pos", "vel", "acc") if "jerk" in name else ("pos", "vel", "acc", "jerk")
    for tk in knots:
        a, b = traj(tk - eps), traj(tk + eps)
        for field in fields:
            assert np.allclose(getattr(a, field), getattr(b, field), atol=1e-6), \
                (name, tk, field)
        assert abs(a.psi - b.psi) < 1e-6


def test_pass_mode_snap_is_continuous_at_interior_waypoints():
    traj = _all_trajectories()["pass-snap"]
    eps = 1e-9
    for tk in traj.arrival_times[1:-1]:
        a, b = traj(tk - eps), traj(tk + eps)
        assert np.allclose(a.snap, b.snap, atol=1e-5)


def test_rest_mode_stops_at_every_waypoint():
    wps = np.array(ZIGZAG)
    for order in ("snap", "jerk"):
        traj = from_waypoints(wps, speed=0.8, order=order)
        for wp, t in zip(wps, traj.arrival_times):
            r = traj(t)
            assert np.allclose(r.pos, wp, atol=1e-12)
            assert np.allclose(r.vel, 0.0, atol=1e-12)
            assert np.allclose(r.acc, 0.0, atol=1e-12)
            if order == "snap":
                assert np.allclose(r.jerk, 0.0, atol=1e-12)


def test_pass_mode_flies_through_waypoints():
    wps = np.array(ZIGZAG)
    traj = from_waypoints(wps, durations=[2, 3, 2.5, 2], mode="pass")
    for i, (wp, t) in enumerate(zip(wps, traj.arrival_times)):
        r = traj(t)
        assert np.allclose(r.pos, wp, atol=1e-9)
        speed = np.linalg.norm(r.vel)
        if i in (0, len(wps) - 1):
            assert speed < 1e-9 and np.allclose(r.acc, 0, atol=1e-9)
        else:
            assert speed > 0.1


def _integral_sq(traj, field, n=4000):
    ts = np.linspace(traj.start_time, traj.end_time, n)
    vals = np.array([np.sum(getattr(traj(t), field) ** 2) for t in ts])
    return np.trapezoid(vals, ts)


def test_pass_mode_has_lower_cost_than_rest_to_rest():
    durs = [2, 3, 2.5, 2]
    rest = from_waypoints(ZIGZAG, durations=durs)
    spline = from_waypoints(ZIGZAG, durations=durs, mode="pass")
    assert _integral_sq(spline, "snap") < _integral_sq(rest, "snap")
    rest_j = from_waypoints(ZIGZAG, durations=durs, order="jerk")
    spline_j = from_waypoints(ZIGZAG, durations=durs, order="jerk", mode="pass")
    assert _integral_sq(spline_j, "jerk") < _integral_sq(rest_j, "jerk")


def test_pass_mode_hold_splits_spline_into_stops():
    traj = from_waypoints(ZIGZAG, durations=2.0, mode="pass",
                          hold=[0, 0, 1.5, 0, 0])
    a, d = traj.arrival_times[2], traj.departure_times[2]
    assert d - a == pytest.approx(1.5)
    for t in (a, 0.5 * (a + d), d):
        r = traj(t)
        assert np.allclose(r.pos, ZIGZAG[2], atol=1e-9)
        assert np.allclose(r.vel, 0.0, atol=1e-9)
    assert np.linalg.norm(traj(traj.arrival_times[1]).vel) > 0.1


def test_two_waypoint_pass_equals_rest():
    wps = [[0, 0, 0], [1, 2, 3]]
    a = from_waypoints(wps, durations=3.0)
    b = from_waypoints(wps, durations=3.0, mode="pass")
    for t in np.linspace(0, 3, 13):
        assert np.allclose(a(t).pos, b(t).pos, atol=1e-12)


# ----------------------------------------------------------------------------
# Timing
# ----------------------------------------------------------------------------


def test_segment_durations_from_speed():
    wps = [[0, 0, 0], [3, 0, 0], [3, 4, 0], [3, 4, 0.1]]
    traj = from_waypoints(wps, speed=2.0, min_duration=0.5)
    assert np.allclose(traj.durations, [1.5, 2.0, 0.5])
    assert np.allclose(traj.arrival_times, [0.0, 1.5, 3.5, 4.0])
    assert traj.end_time == pytest.approx(4.0)


def test_hold_and_start_time():
    wps = [[0, 0, 0], [1, 0, 0], [1, 1, 0]]
    traj = from_waypoints(wps, durations=[2.0, 3.0], hold=[1.0, 0.5, 2.0],
                          start_time=10.0)
    assert np.allclose(traj.arrival_times, [10.0, 13.0, 16.5])
    assert np.allclose(traj.departure_times, [11.0, 13.5, 18.5])
    assert traj.start_time == 10.0 and traj.end_time == pytest.approx(18.5)
    for t in (0.0, 10.0, 10.7):
        r = traj(t)
        assert np.allclose(r.pos, wps[0]) and not r.done and r.segment == 0
    r = traj(13.2)
    assert np.allclose(r.pos, wps[1]) and np.allclose(r.vel, 0) and r.segment == 1
    assert traj(17.0).segment == 1 and not traj(17.0).done
    r = traj(18.5)
    assert r.done and np.allclose(r.pos, wps[2]) and np.allclose(r.vel, 0)


def test_after_last_waypoint_holds_final_point():
    traj = from_waypoints(ZIGZAG, speed=1.0)
    assert not traj(traj.end_time - 1e-6).done
    for t in (traj.end_time, traj.end_time + 1.0, 1e6):
        r = traj(t)
        assert r.done and r.segment == traj.n_segments - 1
        assert np.array_equal(r.pos, ZIGZAG[-1])
        for field in DERIVS[1:]:
            assert np.all(getattr(r, field) == 0.0)
        assert r.psi_dot == 0.0 and r.psi_ddot == 0.0


def test_single_waypoint_is_hover():
    traj = from_waypoints([[1.0, 2.0, 3.0]], hold=2.0)
    assert traj.n_segments == 0
    r = traj(1.0)
    assert np.allclose(r.pos, [1, 2, 3]) and not r.done and r.segment == 0
    assert traj(2.0).done
    assert from_waypoints([1.0, 2.0, 3.0])(0.0).done


def test_segment_index_follows_legs():
    traj = from_waypoints(ZIGZAG, durations=1.0)
    for k in range(4):
        assert traj(k + 0.5).segment == k


# ----------------------------------------------------------------------------
# Yaw
# ----------------------------------------------------------------------------


def _corner_path(h_in_deg, h_out_deg, **kw):
    a, b = math.radians(h_in_deg), math.radians(h_out_deg)
    p1 = np.array([math.cos(a), math.sin(a), 0.0])
    p2 = p1 + np.array([math.cos(b), math.sin(b), 0.0])
    return from_waypoints([[0, 0, 0], p1, p2], durations=3.0, yaw="along_path", **kw)


@pytest.mark.parametrize("h_in,h_out,turn", [(170, -170, 20), (-170, 170, -20),
                                             (10, -80, -90), (0, 135, 135)])
def test_yaw_turns_the_short_way(h_in, h_out, turn):
    traj = _corner_path(h_in, h_out, turn_time=1.0)
    start, end = traj(0.0).psi, traj(10.0).psi
    assert start == pytest.approx(math.radians(h_in))
    assert end - start == pytest.approx(math.radians(turn))
    ts = np.linspace(0.0, 6.0, 6001)
    psi = np.array([traj(t).psi for t in ts])
    # Continuous and monotonic through the turn.
    assert np.max(np.abs(np.diff(psi))) < 1e-2
    assert np.all(np.sign(turn) * np.diff(psi) >= -1e-15)


def test_yaw_turn_window_is_centred_on_corner():
    traj = _corner_path(0, 90, turn_time=1.0)
    assert traj(2.5).psi == 0.0
    assert traj(3.0).psi == pytest.approx(math.pi / 4)
    assert traj(3.5).psi == pytest.approx(math.pi / 2)
    assert traj(3.5).psi_dot == 0.0
    assert abs(traj(3.0).psi_dot) > 0.0


def test_yaw_turn_happens_during_long_hold():
    traj = _corner_path(0, 90, turn_time=1.0, hold=[0, 4.0, 0])
    a, d = traj.arrival_times[1], traj.departure_times[1]
    assert traj(a).psi == pytest.approx(0.0)
    assert traj(d).psi == pytest.approx(math.pi / 2)


def test_turn_time_is_clamped_between_close_corners():
    wps = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
    traj = from_waypoints(wps, durations=0.5, yaw="along_path", turn_time=5.0)
    ts = np.linspace(-1.0, 3.0, 4001)
    psi = np.array([traj(t).psi for t in ts])
    assert np.max(np.abs(np.diff(psi))) < 2e-2
    assert traj(0.0).psi == pytest.approx(0.0)
    assert traj(traj.end_time).psi == pytest.approx(math.pi)
    # Midway between the corners the first turn is complete.
    assert traj(0.75).psi == pytest.approx(math.pi / 2)


def test_vertical_leg_keeps_heading():
    wps = [[0, 0, 0], [0, 0, 1], [1, 1, 1], [1, 1, 2]]
    traj = from_waypoints(wps, durations=2.0, yaw="along_path", psi0=0.3,
                          turn_time=1.0)
    assert traj(1.0).psi == pytest.approx(0.3)
    assert traj(3.0).psi == pytest.approx(math.pi / 4)
    assert traj(5.0).psi == pytest.approx(math.pi / 4)


def test_initial_heading_unwrapped_near_psi0():
    traj = from_waypoints([[0, 0, 0], [-1, -0.01, 0]], durations=1.0,
                          yaw="along_path", psi0=3.0)
    assert traj(0.0).psi == pytest.approx(math.atan2(-0.01, -1) + 2 * math.pi)


def test_fixed_yaw():
    traj = from_waypoints(ZIGZAG, speed=1.0, yaw="fixed", psi0=0.7)
    for t in np.linspace(-1, traj.end_time + 1, 50):
        r = traj(t)
        assert (r.psi, r.psi_dot, r.psi_ddot) == (0.7, 0.0, 0.0)


# ----------------------------------------------------------------------------
# Thesis scenarios
# ----------------------------------------------------------------------------


def test_square_path_visits_corners_on_time():
    traj = square_path(side=2.5, segment_time=5.0, altitude=1.5)
    corners = [(2.5, 0), (2.5, 2.5), (0, 2.5), (0, 0)]
    assert np.allclose(traj.arrival_times, [0, 5, 10, 15, 20], atol=0)
    assert np.array_equal(traj(0.0).pos, [0.0, 0.0, 1.5])
    for t, (x, y) in zip((5.0, 10.0, 15.0, 20.0), corners):
        r = traj(t)
        assert np.allclose(r.pos, [x, y, 1.5], atol=1e-12, rtol=0)
        assert np.allclose(r.vel, 0.0, atol=1e-12)
    assert not traj(19.999).done and traj(20.0).done
    # Altitude constant, psi along each side.
    for k, heading in enumerate((0.0, math.pi / 2, math.pi, 1.5 * math.pi)):
        r = traj(5.0 * k + 2.5)
        assert r.pos[2] == 1.5 and r.vel[2] == 0.0
        assert r.psi == pytest.approx(heading)
        assert r.segment == k
        direction = r.vel[:2] / np.linalg.norm(r.vel[:2])
        assert np.allclose(direction, [math.cos(heading), math.sin(heading)],
                           atol=1e-12)


def test_square_path_clockwise_and_offset():
    traj = square_path(origin=(1.0, -1.0), clockwise=True, start_time=2.0)
    assert np.allclose(traj(12.0).pos, [3.5, -3.5, 1.0])
    assert traj(9.5).psi == pytest.approx(-math.pi / 2)


def test_square_step_yaw_is_discontinuous():
    traj = square_path(yaw="step")
    assert traj(4.999).psi == 0.0
    assert traj(5.0).psi == pytest.approx(math.pi / 2)
    assert traj(14.999).psi == pytest.approx(math.pi)
    assert traj(15.0).psi == pytest.approx(1.5 * math.pi)
    for t in np.linspace(0, 25, 101):
        r = traj(t)
        assert r.psi_dot == 0.0 and r.psi_ddot == 0.0


def test_line_path_reaches_constant_velocity():
    v = np.array([0.05, 0.05, 0.05])
    traj = line_path(velocity=v, duration=30.0, ramp_time=2.0, start=(0, 0, 1))
    r0 = traj(0.0)
    assert np.allclose(r0.vel, 0) and np.allclose(r0.acc, 0)
    for t in np.linspace(2.0, 28.0, 27):
        r = traj(t)
        assert np.allclose(r.vel, v, atol=1e-15, rtol=1e-12)
        assert np.allclose(r.acc, 0.0, atol=1e-15)
        assert np.allclose(r.pos, [0, 0, 1] + v * (t - 1.0), atol=1e-12)
        assert r.psi == 0.0
    # Ramp is monotonic, the line ends at rest after v * (duration - ramp).
    speeds = [traj(t).vel[0] for t in np.linspace(0, 2, 41)]
    assert np.all(np.diff(speeds) >= 0)
    end = traj(40.0)
    assert end.done and np.allclose(end.vel, 0)
    assert np.allclose(end.pos, [0, 0, 1] + v * 28.0)
    assert [traj(t).segment for t in (1, 10, 29)] == [0, 1, 2]


def test_line_path_along_path_yaw_and_short_duration():
    traj = line_path(velocity=(0.0, -0.1, 0.0), duration=4.0, ramp_time=2.0,
                     yaw="along_path")
    assert traj(1.0).psi == pytest.approx(-math.pi / 2)
    assert np.allclose(traj(2.0).vel, [0, -0.1, 0])
    assert np.allclose(traj(4.0).pos, [0, -0.2, 0])


# ----------------------------------------------------------------------------
# Output type and input validation
# ----------------------------------------------------------------------------


def test_reference_is_immutable():
    r = square_path()(2.0)
    assert isinstance(r, Reference)
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.psi = 1.0
    with pytest.raises(ValueError):
        r.pos[0] = 1.0
    assert square_path()(30.0).pos.flags.writeable is False


@pytest.mark.parametrize("kwargs,match", [
    (dict(waypoints=[]), "waypoint"),
    (dict(waypoints=np.zeros((0, 3))), "at least 1 waypoint"),
    (dict(waypoints=[[0, 0], [1, 1]], speed=1.0), r"shape \(n, 3\)"),
    (dict(waypoints=[[0, 0, 0], [1, np.nan, 0]], speed=1.0), "finite"),
    (dict(waypoints=[[0, 0, 0], [1, np.inf, 0]], speed=1.0), "finite"),
    (dict(waypoints=[[0, 0, 0], [1, 0, 0]], durations=0.0), "durations must be > 0"),
    (dict(waypoints=[[0, 0, 0], [1, 0, 0]], durations=-1.0), "durations must be > 0"),
    (dict(waypoints=[[0, 0, 0], [1, 0, 0]], durations=[1.0, 2.0]), "1 entries"),
    (dict(waypoints=[[0, 0, 0], [1, 0, 0]], durations=np.nan), "durations must be finite"),
    (dict(waypoints=[[0, 0, 0], [1, 0, 0]], speed=0.0), "speed must be > 0"),
    (dict(waypoints=[[0, 0, 0], [1, 0, 0]], speed=-2.0), "speed must be > 0"),
    (dict(waypoints=[[0, 0, 0], [1, 0, 0]], speed=np.nan), "speed must be finite"),
    (dict(waypoints=[[0, 0, 0], [1, 0, 0]], speed=1.0, min_duration=0.0), "min_duration"),
    (dict(waypoints=[[0, 0, 0], [1, 0, 0]]), "durations or speed is required"),
    (dict(waypoints=[[0, 0, 0], [1, 0, 0]], speed=1.0, durations=1.0), "not both"),
    (dict(waypoints=[[0, 0, 0], [1, 0, 0]], speed=1.0, hold=-1.0), "hold must be >= 0"),
    (dict(waypoints=[[0, 0, 0], [1, 0, 0]], speed=1.0, start_time=np.nan), "start_time"),
    (dict(waypoints=[[0, 0, 0], [1, 0, 0]], speed=1.0, yaw="spin"), "yaw must be"),
    (dict(waypoints=[[0, 0, 0], [1, 0, 0]], speed=1.0, order="crackle"), "order must be"),
    (dict(waypoints=[[0, 0, 0], [1, 0, 0]], speed=1.0, mode="fly"), "mode must be"),
    (dict(waypoints=[[0, 0, 0], [1, 0, 0]], speed=1.0, yaw="along_path",
          turn_time=0.0), "turn_time must be > 0"),
    (dict(waypoints=[[0, 0, 0], [1, 0, 0]], speed=1.0, psi0=np.nan), "psi0"),
])
def test_bad_input_raises(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Trajectory(**kwargs)


def test_bad_helper_input_raises():
    with pytest.raises(ValueError, match="segment_time|durations"):
        square_path(segment_time=0.0)
    with pytest.raises(ValueError, match="side must be > 0"):
        square_path(side=-1.0)
    with pytest.raises(ValueError, match="at least 2 \\* ramp_time"):
        line_path(duration=3.0, ramp_time=2.0)
    with pytest.raises(ValueError, match="velocity must not be zero"):
        line_path(velocity=(0, 0, 0))
    with pytest.raises(ValueError, match="velocity must be 3 finite"):
        line_path(velocity=(0.05, np.nan, 0))
    with pytest.raises(ValueError, match="duration must be > 0"):
        line_path(duration=-1.0)
    with pytest.raises(ValueError, match="NaN"):
        square_path()(float("nan"))


@pytest.mark.parametrize("order,r", [("snap", 4), ("jerk", 3)])
def test_pass_mode_is_stationary_for_its_cost(order, r):
    # First variation of the integral of |d^r p/dt^r|^2 along an admissible
    # bump spanning an interior waypoint (zero there and at the rest ends of
    # the bump, with r - 1 zero derivatives) vanishes only for the optimum.
    durs = [2.0, 3.0, 2.5, 2.0]
    field = "snap" if order == "snap" else "jerk"
    spline = from_waypoints(ZIGZAG, durations=durs, mode="pass", order=order)
    rest = from_waypoints(ZIGZAG, durations=durs, order=order)
    x, w = np.polynomial.legendre.leggauss(12)
    for k in range(1, 4):
        a, tk, c = (spline.arrival_times[k - 1], spline.arrival_times[k],
                    spline.arrival_times[k + 1])
        bump = np.polynomial.Polynomial.fromroots([a] * r + [tk] + [c] * r)
        dbump = bump.deriv(r)
        first = {}
        for name, traj in (("spline", spline), ("rest", rest)):
            total = 0.0
            for lo, hi in ((a, tk), (tk, c)):
                ts = 0.5 * (hi - lo) * x + 0.5 * (hi + lo)
                vals = np.array([getattr(traj(t), field) for t in ts])
                total += 0.5 * (hi - lo) * np.sum(w[:, None] * vals * dbump(ts)[:, None], axis=0)
            first[name] = np.abs(total).max()
        assert first["spline"] < 1e-8 * first["rest"]


def test_the_vertical_cycle_holds_climbs_and_descends_at_its_rates_to_the_pressed_ground():
    from autopilot.control.reference import vertical_cycle

    tr = vertical_cycle([0.0, 0.0, 0.148], height=2.0, hold=2.0, climb_rate=0.5, hover=10.0, descent_rate=0.3,
                        land_depth=0.05, ramp_time=0.5)
    assert tr.evaluate(1.0).pos[2] == pytest.approx(0.148)                # on the ground where it landed
    climb = tr.evaluate(4.0)
    assert climb.vel[2] == pytest.approx(0.5) and climb.acc[2] == pytest.approx(0.0, abs=1e-12)
    up_end = 2.0 + (2.0 - 0.148) / 0.5 + 0.5                              # cruise + two half ramps
    assert tr.evaluate(up_end + 5.0).pos[2] == pytest.approx(2.0) and tr.evaluate(up_end + 5.0).vel[2] == 0.0
    down = tr.evaluate(up_end + 10.0 + 3.0)
    assert down.vel[2] == pytest.approx(-0.3)
    assert tr.end_time == pytest.approx(up_end + 10.0 + (2.0 - 0.098) / 0.3 + 0.5)
    assert tr.evaluate(tr.end_time + 5.0).pos[2] == pytest.approx(0.098)   # 5 cm below: the gear pressed down
    with pytest.raises(ValueError, match="must be above the start"):
        vertical_cycle([0, 0, 0.148], height=0.1)


def test_evaluate_builds_the_reference_its_constructor_builds():
    """The fast construction of evaluate(): every field the dataclass's own constructor sets, still frozen."""
    traj = square_path()
    for t in (-1.0, 2.5, 9.0, traj.end_time + 1.0):
        ref = traj.evaluate(t)
        again = Reference(**{f.name: getattr(ref, f.name) for f in dataclasses.fields(Reference)})
        assert again == ref and again.packed is ref.packed and repr(again) == repr(ref)
        with pytest.raises(dataclasses.FrozenInstanceError):
            ref.psi = 0.0


@pytest.mark.parametrize("name", list(_all_trajectories()))
def test_compiled_leg_point_is_the_tables_product_bit_for_bit(name):
    """evaluate()'s compiled leg point: the leg by bisection, s = (t - start) / duration, each derivative's rows
    D[i, k] @ [s**0 .. s**8] (the powers libm's, as Python's float power; the products BLAS's np.dot), the yaw
    the Python schedule's, over 2000 times per trajectory, knots included, with the leg index it reports."""
    from bisect import bisect_right

    traj = _all_trajectories()[name]
    starts, inv = traj._starts.tolist(), traj._inv.tolist()
    rng = np.random.default_rng(11)
    knots = np.unique(np.concatenate([traj.arrival_times, traj.departure_times]))
    ts = np.concatenate([rng.uniform(traj.start_time, traj.end_time, 2000), knots]).tolist()
    checked = 0
    for t in ts:
        if not traj.start_time < t < traj.end_time:
            continue
        ref = traj.evaluate(t)
        i = bisect_right(starts, t) - 1
        s = (t - starts[i]) * inv[i]
        powers = np.array([s ** e for e in range(9)])
        expected = np.concatenate([np.dot(traj._D[i, k], powers) for k in range(5)] + [traj._yaw(t)])
        assert ref.packed.tobytes() == expected.tobytes(), t
        assert ref.segment == traj._segs[i]
        checked += 1
    assert checked > 1900
