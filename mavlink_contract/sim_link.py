"""The SITL <-> autopilot link: ports, ids, message choices and scaling (one place).

Only common-dialect MAVLink 2 messages cross this link, so any MAVLink tool can
parse every packet.

=================  ==========  ==========================  =========================================
message            direction   rate                        carries
=================  ==========  ==========================  =========================================
HIL_ACTUATOR_...   AP -> SITL  every control period        controls[0..3] = f_R/f_max, f_L/f_max (0..1),
CONTROLS                                                   tau_aR/tau_max, tau_aL/tau_max (-1..1), the
                                                           limits of params/vehicle.yaml (ActuatorScale);
                                                           time_usec = sim time of the frame answered
ATTITUDE           SITL -> AP  every control period        roll, pitch, yaw (NED) and body rates (FRD)
SCALED_PRESSURE    SITL -> AP  every control period        press_abs (hPa, ISA of the noisy height AMSL),
                                                           temperature 15 degC: the barometer
GPS_RAW_INT        SITL -> AP  10 Hz (each DGPS fix)       lat/lon degE7, alt mm, fix DGPS, h/v/vel_acc
HIL_GPS            SITL -> AP  with each GPS_RAW_INT       the same fix's vn, ve, vd (cm/s): GPS_RAW_INT
                                                           has no vertical speed
DEBUG_FLOAT_ARRAY  SITL -> AP  every control period,       "servo_load" (id 1): alpha_R, alpha_L and
                               last of each frame          rates, gamma_1, gamma_2 and rates, sim time;
                                                           its arrival completes a sensor frame
DEBUG_FLOAT_ARRAY  SITL -> AP  every control period        "truth" (id 2): the true 20-state (ENU),
                   (sitl.send_truth)                       for the truth-passthrough estimator; with the
                                                           first frame, the surveyed spawn state
POSITION_TARGET_   AP -> SITL  every control period        the reference (NED position, velocity, yaw),
LOCAL_NED                                                  logged by the SITL
LOCAL_POSITION_NED AP -> SITL  every control period        the position/velocity estimate, logged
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

from dynamics.jit import entry_on_first_call

from . import wire_values
from .geodesy import Home, isa_altitude_m
from .gps import GpsFix, GpsFixDecoder, encode_fix
from .wire import FastEncoder, LightDecoder
from .wire_values import clip as _clip
from .wire_values import wrap_pi as _wrap_pi

SITL_PORT = 14560                 # default UDP port the SITL listens on (127.0.0.1)
SITL_SYSID = 1
SITL_COMPID = mavlink.MAV_COMP_ID_USER1
LOCKSTEP_RESEND_S = 0.2           # s without an answer before the SITL re-sends a frame
LOCKSTEP_POLL_S = 0.002           # s either end polls its socket while the peer's packet is due, then sleeps
SERVO_LOAD_ID, TRUTH_ID = 1, 2
SERVO_LOAD_NAME, TRUTH_NAME = b"servo_load", b"truth"
_FLOAT_ARRAY_LEN = 58             # DEBUG_FLOAT_ARRAY.data
_ZEROS = [0.0] * _FLOAT_ARRAY_LEN
_TARGET_MASK = 0b0000110000111000  # POSITION_TARGET_LOCAL_NED: position, velocity and yaw used


def is_autopilot_heartbeat(msg) -> bool:
    """The SITL's peer is whoever sends the autopilot's HEARTBEAT (tilt-rotor, generic autopilot)."""
    return (msg.get_type() == "HEARTBEAT" and msg.type == mavlink.MAV_TYPE_VTOL_TILTROTOR
            and msg.autopilot == mavlink.MAV_AUTOPILOT_GENERIC)


def usec(t: float) -> int:
    """Sim time in microseconds (exact for multiples of 10 ms up to years)."""
    return round(t * 1e6)                # an int (numpy's floats round to one too)


def msec(t: float) -> int:
    """Sim time in milliseconds, wrapped to uint32 (``time_boot_ms``)."""
    return round(t * 1e3) & 0xFFFFFFFF


_HALF_PI = math.pi / 2.0
_F64 = np.dtype(float)


def _ned_floats(v) -> tuple[float, float, float]:
    """:func:`frames.enu_to_ned_floats`: ``(y, x, -z)`` of an ENU 3-vector (array or sequence) as floats."""
    if type(v) is np.ndarray and v.dtype == _F64:
        x, y, z = v.tolist()               # Python floats already
        return y, x, -z
    x, y, z = v.tolist() if type(v) is np.ndarray else v
    return float(y), float(x), -float(z)


# ---------------------------------------------------------------------------- the sensor frame

#: The 14 readings' parts, in :func:`dynamics.kinematics.readings_into` 's order (``wire_values.F_READINGS``):
#: eta | omega_body | alpha | alpha_dot | gamma | gamma_dot (slice objects made once: a slice written out is
#: built again on every use).
READING_PARTS = (slice(0, 3), slice(3, 6), slice(6, 8), slice(8, 10), slice(10, 12), slice(12, 14))
_ETA, _OMEGA_BODY, _ALPHA, _ALPHA_DOT, _GAMMA, _GAMMA_DOT = READING_PARTS
READING_NAMES = ("eta", "omega_body", "alpha", "alpha_dot", "gamma", "gamma_dot")
N_READINGS = 14


@dataclass(slots=True)
class SensorFrame:
    """One control period's readings at sim time t (ENU/FLU), the one type that crosses the link.

    ``readings`` holds the 14 readings in :data:`READING_PARTS` ' order; ``eta``, ``omega_body``, ``alpha``,
    ``alpha_dot``, ``gamma`` and ``gamma_dot`` are views of it (built when read: the link's ends take the vector
    whole). :meth:`of` builds a frame from the six parts, :meth:`with_readings` replaces some of them.

    A value: nothing changes a frame once it is built (not frozen only because a frozen dataclass costs
    three times as much to build, twice per control period).

    The SITL builds it from the plant (``sitl.vehicle.SitlVehicle.sensors``) and
    encodes it with :func:`encode_sensor_frame`; the autopilot gets the same
    fields back from :class:`SensorFrameDecoder`, at wire precision.
    """

    t: float
    readings: np.ndarray               # float (14,): eta | omega_body | alpha | alpha_dot | gamma | gamma_dot
    fixes: tuple[GpsFix, ...] = ()     # DGPS fixes delivered in this period
    truth: np.ndarray | None = None   # true 20-state when the SITL sends it
    pressure_hpa: float = math.nan     # barometer: static pressure (ISA of the height AMSL), NaN if none

    @classmethod
    def of(cls, t: float, eta, omega_body, alpha, alpha_dot, gamma, gamma_dot, fixes: tuple = (),
           truth: np.ndarray | None = None, pressure_hpa: float = math.nan) -> "SensorFrame":
        """The frame of the six readings (array-likes of 3, 3, 2, 2, 2 and 2 values)."""
        return cls(t, _readings_vector(eta, omega_body, alpha, alpha_dot, gamma, gamma_dot), fixes, truth,
                   pressure_hpa)

    def with_readings(self, **parts) -> "SensorFrame":
        """A copy with some of the six readings replaced (``frame.with_readings(eta=...)``); this frame is kept."""
        unknown = set(parts) - set(READING_NAMES)
        if unknown:
            raise TypeError(f"SensorFrame.with_readings: no reading {', '.join(sorted(unknown))}")
        values = [parts[n] if n in parts else getattr(self, n) for n in READING_NAMES]
        return SensorFrame(self.t, _readings_vector(*values), self.fixes, self.truth, self.pressure_hpa)

    eta = property(lambda self: self.readings[_ETA], doc="phi, theta, psi (rad), (2.2).")
    omega_body = property(lambda self: self.readings[_OMEGA_BODY], doc="Body rates FLU (rad/s), W_eta eta_dot (2.39).")
    alpha = property(lambda self: self.readings[_ALPHA], doc="alpha_R, alpha_L (rad).")
    alpha_dot = property(lambda self: self.readings[_ALPHA_DOT], doc="alpha_R, alpha_L rates (rad/s).")
    gamma = property(lambda self: self.readings[_GAMMA], doc="gamma_1, gamma_2 (rad).")
    gamma_dot = property(lambda self: self.readings[_GAMMA_DOT], doc="gamma_1, gamma_2 rates (rad/s).")

    def baro_height_m(self, home: Home) -> float:
        """The barometer's height above home (m), NaN without a reading."""
        return isa_altitude_m(self.pressure_hpa) - home.alt_m if math.isfinite(self.pressure_hpa) else math.nan


