"""Mode table and identity of the autopilot as seen on the wire.

Two independent things describe what the vehicle is doing:

* the **custom mode** (HEARTBEAT ``custom_mode``): which control law of the
  thesis flies the vehicle (:class:`CustomMode`). It is chosen with
  ``MAV_CMD_DO_SET_MODE`` (param1 with ``MAV_MODE_FLAG_CUSTOM_MODE_ENABLED``,
  param2 the number below) or the ``SET_MODE`` message, and listed to ground
  stations with ``AVAILABLE_MODES``;
* the **flight activity** (:class:`FlightActivity`): what the law is asked to
  track (hold a point, fly the mission, return home, fly to a reposition
  target). It is commanded with MAV_CMD_NAV_LOITER_UNLIM, MAV_CMD_MISSION_START,
  MAV_CMD_NAV_RETURN_TO_LAUNCH and MAV_CMD_DO_REPOSITION and shows in the
  HEARTBEAT ``base_mode`` flags (:func:`base_mode`) and in
  ``EXTENDED_SYS_STATE`` (:func:`landed_state`).

==== ========== ==============================================================
 no. name       control law (thesis chapter 4 / 5)
==== ========== ==============================================================
  1  NLPT       nonlinear path tracking, load not controlled (4.79)-(4.80)
  2  NLLS       nonlinear path tracking with load stabilisation (4.83)-(4.84)
  3  PENDULUM   load carried as an inverted pendulum (4.85)-(4.90)
  4  DSTABLE    linear law with D-stability pole placement
  5  HINF       linear H-infinity law
  6  NLSD       NLPT with load-swing damping about the reference's own swing
 7.. (plug-in)  a user's law (``--controller package.module:Class``), in order
==== ========== ==============================================================

None of these is a MAVLink *standard* mode (``MAV_STANDARD_MODE``): they are
advertised with ``standard_mode = MAV_STANDARD_MODE_NON_STANDARD``.

Base mode flags by activity (``CUSTOM_MODE_ENABLED`` always set,
``SAFETY_ARMED`` and ``STABILIZE_ENABLED`` when armed):

=========== ======== ======= =================================================
 activity    GUIDED   AUTO    meaning
=========== ======== ======= =================================================
 IDLE        -        -       disarmed / motors off
 HOLD        x        -       hold the current point (NAV_LOITER_UNLIM)
 REPOSITION  x        -       fly to and hold a DO_REPOSITION target
 MISSION     x        x       fly the uploaded mission (MISSION_START)
 RTL         x        x       return to home and hold above it
=========== ======== ======= =================================================
"""

from __future__ import annotations

from enum import IntEnum
from typing import NamedTuple

from pymavlink.dialects.v20 import common as mavlink

#: MAVLink identity of the autopilot.
MAV_TYPE = mavlink.MAV_TYPE_VTOL_TILTROTOR
MAV_AUTOPILOT = mavlink.MAV_AUTOPILOT_GENERIC
DEFAULT_SYSID = 1
DEFAULT_COMPID = mavlink.MAV_COMP_ID_AUTOPILOT1  # 1
DEFAULT_GCS_HOST = "127.0.0.1"
DEFAULT_GCS_PORT = 14550
#: Endpoint the autopilot talks to unless told otherwise.
DEFAULT_GCS_ENDPOINT = f"udpout:{DEFAULT_GCS_HOST}:{DEFAULT_GCS_PORT}"

#: Software version reported in AUTOPILOT_VERSION (same as the package version).
SW_VERSION = (0, 1, 0)
FIRMWARE_VERSION_TYPE = mavlink.FIRMWARE_VERSION_TYPE_DEV


def flight_sw_version(version: tuple[int, int, int] = SW_VERSION,
                      kind: int = FIRMWARE_VERSION_TYPE) -> int:
    """AUTOPILOT_VERSION ``flight_sw_version``: ``major<<24 | minor<<16 | patch<<8 | type``."""
    major, minor, patch = version
    return ((major & 0xFF) << 24) | ((minor & 0xFF) << 16) | ((patch & 0xFF) << 8) | (kind & 0xFF)


class CustomMode(IntEnum):
    """HEARTBEAT ``custom_mode`` numbers: the control law in use."""

    NLPT = 1
    NLLS = 2
    PENDULUM = 3
    DSTABLE = 4
    HINF = 5
    NLSD = 6


class ModeInfo(NamedTuple):
    """One row of the mode table."""

    mode: int          # CustomMode for the built-in laws, FIRST_PLUGIN_MODE.. for plug-ins
    name: str          # AVAILABLE_MODES mode_name (<= 34 characters)
    description: str
    standard_mode: int = mavlink.MAV_STANDARD_MODE_NON_STANDARD
    properties: int = 0  # MAV_MODE_PROPERTY bits (0: user selectable, not advanced)


