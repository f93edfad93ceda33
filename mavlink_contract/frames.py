"""ENU/FLU (inside the project) <-> NED/FRD (MAVLink on the wire), in one place.

Inside: world ENU (x east, y north, z up), body FLU (x forward, y left, z up),
attitude R_IB = Rz(psi) Ry(theta) Rx(phi) (``dynamics.kinematics``).
On the wire: world NED, body FRD, attitude R_NED_FRD = Rz(yaw) Ry(pitch) Rx(roll).

The two world frames are related by the constant permutation ``T_NED_ENU``
(north = y, east = x, down = -z) and the two body frames by
``T_FRD_FLU = diag(1, -1, -1)`` (a half turn about the forward axis). Both are
symmetric and their own inverses. Hence

    R_NED_FRD = T_NED_ENU @ R_IB @ T_FLU_FRD.

Writing T_NED_ENU = Rx(pi) Rz(-pi/2), T_FLU_FRD = Rx(pi) and using
Rx(pi) Rz(a) = Rz(-a) Rx(pi), Rx(pi) Ry(a) = Ry(-a) Rx(pi) gives

    R_NED_FRD = Rz(pi/2 - psi) Ry(-theta) Rx(phi),

so roll = phi, pitch = -theta, yaw = pi/2 - psi (wrapped to (-pi, pi]): the
mapping in the model notes is correct, and ``tests/test_frames.py`` checks it
on random attitudes through the rotation matrices. Body rates follow the body
frame: (p, q, r)_FRD = (p, -q, -r)_FLU.

Vector functions take arrays of shape (..., 3) and return new float arrays.
"""

from __future__ import annotations

import math

import numpy as np

from dynamics.kinematics import wrap_angle

# v_ned = T_NED_ENU @ v_enu; symmetric and involutory.
T_NED_ENU = np.array([[0.0, 1.0, 0.0],
                      [1.0, 0.0, 0.0],
                      [0.0, 0.0, -1.0]])
T_ENU_NED = T_NED_ENU
# v_frd = T_FRD_FLU @ v_flu; symmetric and involutory.
T_FRD_FLU = np.diag([1.0, -1.0, -1.0])
T_FLU_FRD = T_FRD_FLU


def wrap_pi(angle):
    """Wrap an angle (rad, float or array) to the half-open interval (-pi, pi], the wire's yaw.

    :func:`dynamics.kinematics.wrap_angle` with ``include_pi=True``.
    """
    return wrap_angle(angle, include_pi=True)


# --- vectors -------------------------------------------------------------------

def enu_to_ned(v_enu) -> np.ndarray:
    """World vector ENU -> NED: ``[n, e, d] = [y, x, -z]`` (position, velocity, acceleration, force)."""
    v = np.asarray(v_enu, dtype=float)
    return np.stack((v[..., 1], v[..., 0], -v[..., 2]), axis=-1)


def enu_to_ned_floats(v_enu) -> tuple[float, float, float]:
    """:func:`enu_to_ned` of one 3-vector as plain floats (for message fields, without numpy)."""
    x, y, z = v_enu
    return float(y), float(x), -float(z)


def ned_floats_to_enu(n: float, e: float, d: float) -> np.ndarray:
    """:func:`ned_to_enu` of one vector given as three floats (message fields), without array stacking."""
    return np.array([e, n, -d], dtype=float)


def ned_to_enu(v_ned) -> np.ndarray:
    """World vector NED -> ENU: ``[x, y, z] = [e, n, -d]``."""
    v = np.asarray(v_ned, dtype=float)
    return np.stack((v[..., 1], v[..., 0], -v[..., 2]), axis=-1)


def flu_to_frd(v_flu) -> np.ndarray:
    """Body vector FLU -> FRD: ``[x, -y, -z]`` (body rates, specific force, body velocity)."""
    v = np.asarray(v_flu, dtype=float)
    return np.stack((v[..., 0], -v[..., 1], -v[..., 2]), axis=-1)


def frd_to_flu(v_frd) -> np.ndarray:
    """Body vector FRD -> FLU: ``[x, -y, -z]``."""
    v = np.asarray(v_frd, dtype=float)
    return np.stack((v[..., 0], -v[..., 1], -v[..., 2]), axis=-1)