def _readings_vector(eta, omega_body, alpha, alpha_dot, gamma, gamma_dot) -> np.ndarray:
    """The six readings as one float vector of :data:`N_READINGS` values (ValueError for a wrong length)."""
    parts = [np.asarray(p, dtype=float).reshape(-1) for p in (eta, omega_body, alpha, alpha_dot, gamma, gamma_dot)]
    sizes = [len(p) for p in parts]
    if sizes != [part.stop - part.start for part in READING_PARTS]:
        raise ValueError(f"a frame's readings ({', '.join(READING_NAMES)}) hold 3, 3, 2, 2, 2, 2 values, got "
                         f"{', '.join(map(str, sizes))}")
    return np.concatenate(parts)


ISA_TEMPERATURE_CDEG = 1500      # SCALED_PRESSURE temperature: the ISA's 15 degC (the SITL has no weather)


def encode_sensor_frame(mav, frame: SensorFrame) -> list:
    """The messages of one frame: its fixes, ATTITUDE, SCALED_PRESSURE, "truth" (if any), then "servo_load" (closes it).

    ``mav`` is a pymavlink ``MAVLink`` (message objects), :data:`wire.MESSAGES`
    (payloads, what the endpoints send) or ``FastEncoder.packets`` (packet bytes):
    the same values either way. Attitude and rates go NED/FRD as
    :func:`frames.euler_enu_to_ned` and :func:`frames.body_rates_flu_to_frd`
    map them (roll = phi, pitch = -theta, yaw = wrap(pi/2 - psi); (p, -q, -r)).
    """
    msgs = encode_fixes(mav, frame.fixes)
    t = frame.t
    ms, us = msec(t), usec(t)
    v = frame.readings.tolist()
    phi, theta, psi, p, q, r = v[:6]
    msgs.append(mav.attitude_encode(ms, phi, -theta, _wrap_pi(_HALF_PI - psi), p, -q, -r))
    if math.isfinite(frame.pressure_hpa):
        msgs.append(mav.scaled_pressure_encode(ms, frame.pressure_hpa, 0.0, ISA_TEMPERATURE_CDEG, 0))
    if frame.truth is not None:
        data = np.asarray(frame.truth, float).tolist() + _ZEROS[:_FLOAT_ARRAY_LEN - 20]
        msgs.append(mav.debug_float_array_encode(us, TRUTH_NAME, TRUTH_ID, data))
    data = v[6:14] + [t] + _ZEROS[:_FLOAT_ARRAY_LEN - 9]
    msgs.append(mav.debug_float_array_encode(us, SERVO_LOAD_NAME, SERVO_LOAD_ID, data))
    return msgs


