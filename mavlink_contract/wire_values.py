"""The SITL link's values at wire precision, compiled: what a frame's and an answer's messages deliver.

A MAVLink ``float`` field carries its value rounded to float32 and read back exactly: struct's ``"f"``
packing is the C cast (round to nearest, ties to even) and refuses a finite value that rounds beyond
float32's range (``OverflowError``). These kernels round with the same conversion and flag the same
overflow, then decode as :class:`~mavlink_contract.sim_link.SensorFrameDecoder` and the SITL's
decoders do (NED/FRD back to ENU/FLU, the yaw wrapped, the controls clipped), so the offline runner
gets the values of the messages without building them (``tests/test_sim_link.py``: bit for bit over
edge frames, random and awkward answers and whole flights, and the rounding and the wrap against
struct and Python over 50 343 awkward doubles).

:func:`frame_as_received` and :func:`answer_as_received` are called by
:meth:`~mavlink_contract.sim_link.SensorFrameDecoder.received` and
:func:`~mavlink_contract.sim_link.received_answer`, which hold the rest of the decoders' logic.
"""

from __future__ import annotations

import math

import numpy as np

from dynamics.jit import kernel

#: Status bits of the kernels.
OVERFLOW = 1                  # a finite value beyond float32 (the messages' packing raises)
ATTITUDE_NONFINITE = 2        # ATTITUDE's fields received not all finite
SERVO_NONFINITE = 4           # "servo_load"'s nine values received not all finite
TRUTH_NONFINITE = 8           # "truth"'s twenty values received not all finite
TARGET_NONFINITE = 16         # POSITION_TARGET_LOCAL_NED's position received not finite
ESTIMATE_NONFINITE = 32       # LOCAL_POSITION_NED's position received not finite
PRESSURE_REFUSED = 64         # SCALED_PRESSURE sent, its press_abs refused by the decoder (not in (0, 1200) hPa)
TIME_MISMATCH = 128           # time_usec and time_boot_ms of the frame's time disagree: its parts do not meet
TIME_OUT_OF_RANGE = 256       # t not in [0, 1e9) s: converted by the caller (Python's integers and errors)

#: The frame's output vector: the 14 readings (eta, omega_body, alpha, alpha_dot, gamma, gamma_dot), press_abs
#: (NaN when none is sent or it is refused), the 20-state "truth", the time as received (time_usec, in s).
F_READINGS, F_PRESSURE, F_TRUTH, F_T, F_LEN = 0, 14, 15, 35, 36
#: The answer's output vector: the target's ENU position and psi, the estimate's ENU position, u.
A_TARGET, A_PSI, A_ESTIMATE, A_U, A_LEN = 0, 3, 4, 7, 11

_PI, _TWO_PI, _HALF_PI = math.pi, 2.0 * math.pi, math.pi / 2.0


@kernel(inline="always")
def _wire(x):
    """x as a float32 field delivers it."""
    return np.float64(np.float32(x))


@kernel(inline="always")
def _overflow(x, y):
    """OVERFLOW when the finite x became the infinite y on the wire."""
    return OVERFLOW if math.isinf(y) and not math.isinf(x) else 0


@kernel(inline="always")
def _through_float32(values):
    """``values`` rounded in place as float32 fields deliver them: (OVERFLOW or 0, whether all came out finite)."""
    status, finite = 0, True
    for i in range(values.shape[0]):
        y = _wire(values[i])
        status |= _overflow(values[i], y)
        finite = finite and math.isfinite(y)
        values[i] = y
    return status, finite


def wrap_pi(a: float) -> float:
    """:func:`frames.wrap_pi` of a float, the same expression (same bits) without the type dispatch; compiled as
    ``_wrap_pi`` (numba's float modulo is Python's, tested)."""
    return float(_PI - (_PI - a) % _TWO_PI)


_wrap_pi = kernel(inline="always")(wrap_pi)


def clip(v: float, lo: float, hi: float) -> float:
    """v within [lo, hi] (NaN passes); compiled as ``_clip``."""
    return lo if v < lo else hi if v > hi else v


_clip = kernel(inline="always")(clip)


@kernel(inline="always")
def _usec(t):
    """:func:`~mavlink_contract.sim_link.usec` of a t in [0, 1e9) s (``rint`` rounds half to even, as ``round``)."""
    return np.int64(np.rint(t * 1e6))


@kernel(inline="always")
def _msec(t):
    """:func:`~mavlink_contract.sim_link.msec` of a t in [0, 1e9) s."""
    return np.int64(np.rint(t * 1e3)) & 0xFFFFFFFF