#: The mode table, in AVAILABLE_MODES order (mode_index = position + 1).
MODES: tuple[ModeInfo, ...] = (
    ModeInfo(CustomMode.NLPT, "NLPT", "nonlinear path tracking, load not controlled"),
    ModeInfo(CustomMode.NLLS, "NLLS", "nonlinear path tracking with load stabilisation"),
    ModeInfo(CustomMode.PENDULUM, "PENDULUM", "load carried as an inverted pendulum"),
    ModeInfo(CustomMode.DSTABLE, "DSTABLE", "linear law with D-stability pole placement"),
    ModeInfo(CustomMode.HINF, "HINF", "linear H-infinity law"),
    ModeInfo(CustomMode.NLSD, "NLSD", "nonlinear path tracking with load-swing damping"),
)
MODE_BY_NUMBER: dict[int, ModeInfo] = {int(m.mode): m for m in MODES}
MODE_BY_NAME: dict[str, ModeInfo] = {m.name: m for m in MODES}
DEFAULT_MODE = CustomMode.NLPT
FIRST_PLUGIN_MODE = 7       # plug-in laws are numbered from here, in the order a process registers them


def register_plugin_mode(name: str, description: str) -> ModeInfo:
    """Add a plug-in law to the mode table (once per name) and return its row.

    The row is listed in AVAILABLE_MODES after the built-in ones and selected with
    DO_SET_MODE like them; its number is the next free one from ``FIRST_PLUGIN_MODE``.
    """
    global MODES
    key = str(name).upper()[:34]
    if key in MODE_BY_NAME:
        info = MODE_BY_NAME[key]
        if int(info.mode) < FIRST_PLUGIN_MODE:
            raise ValueError(f"plug-in law name {name!r} is a built-in mode's")
        return info
    number = max(FIRST_PLUGIN_MODE - 1, *MODE_BY_NUMBER) + 1
    info = ModeInfo(number, key, description[:100])
    MODES = MODES + (info,)
    MODE_BY_NUMBER[number] = info
    MODE_BY_NAME[key] = info
    return info


def mode_name(custom_mode: int) -> str:
    """Name of a custom mode number, ``'MODE_<n>'`` if unknown."""
    info = MODE_BY_NUMBER.get(int(custom_mode))
    return info.name if info is not None else f"MODE_{int(custom_mode)}"


def is_valid_mode(custom_mode) -> bool:
    """True if ``custom_mode`` is a number of the mode table."""
    try:
        return int(custom_mode) == custom_mode and int(custom_mode) in MODE_BY_NUMBER
    except (TypeError, ValueError, OverflowError):
        return False


class FlightActivity(IntEnum):
    """What the control law is asked to track (independent of the custom mode)."""

    IDLE = 0
    HOLD = 1
    REPOSITION = 2
    MISSION = 3
    RTL = 4
    TRAJECTORY = 5     # a scripted reference (the offline runner's scenarios), like an offboard setpoint stream


_GUIDED = mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
_AUTO = mavlink.MAV_MODE_FLAG_AUTO_ENABLED
_ACTIVITY_FLAGS = {
    FlightActivity.IDLE: 0,
    FlightActivity.HOLD: _GUIDED,
    FlightActivity.REPOSITION: _GUIDED,
    FlightActivity.MISSION: _GUIDED | _AUTO,
    FlightActivity.RTL: _GUIDED | _AUTO,
    FlightActivity.TRAJECTORY: _GUIDED,
}


def base_mode(activity: FlightActivity | int, armed: bool) -> int:
    """HEARTBEAT ``base_mode`` flags for an activity and arming state (table above)."""
    try:
        flags = _ACTIVITY_FLAGS[FlightActivity(int(activity))]
    except (ValueError, KeyError, TypeError):
        flags = 0
    flags |= mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if armed:
        flags |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
    return flags


def system_status(armed: bool, failsafe: bool = False) -> int:
    """HEARTBEAT ``system_status``: CRITICAL on failsafe, else ACTIVE if armed, else STANDBY."""
    if failsafe:
        return mavlink.MAV_STATE_CRITICAL
    return mavlink.MAV_STATE_ACTIVE if armed else mavlink.MAV_STATE_STANDBY


def landed_state(armed: bool, airborne: bool) -> int:
    """EXTENDED_SYS_STATE ``landed_state``: IN_AIR while airborne, ON_GROUND otherwise.

    The SITL vehicle spawns hovering, so it is airborne from the start.
    """
    if airborne:
        return mavlink.MAV_LANDED_STATE_IN_AIR
    return mavlink.MAV_LANDED_STATE_ON_GROUND


#: EXTENDED_SYS_STATE ``vtol_state``: the tilt-rotor of the thesis always flies
#: rotor-borne (the rotors tilt for attitude control, never to wing-borne flight).
VTOL_STATE = mavlink.MAV_VTOL_STATE_MC
