"""Flight modes, control laws and the identity of the autopilot as seen on the wire.

Two independent things describe the vehicle:

* the **flight mode** (:class:`FlightMode`, HEARTBEAT ``custom_mode``): what the
  vehicle is doing -- standing by on the ground, taking off, holding, flying the
  mission, returning, landing, or following a scripted reference (offboard);
* the **control law** (:class:`Law`, parameter ``CTL_LAW``): how it is flown --
  one of the thesis's laws or a plug-in. The law survives mode changes.

Flight modes
------------
``custom_mode`` uses PX4's layout (main mode in byte 2, sub mode in byte 3), the
one MAVSDK decodes and encodes for every non-ArduPilot autopilot, so that
``Telemetry.flight_mode()``, ``Action.hold()``, ``return_to_launch()`` and
``Mission.start_mission()`` work unchanged. Each mode is listed in
AVAILABLE_MODES with its name and, where one exists, its ``MAV_STANDARD_MODE``.

========= ============ ========== ================= ==============================
 name      main / sub   custom     standard mode     behaviour
========= ============ ========== ================= ==============================
 STANDBY   4 / 1        0x01040000 -                 on the ground (PX4 AUTO.READY)
 TAKEOFF   4 / 2        0x02040000 TAKEOFF           climb, settle the swing, hold
 HOLD      4 / 3        0x03040000 POSITION_HOLD     hold a point (also DO_REPOSITION)
 MISSION   4 / 4        0x04040000 MISSION           fly the uploaded mission
 RTL       4 / 5        0x05040000 SAFE_RECOVERY     climb to RTL_ALT, go home, land
 LAND      4 / 6        0x06040000 LAND              set the load down, then land
 OFFBOARD  6 / 0        0x00060000 -                 a scripted reference (sim)
========= ============ ========== ================= ==============================

DO_SET_MODE is accepted in both ways clients send it: PX4-style with param2 the
main mode and param3 the sub mode (MAVSDK), or with param2 the whole
``custom_mode`` and param3 0 (MAVProxy, pymavlink ``set_mode``): see
:func:`custom_mode_from_command`. MAVProxy names modes by ``MAV_TYPE`` only; the
shipped ``custom_mode_map.json`` (:func:`mavproxy_mode_map`) teaches it ours.

Control laws
------------
==== ========== ==============================================================
 no.  name       control law (thesis chapter 4 / 5)
==== ========== ==============================================================
  1   NLPT       nonlinear path tracking, load not controlled (4.79)-(4.80)
  2   NLLS       nonlinear path tracking with load stabilisation (4.83)-(4.84)
  3   PENDULUM   load carried as an inverted pendulum (4.85)-(4.90)
  4   DSTABLE    linear law with D-stability pole placement
  5   HINF       linear H-infinity law
  6   NLSD       NLPT with load-swing damping about the reference's own swing
 7..  (plug-in)  a user's law (``--controller package.module:Class``), in order
==== ========== ==============================================================
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import NamedTuple

from pymavlink.dialects.v20 import all as mavlink   # AVAILABLE_MODES and its enums are in development.xml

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


# ---------------------------------------------------------------------------- flight modes

def px4_custom_mode(main: int, sub: int = 0) -> int:
    """``custom_mode`` of PX4's layout: main mode in byte 2, sub mode in byte 3."""
    return ((int(main) & 0xFF) << 16) | ((int(sub) & 0xFF) << 24)


PX4_MAIN_AUTO, PX4_MAIN_OFFBOARD = 4, 6


class FlightMode(IntEnum):
    """HEARTBEAT ``custom_mode`` numbers: what the vehicle is doing (table in the module docstring)."""

    STANDBY = px4_custom_mode(PX4_MAIN_AUTO, 1)
    TAKEOFF = px4_custom_mode(PX4_MAIN_AUTO, 2)
    HOLD = px4_custom_mode(PX4_MAIN_AUTO, 3)
    MISSION = px4_custom_mode(PX4_MAIN_AUTO, 4)
    RTL = px4_custom_mode(PX4_MAIN_AUTO, 5)
    LAND = px4_custom_mode(PX4_MAIN_AUTO, 6)
    OFFBOARD = px4_custom_mode(PX4_MAIN_OFFBOARD, 0)