def encode_fixes(mav, fixes) -> list:
    """The GPS_RAW_INT and HIL_GPS messages of a frame's fixes (:func:`gps.encode_fix`), in order."""
    msgs = []
    for fix in fixes:
        msgs += encode_fix(mav, fix)
    return msgs


class SensorFrameDecoder:
    """Collects the SITL's messages into :class:`SensorFrame` s (the autopilot's side).

    A frame completes when its "servo_load" array arrives; an ATTITUDE from
    another time is not mixed in. Fixes decoded since the last frame ride on
    the next one. Malformed or non-finite data is dropped and counted in
    ``rejected`` (fixes: ``gps.rejected``).
    """

    def __init__(self, home: Home):
        self.gps = GpsFixDecoder(home)
        self._att: dict[int, list[float]] = {}      # by time_boot_ms: roll, -pitch, psi, p, -q, -r (ENU/FLU)
        self._truth: dict[int, np.ndarray] = {}
        self._pressure: dict[int, float] = {}
        self._fixes: list[GpsFix] = []
        self.rejected = 0
        self._by_type = {"GPS_RAW_INT": self._gps, "HIL_GPS": self._gps, "ATTITUDE": self._attitude,
                         "SCALED_PRESSURE": self._scaled_pressure, "DEBUG_FLOAT_ARRAY": self._float_array}
        self._by_class: dict[type, object] = {}   # the handlers of the message classes seen (no get_type call)

    def feed(self, msg) -> SensorFrame | None:
        """One message (pymavlink or :class:`wire.LightMessage`); the frame once its "servo_load" arrived."""
        handler = self._by_class.get(type(msg))
        if handler is None:
            handler = self._by_class[type(msg)] = self._by_type.get(msg.get_type(), _ignored)
        return handler(msg)

    def _gps(self, msg) -> None:
        fix = self.gps.feed(msg)
        if fix is not None:
            self._fixes.append(fix)

    def _attitude(self, msg) -> None:
        """Kept for its frame, ENU/FLU as :func:`frames.euler_ned_to_enu` and :func:`frames.body_rates_frd_to_flu`
        map it (phi = roll, theta = -pitch, psi = wrap(pi/2 - yaw); (p, -q, -r))."""
        roll, pitch, yaw, p, q, r = msg.roll, msg.pitch, msg.yaw, msg.rollspeed, msg.pitchspeed, msg.yawspeed
        if not _all_finite((roll, pitch, yaw, p, q, r)):
            self.rejected += 1
            return
        att = self._att
        att[msg.time_boot_ms] = [roll, -pitch, _wrap_pi(_HALF_PI - yaw), p, -q, -r]
        if len(att) > _KEEP:
            _trim(att)

    def _scaled_pressure(self, msg) -> None:
        press = msg.press_abs
        if math.isfinite(press) and 0.0 < press < 1200.0:
            self._pressure[msg.time_boot_ms] = float(press)
            if len(self._pressure) > _KEEP:
                _trim(self._pressure)
        else:
            self.rejected += 1

    def _float_array(self, msg) -> SensorFrame | None:
        """ "truth" is kept for its frame; "servo_load" completes the frame of its time."""
        array_id = msg.array_id
        if array_id == TRUTH_ID:
            truth = msg.data[:20]
            if _all_finite(truth):
                self._truth[msg.time_usec] = np.array(truth, dtype=float)
                if len(self._truth) > _KEEP:
                    _trim(self._truth)
            return None
        if array_id != SERVO_LOAD_ID:
            return None
        values = msg.data[:9]
        if not _all_finite(values):
            self.rejected += 1
            return None
        time_usec = msg.time_usec
        t = time_usec * 1e-6
        ms = msec(t)
        readings = self._att.pop(ms, None)
        if readings is None:
            self.rejected += 1
            return None
        readings += values[:8]
        return SensorFrame(t, np.array(readings, dtype=float), self._take_fixes(), self._truth.pop(time_usec, None),
                           self._pressure.pop(ms, math.nan))

    def received(self, frame: SensorFrame) -> SensorFrame | None:
        """The frame :meth:`feed` completes from :func:`encode_sensor_frame` 's messages of ``frame``, fed in order
        (the fixes' messages already fed: their fixes ride on it), without the messages: the values at wire
        precision, the same bits and the same rejections.

        What the offline runner hands the autopilot (``tests/test_sim_link.py`` checks it against :meth:`feed`
        frame by frame, and the flight logs of both paths are the same). None where :meth:`feed` completes no
        frame: a non-finite attitude or servo value (counted in ``rejected``).
        """
        truth, readings = frame.truth, np.ascontiguousarray(frame.readings, dtype=float)
        if truth is not None:
            truth = np.ascontiguousarray(truth, dtype=float)
            if truth.shape != (20,):
                raise ValueError(f"a frame's truth holds the 20-state, got shape {truth.shape}")
        if readings.shape != (N_READINGS,):
            raise ValueError(f"a frame's readings hold {N_READINGS} values, got shape {readings.shape}")
        t = float(frame.t)
        v = np.empty(wire_values.F_LEN)
        status = _frame_as_received(readings, t, float(frame.pressure_hpa), _NO_TRUTH if truth is None else truth, v)
        if not status:                     # nothing refused, t in range: the usual frame
            t_rx = v.item(wire_values.F_T)
        else:
            t_rx = self._time_received(status, t, v)
            if t_rx is None:
                return None
        if truth is not None:
            truth = None if status & wire_values.TRUTH_NONFINITE else v[_TRUTH_PART]
        return SensorFrame(t_rx, v[_READINGS_PART], self._take_fixes(), truth, v.item(wire_values.F_PRESSURE))

    def _take_fixes(self) -> tuple[GpsFix, ...]:
        """The fixes decoded since the last frame, for the frame that completes now."""
        if not self._fixes:
            return ()
        fixes, self._fixes = tuple(self._fixes), []
        return fixes

    def _time_received(self, status: int, t: float, v: np.ndarray) -> float | None:
        """:meth:`received` 's frame time from ``frame_as_received`` 's nonzero ``status``, the rejections counted;
        None where :meth:`feed` completes no frame (OverflowError where the packing raises)."""
        if status & wire_values.OVERFLOW:
            raise OverflowError(_FLOAT32_OVERFLOW)
        if status & wire_values.PRESSURE_REFUSED:
            self.rejected += 1
        if status & wire_values.ATTITUDE_NONFINITE:   # ATTITUDE dropped, then "servo_load" dropped or without it
            self.rejected += 2
            return None
        if status & wire_values.TIME_OUT_OF_RANGE:
            t_rx = usec(t) * 1e-6
            mismatch = msec(t_rx) != msec(t)
        else:
            t_rx, mismatch = v.item(wire_values.F_T), status & wire_values.TIME_MISMATCH
        if status & wire_values.SERVO_NONFINITE or mismatch:
            self.rejected += 1
            return None
        return t_rx


