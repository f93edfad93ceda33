"""ENU/FLU <-> NED/FRD conversions, checked through rotation matrices."""

import math

import numpy as np
import pytest

from dynamics.kinematics import rot_x, rot_y, rot_z, rotation_body_to_world
from mavlink_contract import frames as fr


def _random_attitudes(n=200, seed=0):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-math.pi, math.pi, n), rng.uniform(-1.4, 1.4, n),
                            rng.uniform(-3 * math.pi, 3 * math.pi, n)])


def test_world_vectors():
    assert np.array_equal(fr.enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])  # north=y, east=x, down=-z
    assert np.array_equal(fr.ned_to_enu([2.0, 1.0, -3.0]), [1.0, 2.0, 3.0])
    v = np.random.default_rng(1).normal(size=(50, 3))
    assert np.array_equal(fr.ned_to_enu(fr.enu_to_ned(v)), v)
    assert np.array_equal(fr.enu_to_ned(v), v @ fr.T_NED_ENU.T)


def test_body_vectors_and_rates():
    assert np.array_equal(fr.flu_to_frd([1.0, 2.0, 3.0]), [1.0, -2.0, -3.0])
    v = np.random.default_rng(2).normal(size=(50, 3))
    assert np.array_equal(fr.frd_to_flu(fr.flu_to_frd(v)), v)
    assert fr.body_rates_flu_to_frd(0.1, 0.2, 0.3) == (0.1, -0.2, -0.3)
    assert fr.body_rates_frd_to_flu(*fr.body_rates_flu_to_frd(0.1, 0.2, 0.3)) == (0.1, 0.2, 0.3)


def test_wrap_pi_is_half_open():
    assert fr.wrap_pi(math.pi) == pytest.approx(math.pi)
    assert fr.wrap_pi(-math.pi) == pytest.approx(math.pi)
    assert fr.wrap_pi(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    a = np.linspace(-20, 20, 1001)
    w = fr.wrap_pi(a)
    assert np.all((w > -math.pi) & (w <= math.pi))
    assert np.allclose(np.cos(w), np.cos(a)) and np.allclose(np.sin(w), np.sin(a))


def test_euler_mapping_matches_rotation_matrices():
    worst = 0.0
    for phi, theta, psi in _random_attitudes():
        roll, pitch, yaw = fr.euler_enu_to_ned(phi, theta, psi)
        r_ned_frd = fr.T_NED_ENU @ rotation_body_to_world(phi, theta, psi) @ fr.T_FLU_FRD
        r_wire = rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)
        worst = max(worst, np.abs(r_ned_frd - r_wire).max())
        assert np.allclose(fr.rotation_ned_frd(roll, pitch, yaw), r_wire, atol=1e-14)
        assert np.allclose(fr.rotation_enu_flu_to_ned_frd(rotation_body_to_world(phi, theta, psi)),
                           r_wire, atol=1e-14)
        assert -math.pi < yaw <= math.pi
    assert worst < 1e-14


def test_euler_round_trip():
    for phi, theta, psi in _random_attitudes(seed=3):
        back = fr.euler_ned_to_enu(*fr.euler_enu_to_ned(phi, theta, psi))
        assert back[0] == phi and back[1] == theta
        assert back[2] == pytest.approx(fr.wrap_pi(psi), abs=1e-12)
        # with a reference, an unwrapped psi comes back unwrapped
        near = fr.euler_ned_to_enu(*fr.euler_enu_to_ned(phi, theta, psi), psi_near=psi + 0.5)
        assert near[2] == pytest.approx(psi, abs=1e-12)


def test_euler_physical_meaning():
    # psi = 0: nose along world x = east -> yaw 90 deg; psi = pi/2: nose north -> yaw 0
    assert fr.euler_enu_to_ned(0.0, 0.0, 0.0)[2] == pytest.approx(math.pi / 2)
    assert fr.euler_enu_to_ned(0.0, 0.0, math.pi / 2)[2] == pytest.approx(0.0)
    # positive theta (about +y = left wing) puts the nose down, i.e. negative NED pitch
    nose = rotation_body_to_world(0.0, 0.3, 0.0) @ [1.0, 0.0, 0.0]
    assert nose[2] < 0 and fr.euler_enu_to_ned(0.0, 0.3, 0.0)[1] == -0.3
    # positive phi lowers the right wing (-y in FLU) in both conventions
    right_wing = rotation_body_to_world(0.2, 0.0, 0.0) @ [0.0, -1.0, 0.0]
    assert right_wing[2] < 0 and fr.euler_enu_to_ned(0.2, 0.0, 0.0)[0] == 0.2


def test_body_rates_consistent_with_attitude():
    # the same angular velocity seen in the world, computed on both sides of the link
    rng = np.random.default_rng(4)
    for phi, theta, psi in _random_attitudes(50, seed=5):
        w_flu = rng.normal(size=3)
        w_frd = np.array(fr.body_rates_flu_to_frd(*w_flu))
        r_ib = rotation_body_to_world(phi, theta, psi)
        w_world_enu = r_ib @ w_flu
        w_world_ned = fr.rotation_ned_frd(*fr.euler_enu_to_ned(phi, theta, psi)) @ w_frd
        assert np.allclose(fr.ned_to_enu(w_world_ned), w_world_enu, atol=1e-13)


def test_yaw_rate_sign():
    psi, dpsi, dt = 0.3, 0.7, 1e-6
    y0 = fr.euler_enu_to_ned(0.0, 0.0, psi)[2]
    y1 = fr.euler_enu_to_ned(0.0, 0.0, psi + dpsi * dt)[2]
    assert (y1 - y0) / dt == pytest.approx(fr.yaw_rate_enu_to_ned(dpsi), rel=1e-6)


def test_quaternion_matches_rotation():
    for phi, theta, psi in _random_attitudes(50, seed=6):
        roll, pitch, yaw = fr.euler_enu_to_ned(phi, theta, psi)
        w, x, y, z = fr.quaternion_ned_frd(roll, pitch, yaw)
        r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                      [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                      [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
        assert w >= 0 and math.isclose(w * w + x * x + y * y + z * z, 1.0, abs_tol=1e-14)
        assert np.allclose(r, fr.rotation_ned_frd(roll, pitch, yaw), atol=1e-14)