class ModeInfo(NamedTuple):
    """One row of the flight-mode table (one AVAILABLE_MODES message)."""

    mode: FlightMode
    name: str                # AVAILABLE_MODES mode_name (<= 34 characters)
    description: str
    standard_mode: int = mavlink.MAV_STANDARD_MODE_NON_STANDARD
    properties: int = 0      # MAV_MODE_PROPERTY bits (0: user selectable, not advanced)


_NOT_SELECTABLE = mavlink.MAV_MODE_PROPERTY_NOT_USER_SELECTABLE

#: The flight modes, in AVAILABLE_MODES order (mode_index = position + 1).
MODES: tuple[ModeInfo, ...] = (
    ModeInfo(FlightMode.STANDBY, "STANDBY", "on the ground, ready to take off"),
    ModeInfo(FlightMode.TAKEOFF, "TAKEOFF", "climb, let the load swing settle, hold",
             mavlink.MAV_STANDARD_MODE_TAKEOFF),
    ModeInfo(FlightMode.HOLD, "HOLD", "hold the current or a commanded point",
             mavlink.MAV_STANDARD_MODE_POSITION_HOLD),
    ModeInfo(FlightMode.MISSION, "MISSION", "fly the uploaded mission", mavlink.MAV_STANDARD_MODE_MISSION),
    ModeInfo(FlightMode.RTL, "RTL", "climb to RTL_ALT, return home, land", mavlink.MAV_STANDARD_MODE_SAFE_RECOVERY),
    ModeInfo(FlightMode.LAND, "LAND", "set the load down, then land and disarm", mavlink.MAV_STANDARD_MODE_LAND),
    ModeInfo(FlightMode.OFFBOARD, "OFFBOARD", "follow a scripted reference (offline runner)",
             properties=_NOT_SELECTABLE),
)
MODE_BY_NUMBER: dict[int, ModeInfo] = {int(m.mode): m for m in MODES}
MODE_BY_NAME: dict[str, ModeInfo] = {m.name: m for m in MODES}
MODE_BY_STANDARD: dict[int, ModeInfo] = {m.standard_mode: m for m in MODES
                                         if m.standard_mode != mavlink.MAV_STANDARD_MODE_NON_STANDARD}
#: Other names users type for a mode (MAVSDK's and PX4's words).
MODE_ALIASES = {"READY": "STANDBY", "LOITER": "HOLD", "POSITION_HOLD": "HOLD", "AUTO": "MISSION",
                "RETURN": "RTL", "RETURN_TO_LAUNCH": "RTL"}


def flight_mode_by_name(name: str) -> ModeInfo | None:
    """The mode row for a name or alias (case-insensitive), None if unknown."""
    key = str(name).strip().upper()
    return MODE_BY_NAME.get(MODE_ALIASES.get(key, key))


def mode_name(custom_mode: int) -> str:
    """Name of a flight mode number, ``'MODE_0x<hex>'`` if unknown."""
    info = MODE_BY_NUMBER.get(int(custom_mode))
    return info.name if info is not None else f"MODE_0x{int(custom_mode) & 0xFFFFFFFF:08x}"


def standard_mode(custom_mode: int) -> int:
    """``MAV_STANDARD_MODE`` of a flight mode (NON_STANDARD if none or unknown)."""
    info = MODE_BY_NUMBER.get(int(custom_mode))
    return info.standard_mode if info is not None else mavlink.MAV_STANDARD_MODE_NON_STANDARD


def custom_mode_from_command(param2: float, param3: float) -> int | None:
    """The ``custom_mode`` a DO_SET_MODE asks for, or None if it names none of ours.

    PX4-style (MAVSDK): param2 the main mode (< 256), param3 the sub mode.
    Whole-number style (MAVProxy, pymavlink ``set_mode``): param2 the ``custom_mode``, param3 0.
    Float32 carries every number of the table exactly (at most 16 significant bits).
    """
    try:
        if not (math.isfinite(param2) and math.isfinite(param3)) or param2 != int(param2) or param3 != int(param3):
            return None
        main, sub = int(param2), int(param3)
    except (TypeError, ValueError, OverflowError):
        return None
    if 0 <= main < 256 and 0 <= sub < 256 and (sub != 0 or main in (PX4_MAIN_AUTO, PX4_MAIN_OFFBOARD)):
        number = px4_custom_mode(main, sub)
        if main == PX4_MAIN_AUTO and sub == 0:
            return None                         # PX4's bare AUTO has no meaning of its own here
    elif sub == 0:
        number = main
    else:
        return None
    return number if number in MODE_BY_NUMBER else None