_NO_TRUTH = np.empty(0)
#: wire_values.frame_as_received at SensorFrameDecoder.received's one call site: the frame's vectors converted and
#: checked there, the output a new vector
_frame_as_received = entry_on_first_call(wire_values.frame_as_received, globals(), "_frame_as_received")
_READINGS_PART = slice(wire_values.F_READINGS, wire_values.F_READINGS + N_READINGS)
_TRUTH_PART = slice(wire_values.F_TRUTH, wire_values.F_T)
_FLOAT32_OVERFLOW = "float too large to pack with f format"      # struct's error, as the messages' packing raises it


_KEEP = 8      # frames' parts kept waiting for their "servo_load"


def _ignored(msg) -> None:
    """A message the frames do not use."""


def _trim(d: dict, keep: int = _KEEP) -> None:
    while len(d) > keep:
        d.pop(next(iter(d)))


def _all_finite(values) -> bool:
    """All finite, for float32 wire values: their sum overflows no double, so inf or NaN anywhere shows in it."""
    return math.isfinite(sum(values))


# ---------------------------------------------------------------------------- the command

@dataclass(frozen=True)
class ActuatorScale:
    """Full scale of HIL_ACTUATOR_CONTROLS: controls[0..1] = f / thrust_n, controls[2..3] = tau / torque_nm.

    Both ends take it from the vehicle's actuator limits (``params/vehicle.yaml``
    ``thrust_max``, ``servo_torque_max``, section 2.6), so a changed limit is the
    same on the wire, in the SITL and in the offline runner.
    """

    thrust_n: float = 17.0
    torque_nm: float = 1.0

    def __post_init__(self):
        object.__setattr__(self, "thrust_n", float(self.thrust_n))      # floats, as the compiled decoder takes them
        object.__setattr__(self, "torque_nm", float(self.torque_nm))

    @classmethod
    def of(cls, params) -> "ActuatorScale":
        """The scale of a :class:`dynamics.params.VehicleParams`."""
        return cls(float(params.thrust_max), float(params.servo_torque_max))