@kernel
def frame_as_received(readings, t, pressure, truth, out):
    """A sensor frame through ATTITUDE, SCALED_PRESSURE, "truth" and "servo_load" into ``out`` (F_* layout).

    ``readings``: the frame's 14 readings (F_READINGS: eta, omega_body, alpha, alpha_dot, gamma, gamma_dot).
    Sent as :func:`~mavlink_contract.sim_link.encode_sensor_frame` sends it (roll = phi, pitch = -theta,
    yaw = wrap(pi/2 - psi), rates (p, -q, -r); the servo and load values and t; press_abs only when finite;
    ``truth`` (empty: none)), received as the decoder reads it back: press_abs kept within (0, 1200) hPa, the
    time from ``time_usec``, checked against ``time_boot_ms``. Returns the status bits.
    """
    att = np.empty(6)
    att[0], att[1], att[2] = readings[0], -readings[1], _wrap_pi(_HALF_PI - readings[2])
    att[3], att[4], att[5] = readings[3], -readings[4], -readings[5]
    status, finite = _through_float32(att)
    if not finite:
        status |= ATTITUDE_NONFINITE
    out[0], out[1], out[2] = att[0], -att[1], _wrap_pi(_HALF_PI - att[2])
    out[3], out[4], out[5] = att[3], -att[4], -att[5]
    servo = np.empty(9)
    for i in range(8):
        servo[i] = readings[6 + i]
    servo[8] = t
    overflow, finite = _through_float32(servo)
    status |= overflow
    if not finite:
        status |= SERVO_NONFINITE
    out[6:14] = servo[:8]
    out[F_PRESSURE] = np.nan
    if math.isfinite(pressure):
        y = _wire(pressure)
        status |= _overflow(pressure, y)
        if math.isfinite(y) and 0.0 < y < 1200.0:
            out[F_PRESSURE] = y
        else:
            status |= PRESSURE_REFUSED
    if 0.0 <= t < 1e9:
        t_rx = _usec(t) * 1e-6
        out[F_T] = t_rx
        if _msec(t_rx) != _msec(t):
            status |= TIME_MISMATCH
    else:
        status |= TIME_OUT_OF_RANGE
    received_truth = out[F_TRUTH:F_TRUTH + truth.shape[0]]
    received_truth[:] = truth
    overflow, finite = _through_float32(received_truth)
    status |= overflow
    if not finite:
        status |= TRUTH_NONFINITE
    return status


@kernel
def answer_as_received(ref_pos, ref_vel, ref_psi, has_ref, est_pos, est_vel, u, thrust_n, torque_nm, psi_near, out):
    """An answer through POSITION_TARGET_LOCAL_NED (if ``has_ref``), LOCAL_POSITION_NED and HIL_ACTUATOR_CONTROLS
    into ``out`` (A_* layout). Returns the status bits.

    Sent as :func:`~mavlink_contract.sim_link.encode_position_target`, ``encode_local_position`` and
    ``encode_actuators`` send them (NED (y, x, -z); yaw = wrap(pi/2 - psi); controls u / full scale clipped),
    received as ``decode_position_target`` (psi continued from a finite ``psi_near``; NaN for a non-finite yaw),
    ``decode_local_position`` and ``decode_actuators`` (non-finite controls as 0) read them.
    """
    status = 0
    if has_ref:
        sent = np.empty(7)
        sent[0], sent[1], sent[2] = ref_pos[1], ref_pos[0], -ref_pos[2]
        sent[3], sent[4], sent[5] = ref_vel[1], ref_vel[0], -ref_vel[2]
        sent[6] = _wrap_pi(_HALF_PI - ref_psi)
        status |= _through_float32(sent)[0]
        n, e, d, yaw = sent[0], sent[1], sent[2], sent[6]
        if not math.isfinite(n + e + d):
            status |= TARGET_NONFINITE
        out[A_TARGET], out[A_TARGET + 1], out[A_TARGET + 2] = e, n, -d
        psi = np.nan
        if math.isfinite(yaw):
            psi = _wrap_pi(_HALF_PI - yaw)
            if math.isfinite(psi_near):
                psi = psi_near + _wrap_pi(psi - psi_near)
        out[A_PSI] = psi
    sent = np.empty(6)
    sent[0], sent[1], sent[2] = est_pos[1], est_pos[0], -est_pos[2]
    sent[3], sent[4], sent[5] = est_vel[1], est_vel[0], -est_vel[2]
    status |= _through_float32(sent)[0]
    if not math.isfinite(sent[0] + sent[1] + sent[2]):
        status |= ESTIMATE_NONFINITE
    out[A_ESTIMATE], out[A_ESTIMATE + 1], out[A_ESTIMATE + 2] = sent[1], sent[0], -sent[2]
    for i in range(4):
        full, lo = (thrust_n, 0.0) if i < 2 else (torque_nm, -1.0)
        c = _clip(u[i] / full, lo, 1.0)
        y = _wire(c)
        status |= _overflow(c, y)
        if not math.isfinite(y):
            y = 0.0
        out[A_U + i] = _clip(y, lo, 1.0) * full
    return status