def mavproxy_mode_map() -> dict:
    """The ``custom_mode_map.json`` that teaches MAVProxy our mode names (keyed by MAV_TYPE)."""
    return {str(int(MAV_TYPE)): {str(int(m.mode)): m.name for m in MODES}}


# ---------------------------------------------------------------------------- control laws

class Law(IntEnum):
    """``CTL_LAW`` numbers of the built-in control laws."""

    NLPT = 1
    NLLS = 2
    PENDULUM = 3
    DSTABLE = 4
    HINF = 5
    NLSD = 6


class LawInfo(NamedTuple):
    """One row of the law table."""

    number: int
    name: str
    description: str


LAWS: tuple[LawInfo, ...] = (
    LawInfo(Law.NLPT, "NLPT", "nonlinear path tracking, load not controlled"),
    LawInfo(Law.NLLS, "NLLS", "nonlinear path tracking with load stabilisation"),
    LawInfo(Law.PENDULUM, "PENDULUM", "load carried as an inverted pendulum"),
    LawInfo(Law.DSTABLE, "DSTABLE", "linear law with D-stability pole placement"),
    LawInfo(Law.HINF, "HINF", "linear H-infinity law"),
    LawInfo(Law.NLSD, "NLSD", "nonlinear path tracking with load-swing damping"),
)
LAW_BY_NUMBER: dict[int, LawInfo] = {int(m.number): m for m in LAWS}
LAW_BY_NAME: dict[str, LawInfo] = {m.name: m for m in LAWS}
DEFAULT_LAW = Law.NLPT
FIRST_PLUGIN_LAW = 7        # plug-in laws are numbered from here, in the order a process registers them


def register_plugin_law(name: str, description: str) -> LawInfo:
    """Add a plug-in law to the law table (once per name) and return its row.

    Its number is the next free one from ``FIRST_PLUGIN_LAW``; ``CTL_LAW`` selects it like the others.
    """
    global LAWS
    key = str(name).upper()[:34]
    if key in LAW_BY_NAME:
        info = LAW_BY_NAME[key]
        if int(info.number) < FIRST_PLUGIN_LAW:
            raise ValueError(f"plug-in law name {name!r} is a built-in law's")
        return info
    number = max(FIRST_PLUGIN_LAW - 1, *LAW_BY_NUMBER) + 1
    info = LawInfo(number, key, description[:100])
    LAWS = LAWS + (info,)
    LAW_BY_NUMBER[number] = info
    LAW_BY_NAME[key] = info
    return info


def law_name(number: int) -> str:
    """Name of a law number, ``'LAW_<n>'`` if unknown."""
    info = LAW_BY_NUMBER.get(int(number))
    return info.name if info is not None else f"LAW_{int(number)}"


# ---------------------------------------------------------------------------- HEARTBEAT and state

_GUIDED = mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
_AUTO = mavlink.MAV_MODE_FLAG_AUTO_ENABLED
_MODE_FLAGS = {
    FlightMode.STANDBY: 0,
    FlightMode.TAKEOFF: _GUIDED | _AUTO,
    FlightMode.HOLD: _GUIDED,
    FlightMode.MISSION: _GUIDED | _AUTO,
    FlightMode.RTL: _GUIDED | _AUTO,
    FlightMode.LAND: _GUIDED | _AUTO,
    FlightMode.OFFBOARD: _GUIDED,
}


def base_mode(mode: FlightMode | int, armed: bool) -> int:
    """HEARTBEAT ``base_mode``: CUSTOM_MODE_ENABLED always, GUIDED/AUTO by mode, SAFETY_ARMED and STABILIZE when armed."""
    try:
        flags = _MODE_FLAGS[FlightMode(int(mode))]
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


class LandedState(IntEnum):
    """EXTENDED_SYS_STATE ``landed_state`` (MAV_LANDED_STATE)."""

    UNDEFINED = mavlink.MAV_LANDED_STATE_UNDEFINED
    ON_GROUND = mavlink.MAV_LANDED_STATE_ON_GROUND
    IN_AIR = mavlink.MAV_LANDED_STATE_IN_AIR
    TAKEOFF = mavlink.MAV_LANDED_STATE_TAKEOFF
    LANDING = mavlink.MAV_LANDED_STATE_LANDING


#: EXTENDED_SYS_STATE ``vtol_state``: the tilt-rotor of the thesis always flies
#: rotor-borne (the rotors tilt for attitude control, never to wing-borne flight).
VTOL_STATE = mavlink.MAV_VTOL_STATE_MC
