"""The SITL <-> autopilot link: ports, ids, message choices and scaling (one place).

Only common-dialect MAVLink 2 messages cross this link, so any MAVLink tool can
parse every packet.

=================  ==========  ==========================  =========================================
message            direction   rate                        carries
=================  ==========  ==========================  =========================================
HIL_ACTUATOR_...   AP -> SITL  every control period        controls[0..3] = f_R/17 N, f_L/17 N (0..1),
CONTROLS                                                   tau_aR/1 N m, tau_aL/1 N m (-1..1);
                                                           time_usec = sim time of the frame answered
ATTITUDE           SITL -> AP  every control period        roll, pitch, yaw (NED) and body rates (FRD)
GPS_RAW_INT        SITL -> AP  10 Hz (each DGPS fix)       lat/lon degE7, alt mm, fix DGPS, h/v/vel_acc
HIL_GPS            SITL -> AP  with each GPS_RAW_INT       the same fix's vn, ve, vd (cm/s): GPS_RAW_INT
                                                           has no vertical speed
DEBUG_FLOAT_ARRAY  SITL -> AP  every control period,       "servo_load" (id 1): alpha_R, alpha_L and
                               last of each frame          rates, gamma_1, gamma_2 and rates, sim time;
                                                           its arrival completes a sensor frame
DEBUG_FLOAT_ARRAY  SITL -> AP  every control period        "truth" (id 2): the true 20-state (ENU),
                                                           for the truth-passthrough estimator
HEARTBEAT          both        1 Hz                        liveness (SITL: MAV_TYPE_GENERIC,
                                                           MAV_AUTOPILOT_INVALID, component 25)
STATUSTEXT         SITL -> AP  on events                   crash, autopilot silent, failsafe thrust
=================  ==========  ==========================  =========================================

A frame is the set of sensor messages stamped with one sim time t_k; in lockstep
the SITL advances from t_k to t_k+1 when it receives HIL_ACTUATOR_CONTROLS with
time_usec = t_k, and re-sends frame t_k if no answer comes within
``LOCKSTEP_RESEND_S`` (a lost packet either way).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from .frames import body_rates_flu_to_frd, body_rates_frd_to_flu, euler_enu_to_ned, euler_ned_to_enu

SITL_PORT = 14560                 # UDP port the SITL listens on (127.0.0.1)
SITL_SYSID = 1
SITL_COMPID = mavlink.MAV_COMP_ID_USER1
THRUST_SCALE_N = 17.0             # controls[0..1] = f / 17 N
TORQUE_SCALE_NM = 1.0             # controls[2..3] = tau / 1 N m
LOCKSTEP_RESEND_S = 0.2           # s without an answer before the SITL re-sends a frame
SERVO_LOAD_ID, TRUTH_ID = 1, 2
SERVO_LOAD_NAME, TRUTH_NAME = b"servo_load", b"truth"


def is_autopilot_heartbeat(msg) -> bool:
    """The SITL's peer is whoever sends the autopilot's HEARTBEAT (tilt-rotor, generic autopilot)."""
    return (msg.get_type() == "HEARTBEAT" and msg.type == mavlink.MAV_TYPE_VTOL_TILTROTOR
            and msg.autopilot == mavlink.MAV_AUTOPILOT_GENERIC)


def usec(t: float) -> int:
    """Sim time in microseconds (exact for multiples of 10 ms up to years)."""
    return int(round(t * 1e6))


def encode_actuators(mav: mavlink.MAVLink, t: float, u: np.ndarray, armed: bool = True):
    """HIL_ACTUATOR_CONTROLS for input u = [f_R, f_L, tau_aR, tau_aL] answering frame ``t``."""
    controls = [0.0] * 16
    controls[0] = float(np.clip(u[0] / THRUST_SCALE_N, 0.0, 1.0))
    controls[1] = float(np.clip(u[1] / THRUST_SCALE_N, 0.0, 1.0))
    controls[2] = float(np.clip(u[2] / TORQUE_SCALE_NM, -1.0, 1.0))
    controls[3] = float(np.clip(u[3] / TORQUE_SCALE_NM, -1.0, 1.0))
    mode = mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0
    return mav.hil_actuator_controls_encode(usec(t), controls, mode, 0)


def decode_actuators(msg) -> tuple[float, np.ndarray]:
    """(frame time, u) from HIL_ACTUATOR_CONTROLS; non-finite entries become 0."""
    c = np.array(msg.controls[:4], dtype=float)
    c = np.where(np.isfinite(c), c, 0.0)
    u = np.array([np.clip(c[0], 0, 1) * THRUST_SCALE_N, np.clip(c[1], 0, 1) * THRUST_SCALE_N,
                  np.clip(c[2], -1, 1) * TORQUE_SCALE_NM, np.clip(c[3], -1, 1) * TORQUE_SCALE_NM])
    return msg.time_usec * 1e-6, u


@dataclass(frozen=True)
class SensorFrame:
    """What the autopilot knows at sim time t (ENU/FLU, already converted from the wire)."""

    t: float
    eta: np.ndarray            # phi, theta, psi (rad)
    omega_body: np.ndarray     # body rates FLU (rad/s)
    alpha: np.ndarray          # alpha_R, alpha_L (rad)
    alpha_dot: np.ndarray
    gamma: np.ndarray          # gamma_1, gamma_2 (rad)
    gamma_dot: np.ndarray
    truth: np.ndarray | None = None   # true 20-state when the SITL sends it


def encode_frame(mav: mavlink.MAVLink, t: float, eta, omega_body, alpha, alpha_dot, gamma, gamma_dot,
                 truth: np.ndarray | None = None) -> list:
    """The per-period sensor messages of frame t (GPS is sent separately at 10 Hz)."""
    roll, pitch, yaw = euler_enu_to_ned(*eta)
    p, q, r = body_rates_flu_to_frd(*omega_body)
    ms = int(round(t * 1e3)) & 0xFFFFFFFF
    msgs = [mav.attitude_encode(ms, roll, pitch, yaw, p, q, r)]
    if truth is not None:
        data = list(np.asarray(truth, float)) + [0.0] * (58 - 20)
        msgs.append(mav.debug_float_array_encode(usec(t), TRUTH_NAME, TRUTH_ID, data))
    data = [*alpha, *alpha_dot, *gamma, *gamma_dot, t] + [0.0] * (58 - 9)
    msgs.append(mav.debug_float_array_encode(usec(t), SERVO_LOAD_NAME, SERVO_LOAD_ID, data))
    return msgs


class FrameAssembler:
    """Collects ATTITUDE, "truth" and "servo_load" messages into :class:`SensorFrame`s.

    A frame completes when its "servo_load" array arrives; an ATTITUDE from another
    time is not mixed in (the frame then waits for the matching one). Malformed or
    non-finite data is dropped and counted in ``rejected``.
    """

    def __init__(self):
        self._att: dict[int, tuple] = {}
        self._truth: dict[int, np.ndarray] = {}
        self.rejected = 0

    def feed(self, msg) -> SensorFrame | None:
        kind = msg.get_type()
        if kind == "ATTITUDE":
            vals = (msg.roll, msg.pitch, msg.yaw, msg.rollspeed, msg.pitchspeed, msg.yawspeed)
            if not all(math.isfinite(v) for v in vals):
                self.rejected += 1
                return None
            self._att[msg.time_boot_ms] = vals
            self._trim(self._att)
            return None
        if kind != "DEBUG_FLOAT_ARRAY":
            return None
        data = np.array(msg.data, dtype=float)
        if msg.array_id == TRUTH_ID:
            if np.all(np.isfinite(data[:20])):
                self._truth[msg.time_usec] = data[:20].copy()
                self._trim(self._truth)
            return None
        if msg.array_id != SERVO_LOAD_ID or not np.all(np.isfinite(data[:9])):
            self.rejected += int(msg.array_id == SERVO_LOAD_ID)
            return None
        t = msg.time_usec * 1e-6
        ms = int(round(t * 1e3)) & 0xFFFFFFFF
        att = self._att.pop(ms, None)
        if att is None:
            self.rejected += 1
            return None
        phi, theta, psi = euler_ned_to_enu(*att[:3])
        omega = np.array(body_rates_frd_to_flu(*att[3:]))
        return SensorFrame(t=t, eta=np.array([phi, theta, psi]), omega_body=omega, alpha=data[0:2].copy(),
                           alpha_dot=data[2:4].copy(), gamma=data[4:6].copy(), gamma_dot=data[6:8].copy(),
                           truth=self._truth.pop(msg.time_usec, None))

    @staticmethod
    def _trim(d: dict, keep: int = 8) -> None:
        while len(d) > keep:
            d.pop(next(iter(d)))