_ZERO_CONTROLS = [0.0] * 12      # HIL_ACTUATOR_CONTROLS.controls[4..15], unused
_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def encode_actuators(mav, t: float, u: np.ndarray, scale: ActuatorScale, armed: bool = True):
    """HIL_ACTUATOR_CONTROLS for input u = [f_R, f_L, tau_aR, tau_aL] (2.60) answering frame ``t``."""
    f, tau = scale.thrust_n, scale.torque_nm
    u0, u1, u2, u3 = u[:4].tolist() if type(u) is np.ndarray else (float(x) for x in u[:4])
    controls = [_clip(u0 / f, 0.0, 1.0), _clip(u1 / f, 0.0, 1.0),
                _clip(u2 / tau, -1.0, 1.0), _clip(u3 / tau, -1.0, 1.0)] + _ZERO_CONTROLS
    return mav.hil_actuator_controls_encode(usec(t), controls, _ARMED if armed else 0, 0)


def decode_actuators(msg, scale: ActuatorScale) -> tuple[float, np.ndarray]:
    """(frame time, u) from HIL_ACTUATOR_CONTROLS; non-finite entries become 0."""
    c = msg.controls[:4]
    if not _all_finite(c):
        c = [v if math.isfinite(v) else 0.0 for v in c]
    f, tau = scale.thrust_n, scale.torque_nm
    u = np.array([_clip(c[0], 0.0, 1.0) * f, _clip(c[1], 0.0, 1.0) * f,
                  _clip(c[2], -1.0, 1.0) * tau, _clip(c[3], -1.0, 1.0) * tau])
    return msg.time_usec * 1e-6, u