def body_rates_flu_to_frd(p, q, r) -> tuple[float, float, float]:
    """Body angular rates FLU -> FRD: ``(p, -q, -r)``, rad/s."""
    return float(p), -float(q), -float(r)


def body_rates_frd_to_flu(p, q, r) -> tuple[float, float, float]:
    """Body angular rates FRD -> FLU: ``(p, -q, -r)``, rad/s."""
    return float(p), -float(q), -float(r)


# --- attitude ------------------------------------------------------------------

def euler_enu_to_ned(phi: float, theta: float, psi: float) -> tuple[float, float, float]:
    """Project Euler angles (R_IB, ENU/FLU) to MAVLink Euler angles (NED/FRD).

    Parameters
    ----------
    phi, theta, psi : float
        Roll, pitch, yaw of R_IB = Rz(psi) Ry(theta) Rx(phi), rad. psi = 0
        points the nose east; positive theta pitches the nose down (about +y,
        the left wing).

    Returns
    -------
    roll, pitch, yaw : float
        Angles of R_NED_FRD = Rz(yaw) Ry(pitch) Rx(roll), rad:
        ``roll = phi``, ``pitch = -theta``, ``yaw = wrap(pi/2 - psi)`` in
        (-pi, pi] (yaw = 0 nose north, positive clockwise seen from above;
        positive pitch is nose up).
    """
    return float(phi), -float(theta), yaw_enu_to_ned(psi)


def euler_ned_to_enu(roll: float, pitch: float, yaw: float,
                     psi_near: float | None = None) -> tuple[float, float, float]:
    """Inverse of :func:`euler_enu_to_ned`.

    Parameters
    ----------
    roll, pitch, yaw : float
        MAVLink NED/FRD Euler angles, rad.
    psi_near : float, optional
        If given, psi is the 2*pi-equivalent closest to this value (keeps an
        unwrapped yaw continuous); otherwise psi is wrapped to (-pi, pi].

    Returns
    -------
    phi, theta, psi : float
        ``phi = roll``, ``theta = -pitch``, ``psi = pi/2 - yaw``, rad.
    """
    return float(roll), -float(pitch), yaw_ned_to_enu(yaw, psi_near)


def yaw_rate_enu_to_ned(psi_dot: float) -> float:
    """Euler yaw rate: ``d(yaw_ned)/dt = -d(psi)/dt``, rad/s."""
    return -float(psi_dot)


def rotation_ned_frd(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R_NED_FRD = Rz(yaw) Ry(pitch) Rx(roll), the MAVLink attitude convention."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def rotation_enu_flu_to_ned_frd(r_ib: np.ndarray) -> np.ndarray:
    """Change of frames of an attitude matrix: R_NED_FRD = T_NED_ENU R_IB T_FLU_FRD."""
    return T_NED_ENU @ np.asarray(r_ib, dtype=float) @ T_FLU_FRD


def quaternion_ned_frd(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Unit quaternion ``[w, x, y, z]`` of R_NED_FRD (MAVLink ATTITUDE_QUATERNION order), w >= 0."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    q = np.array([cr * cp * cy + sr * sp * sy,
                  sr * cp * cy - cr * sp * sy,
                  cr * sp * cy + sr * cp * sy,
                  cr * cp * sy - sr * sp * cy])
    return -q if q[0] < 0 else q


def yaw_enu_to_ned(psi: float) -> float:
    """MAVLink yaw (NED, clockwise from north) of the ENU yaw psi: ``wrap(pi/2 - psi)`` in (-pi, pi]."""
    return wrap_pi(math.pi / 2.0 - psi)


def yaw_ned_to_enu(yaw: float, psi_near: float | None = None) -> float:
    """ENU yaw psi of a MAVLink yaw, wrapped to (-pi, pi] or, with ``psi_near``, the 2*pi-equivalent closest to it."""
    psi = wrap_pi(math.pi / 2.0 - yaw)
    if psi_near is not None and math.isfinite(psi_near):
        psi = psi_near + wrap_pi(psi - psi_near)
    return psi
