"""What the ground-station services need from the autopilot.

The autopilot implements :class:`Vehicle` (structurally: any object with these
methods) and hands it to :class:`autopilot.gcs.services.GcsServices`. Every
method is called from the autopilot's own loop (inside ``services.update``),
so no locking is needed; each must return quickly.

Telemetry is a :class:`Telemetry` snapshot in the project's internal frames
(world ENU relative to home, body FLU, Euler angles of R_IB); the services
convert to NED/FRD and to MAVLink integer units with
:mod:`mavlink_contract.frames` and :mod:`mavlink_contract.geodesy`.

Command methods return a ``MAV_RESULT`` (int) or a bool (``True`` ->
``MAV_RESULT_ACCEPTED``, ``False`` -> ``MAV_RESULT_DENIED``). An exception
raised by a method is caught: the command is answered ``MAV_RESULT_FAILED``
and a STATUSTEXT reports it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, Protocol, Sequence, runtime_checkable

from mavlink_contract.geodesy import Home
from mavlink_contract.mission import MissionItem
from mavlink_contract.modes import FlightMode, LandedState


@dataclass(frozen=True)
class Telemetry:
    """Snapshot of the vehicle state for the periodic MAVLink messages.

    Attributes
    ----------
    time_boot_s : float
        Time since the autopilot started, s (``time_boot_ms``).
    armed : bool
        Motors armed.
    mode : int
        The flight mode (:class:`mavlink_contract.modes.FlightMode`): HEARTBEAT
        ``custom_mode`` and ``base_mode`` flags, CURRENT_MODE.
    landed_state : int
        :class:`mavlink_contract.modes.LandedState` (EXTENDED_SYS_STATE).
    failsafe : bool
        A failsafe is active (HEARTBEAT system_status CRITICAL).
    home : Home
        Origin of the ENU frame and HOME_POSITION.
    p_enu : (3,) floats
        Estimated position relative to home, world ENU, m.
    v_enu : (3,) floats
        Estimated velocity, world ENU, m/s.
    euler : (3,) floats
        ``(phi, theta, psi)`` of R_IB = Rz(psi) Ry(theta) Rx(phi), rad.
    rates_flu : (3,) floats
        Body angular rates (p, q, r), body FLU, rad/s.
    airspeed_m_s : float
        Airspeed, m/s (no wind in the SITL: the ground speed is fine).
    throttle_pct : float
        Mean thrust as a percentage of the maximum, 0..100.
    battery_voltage_v, battery_current_a : float
        Battery state; NaN if unknown (sent as UINT16_MAX / -1).
    battery_remaining_pct : int
        0..100, or -1 if unknown.
    load_pct : float
        Loop load, 0..100 % of the control period used.
    sensors_present, sensors_enabled, sensors_health : int
        MAV_SYS_STATUS_SENSOR bitmasks for SYS_STATUS.
    gps_raw : mapping, optional
        Keyword arguments of GPS_RAW_INT in wire units (``time_usec``,
        ``fix_type``, ``lat``, ``lon``, ``alt``, ``eph``, ``epv``, ``vel``,
        ``cog``, ``satellites_visible`` and optionally the extension fields),
        e.g. ``sitl.gps.GpsFix.gps_raw_int_fields()``. None: no GPS message
        is sent.
    servo_pwm_us : sequence of int
        Up to 16 actuator outputs in microseconds (SERVO_OUTPUT_RAW), e.g.
        the two rotor thrusts and two tilt torques mapped to 1000..2000.
    named_values : mapping of str to float
        Extra scalars sent as NAMED_VALUE_FLOAT (names <= 10 characters),
        e.g. load angles ``gamma1``, ``gamma2`` and estimator states.
    """

    time_boot_s: float = 0.0
    armed: bool = False
    mode: int = int(FlightMode.STANDBY)
    landed_state: int = int(LandedState.UNDEFINED)
    failsafe: bool = False
    home: Home = field(default_factory=Home)
    p_enu: tuple[float, float, float] = (0.0, 0.0, 0.0)
    v_enu: tuple[float, float, float] = (0.0, 0.0, 0.0)
    euler: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rates_flu: tuple[float, float, float] = (0.0, 0.0, 0.0)
    airspeed_m_s: float = 0.0
    throttle_pct: float = 0.0
    battery_voltage_v: float = math.nan
    battery_current_a: float = math.nan
    battery_remaining_pct: int = -1
    load_pct: float = 0.0
    sensors_present: int = 0
    sensors_enabled: int = 0
    sensors_health: int = 0
    gps_raw: Mapping[str, int] | None = None
    servo_pwm_us: Sequence[int] = ()
    named_values: Mapping[str, float] = field(default_factory=dict)


@runtime_checkable
class Vehicle(Protocol):
    """The autopilot as the ground-station services see it.

    Results are ``MAV_RESULT`` ints or bools (see the module docstring).
    """

    def get_mode(self) -> int:
        """Current flight mode number (:class:`mavlink_contract.modes.FlightMode`)."""
        ...

    def set_mode(self, custom_mode: int) -> int | bool:
        """Switch flight mode; ``custom_mode`` is already checked against the mode table."""
        ...

    def takeoff(self, altitude_m: float) -> int | bool:
        """Take off to ``altitude_m`` above home (NaN: the default take-off altitude)."""
        ...

    def land(self, lat_deg: float, lon_deg: float) -> int | bool:
        """Land at a point (NaN: where the vehicle is) and disarm."""
        ...

    def pause_continue(self, resume: bool) -> int | bool:
        """Pause the mission (hold) or resume it (DO_PAUSE_CONTINUE)."""
        ...

    def arm(self, force: bool) -> int | bool:
        """Arm the motors (``force``: skip pre-arm checks, param2 = 21196)."""
        ...

    def disarm(self, force: bool) -> int | bool:
        """Disarm the motors (``force``: even in flight)."""
        ...

    def start_mission(self, first: int, last: int) -> int | bool:
        """Fly the current mission from item ``first`` to ``last`` (inclusive)."""
        ...

    def hold(self) -> int | bool:
        """Hold the current position (mode HOLD)."""
        ...

    def return_to_launch(self) -> int | bool:
        """Return to home and land (mode RTL)."""
        ...

    def reposition(self, lat_deg: float, lon_deg: float, alt_m: float,
                   ground_speed_m_s: float) -> int | bool:
        """Fly to and hold a point (mode HOLD).

        ``alt_m`` is height above the WGS-84 ellipsoid (AMSL in this SITL);
        NaN in any coordinate means "keep the current one"; NaN or a negative
        ``ground_speed_m_s`` means the default speed.
        """
        ...

    def set_mission(self, items: tuple[MissionItem, ...]) -> None:
        """A new mission was uploaded and validated (empty tuple: mission cleared).

        The current item is reset to 0 by the services; the vehicle decides what
        to do if it was flying the old mission (e.g. switch to HOLD).
        """
        ...

    def set_mission_current(self, seq: int) -> int | bool:
        """Make item ``seq`` (already range-checked) the next one to fly."""
        ...

    def telemetry(self) -> Telemetry:
        """The current state snapshot."""
        ...