# ---------------------------------------------------------------------------- reference and estimate

def encode_position_target(mav, t: float, pos_enu, vel_enu, psi: float):
    """POSITION_TARGET_LOCAL_NED of a reference (ENU position, velocity, yaw psi; NED as :mod:`frames` maps them)."""
    return mav.position_target_local_ned_encode(msec(t), _FRAME_LOCAL_NED, _TARGET_MASK,
                                                *_ned_floats(pos_enu), *_ned_floats(vel_enu),
                                                0.0, 0.0, 0.0, _wrap_pi(_HALF_PI - psi), 0.0)


_FRAME_LOCAL_NED = mavlink.MAV_FRAME_LOCAL_NED


def decode_position_target(msg, psi_near: float | None = None) -> tuple[np.ndarray, float] | None:
    """(ENU position, psi) of POSITION_TARGET_LOCAL_NED; None if the position is not finite.

    ``psi_near`` keeps a logged yaw continuous (the 2*pi-equivalent closest to it).
    """
    p = _enu_or_none(msg)
    if p is None:
        return None
    yaw = msg.yaw
    if not math.isfinite(yaw):
        return p, float("nan")
    psi = _wrap_pi(_HALF_PI - yaw)                  # frames.yaw_ned_to_enu, inlined
    if psi_near is not None and math.isfinite(psi_near):
        psi = psi_near + _wrap_pi(psi - psi_near)
    return p, psi


def _enu_or_none(msg) -> np.ndarray | None:
    """The ENU position of a message's NED x, y, z fields (:func:`frames.ned_to_enu`), None if not finite."""
    n, e, d = msg.x, msg.y, msg.z
    if not math.isfinite(n + e + d):               # float32 fields: no overflow, inf/NaN show in the sum
        return None
    return np.array([e, n, -d])


def encode_local_position(mav, t: float, pos_enu, vel_enu):
    """LOCAL_POSITION_NED of an estimate (ENU position and velocity)."""
    return mav.local_position_ned_encode(msec(t), *_ned_floats(pos_enu), *_ned_floats(vel_enu))


def decode_local_position(msg) -> np.ndarray | None:
    """ENU position of LOCAL_POSITION_NED; None if not finite."""
    return _enu_or_none(msg)


@dataclass(slots=True)
class Answer:
    """The values of one answer's messages as the autopilot sends them (ENU): the input ``u`` answering frame
    ``t`` (HIL_ACTUATOR_CONTROLS), the reference (POSITION_TARGET_LOCAL_NED; ``ref_pos`` None before there is
    one) and the estimate (LOCAL_POSITION_NED). The offline runner passes it in place of the messages; the
    SITL's end reads it with :func:`received_answer`, the values its decoders would give."""

    t: float
    u: np.ndarray
    ref_pos: np.ndarray | None
    ref_vel: np.ndarray | None
    ref_psi: float
    est_pos: np.ndarray
    est_vel: np.ndarray


def received_answer(a: Answer, scale: ActuatorScale, psi_near: float | None = None):
    """(target, estimate, t, u) as the SITL decodes the answer's messages without them: :func:`decode_position_target`
    (None without a reference), :func:`decode_local_position` and :func:`decode_actuators` of the messages
    :func:`encode_position_target`, :func:`encode_local_position` and :func:`encode_actuators` make of ``a``.

    The float fields at float32 as their packing delivers them, the same overflow error
    (:func:`wire_values.answer_as_received`), the time from ``time_usec``.
    """
    has_ref = a.ref_pos is not None
    ref_pos = np.ascontiguousarray(a.ref_pos, dtype=float) if has_ref else _NO_VECTOR
    ref_vel = np.ascontiguousarray(a.ref_vel, dtype=float) if has_ref else _NO_VECTOR
    est_pos, est_vel = np.ascontiguousarray(a.est_pos, dtype=float), np.ascontiguousarray(a.est_vel, dtype=float)
    u = np.ascontiguousarray(a.u, dtype=float)
    if ref_pos.shape != (3,) or ref_vel.shape != (3,) or est_pos.shape != (3,) or est_vel.shape != (3,) \
            or u.shape != (4,):
        raise ValueError(f"an answer holds 3-vectors and 4 inputs, got shapes {ref_pos.shape}, {ref_vel.shape}, "
                         f"{est_pos.shape}, {est_vel.shape} and {u.shape}")
    out = np.empty(wire_values.A_LEN)
    status = _answer_as_received(ref_pos, ref_vel, float(a.ref_psi) if has_ref else math.nan, has_ref, est_pos,
                                 est_vel, u, scale.thrust_n, scale.torque_nm,
                                 math.nan if psi_near is None else float(psi_near), out)
    if status & wire_values.OVERFLOW:
        raise OverflowError(_FLOAT32_OVERFLOW)
    target = None
    if has_ref and not status & wire_values.TARGET_NONFINITE:
        target = out[_TARGET_PART], out.item(wire_values.A_PSI)
    estimate = None if status & wire_values.ESTIMATE_NONFINITE else out[_ESTIMATE_PART]
    return target, estimate, usec(a.t) * 1e-6, out[_U_PART]


_TARGET_PART, _ESTIMATE_PART, _U_PART = (slice(wire_values.A_TARGET, wire_values.A_PSI),
                                       slice(wire_values.A_ESTIMATE, wire_values.A_U),
                                       slice(wire_values.A_U, wire_values.A_LEN))
_NO_VECTOR = np.zeros(3)
_NO_VECTOR.flags.writeable = False      # as a Reference's vectors: one compiled signature either way
#: wire_values.answer_as_received at received_answer's one call site: the answer's vectors converted and checked
#: there, the output a new vector
_answer_as_received = entry_on_first_call(wire_values.answer_as_received, globals(), "_answer_as_received")


# ---------------------------------------------------------------------------- bytes

class WireCodec:
    """MAVLink 2 bytes of one end of the link: ``pack`` what it sends, ``unpack`` what it receives.

    Tests and tools pass messages through a pair of these to get exactly the values
    the UDP pair exchanges (the offline runner skips the framing with
    :class:`wire.PayloadLink`, tested equal); the codec is the one
    :class:`runtime.udp.MavUdp` uses (:mod:`mavlink_contract.wire`):
    ``pack`` takes pymavlink messages, :class:`wire.Encoded` payloads and
    :class:`wire.LightMessage` s; ``unpack`` returns light messages.
    """

    def __init__(self, sysid: int, compid: int):
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self._encoder = FastEncoder(sysid, compid)
        self._decoder = LightDecoder()

    def pack(self, msgs) -> bytes:
        return self._encoder.pack_many(msgs)

    def unpack(self, data: bytes) -> list:
        return self._decoder.parse(data)
