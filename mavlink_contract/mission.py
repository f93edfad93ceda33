"""Mission items as they cross the wire, shared by the autopilot and the ground CLI.

:class:`MissionItem` mirrors the MAVLink ``MISSION_ITEM_INT`` message field by
field (``seq, frame, command, current, autocontinue, param1..param4, x, y, z,
mission_type``):

* ``x``/``y`` are latitude/longitude as int32 in 1e-7 degree (degE7) for the
  global frames. For non-positional commands (``MAV_FRAME_MISSION``) they are
  unused by every command this autopilot supports and are normally 0.
* ``z`` is the altitude in metres (float): above home for the ``*_RELATIVE_ALT``
  frames, above mean sea level for ``MAV_FRAME_GLOBAL`` / ``_INT``.
* ``param1..param4`` are floats; NaN is allowed (MAVLink uses NaN for "use the
  default", e.g. waypoint yaw).
* ``mission_type`` is ``MAV_MISSION_TYPE_MISSION`` (0); fence and rally items
  are not handled.

Supported commands (:data:`SUPPORTED_COMMANDS`, numbers from MAV_CMD):

==== ============================ ======================================================
  16 MAV_CMD_NAV_WAYPOINT         p1 hold time s, p2 acceptance radius m, p3 pass radius
                                  m, p4 yaw deg (NaN: keep yaw mode); lat/lon/alt
  19 MAV_CMD_NAV_LOITER_TIME      p1 loiter time s, p2 heading required, p3 radius m,
                                  p4 xtrack; lat/lon/alt
  20 MAV_CMD_NAV_RETURN_TO_LAUNCH no parameters (non-positional)
  21 MAV_CMD_NAV_LAND             p4 yaw; lat/lon (0, 0: where the vehicle is): the
                                  autopilot's landing (set the load down, touch down,
                                  disarm); the mission ends there
  22 MAV_CMD_NAV_TAKEOFF          p1 pitch, p4 yaw; lat/lon/alt. On the ground, the
                                  autopilot's take-off to its altitude (pitch ignored);
                                  in the air, flown like a waypoint
 176 MAV_CMD_DO_SET_MODE          p1 base mode, p2 custom mode, p3 custom sub-mode
 178 MAV_CMD_DO_CHANGE_SPEED      p1 speed type (0 air, 1 ground, 2 climb, 3 descent),
                                  p2 speed m/s (-1 no change, -2 default), p3 throttle %
                                  (-1 no change)
==== ============================ ======================================================

Accepted frames: ``MAV_FRAME_GLOBAL`` (0), ``MAV_FRAME_GLOBAL_RELATIVE_ALT`` (3),
``MAV_FRAME_GLOBAL_INT`` (5), ``MAV_FRAME_GLOBAL_RELATIVE_ALT_INT`` (6) for every
command, and ``MAV_FRAME_MISSION`` (2) for the non-positional commands only
(RTL, DO_SET_MODE, DO_CHANGE_SPEED). Ground stations differ here: QGroundControl
writes DO_* items with frame 2, Mission Planner with the mission's altitude
frame (3); both are accepted.

:func:`validate_item` lists every problem of an item; :func:`mission_result`
gives the single ``MAV_MISSION_RESULT`` an autopilot should answer in
``MISSION_ACK`` (the first problem found, checked in the order: mission type,
command, frame, lat, lon, alt, parameters).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, replace
from typing import NamedTuple

from pymavlink.dialects.v20 import common as mavlink

DEG_E7 = 1e7

# Altitude sanity window (m) for positional items; beyond it INVALID_PARAM7.
ALT_MIN_M = -1000.0
ALT_MAX_M = 10000.0


class CommandInfo(NamedTuple):
    """Display and file-format facts about one supported MAV_CMD."""

    name: str          # short name used by the project's YAML files, e.g. "WAYPOINT"
    mav_name: str      # full MAVLink enum name, e.g. "MAV_CMD_NAV_WAYPOINT"
    positional: bool   # True if x/y/z are latitude/longitude/altitude
    params: tuple      # names of param1..param4 ("" = unused/reserved)
    defaults: tuple    # default values of param1..param4 (NaN allowed)
    description: str


_NAN = float("nan")

#: Supported commands by MAV_CMD number.
SUPPORTED_COMMANDS: dict[int, CommandInfo] = {
    mavlink.MAV_CMD_NAV_WAYPOINT: CommandInfo(
        "WAYPOINT", "MAV_CMD_NAV_WAYPOINT", True,
        ("hold", "accept_radius", "pass_radius", "yaw"), (0.0, 0.0, 0.0, _NAN),
        "fly to lat/lon/alt, hold param1 s, reached within param2 m"),
    mavlink.MAV_CMD_NAV_LOITER_TIME: CommandInfo(
        "LOITER_TIME", "MAV_CMD_NAV_LOITER_TIME", True,
        ("time", "heading_required", "radius", "xtrack"), (0.0, 0.0, 0.0, 0.0),
        "fly to lat/lon/alt and loiter there param1 s"),
    mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: CommandInfo(
        "RETURN_TO_LAUNCH", "MAV_CMD_NAV_RETURN_TO_LAUNCH", False,
        ("", "", "", ""), (0.0, 0.0, 0.0, 0.0),
        "return to home"),
    mavlink.MAV_CMD_NAV_TAKEOFF: CommandInfo(
        "TAKEOFF", "MAV_CMD_NAV_TAKEOFF", True,
        ("pitch", "", "", "yaw"), (0.0, 0.0, 0.0, _NAN),
        "take off to alt (from the ground), else fly to lat/lon/alt"),
    mavlink.MAV_CMD_NAV_LAND: CommandInfo(
        "LAND", "MAV_CMD_NAV_LAND", True,
        ("abort_alt", "land_mode", "", "yaw"), (0.0, 0.0, 0.0, _NAN),
        "land at lat/lon (0, 0: here) and disarm; ends the mission"),
    mavlink.MAV_CMD_DO_SET_MODE: CommandInfo(
        "SET_MODE", "MAV_CMD_DO_SET_MODE", False,
        ("mode", "custom_mode", "custom_submode", ""), (0.0, 0.0, 0.0, 0.0),
        "switch flight mode"),
    mavlink.MAV_CMD_DO_CHANGE_SPEED: CommandInfo(
        "CHANGE_SPEED", "MAV_CMD_DO_CHANGE_SPEED", False,
        ("speed_type", "speed", "throttle", ""), (1.0, -1.0, -1.0, 0.0),
        "set the cruise speed (param2, m/s) for the following legs"),
}

#: Short name -> MAV_CMD number, e.g. ``COMMAND_BY_NAME["WAYPOINT"] == 16``.
COMMAND_BY_NAME: dict[str, int] = {info.name: cmd for cmd, info in SUPPORTED_COMMANDS.items()}

#: Frames whose x/y are latitude/longitude degE7.
GLOBAL_FRAMES = frozenset({
    mavlink.MAV_FRAME_GLOBAL,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink.MAV_FRAME_GLOBAL_INT,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
})
#: Frames whose altitude is relative to home.
RELATIVE_ALT_FRAMES = frozenset({
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
})
#: Every frame the autopilot accepts (MAV_FRAME_MISSION only for non-positional commands).
SUPPORTED_FRAMES = GLOBAL_FRAMES | {mavlink.MAV_FRAME_MISSION}

#: Short names of the supported frames (MAV_FRAME_ prefix dropped).
FRAME_NAMES: dict[int, str] = {
    mavlink.MAV_FRAME_GLOBAL: "GLOBAL",
    mavlink.MAV_FRAME_MISSION: "MISSION",
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT: "GLOBAL_RELATIVE_ALT",
    mavlink.MAV_FRAME_GLOBAL_INT: "GLOBAL_INT",
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: "GLOBAL_RELATIVE_ALT_INT",
}
FRAME_BY_NAME: dict[str, int] = {v: k for k, v in FRAME_NAMES.items()}


def command_name(command: int) -> str:
    """Short display name of a MAV_CMD number (supported or not)."""
    info = SUPPORTED_COMMANDS.get(command)
    if info is not None:
        return info.name
    entry = mavlink.enums["MAV_CMD"].get(command)
    if entry is not None and not entry.name.endswith("ENUM_END"):
        return entry.name.removeprefix("MAV_CMD_")
    return f"CMD_{command}"


def frame_name(frame: int) -> str:
    """Short display name of a MAV_FRAME number (supported or not)."""
    if frame in FRAME_NAMES:
        return FRAME_NAMES[frame]
    entry = mavlink.enums["MAV_FRAME"].get(frame)
    if entry is not None and not entry.name.endswith("ENUM_END"):
        return entry.name.removeprefix("MAV_FRAME_")
    return f"FRAME_{frame}"


def result_name(result: int) -> str:
    """Name of a MAV_MISSION_RESULT value, e.g. ``'MAV_MISSION_UNSUPPORTED_FRAME'``."""
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(result)
    return entry.name if entry is not None else f"MAV_MISSION_RESULT_{result}"


def is_positional(command: int) -> bool:
    """True if the command's x/y/z are a position (unknown commands count as positional)."""
    info = SUPPORTED_COMMANDS.get(command)
    return True if info is None else info.positional


def deg_to_e7(deg: float) -> int:
    """Degrees to degE7, rounded to nearest (ties to even, as ``numpy.rint``)."""
    if not math.isfinite(deg):
        raise ValueError(f"angle {deg!r} is not finite")
    return int(round(deg * DEG_E7))


@dataclass(frozen=True)
class MissionItem:
    """One mission item with ``MISSION_ITEM_INT`` semantics (see module docstring)."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0           # latitude, degE7 (global frames)
    y: int = 0           # longitude, degE7 (global frames)
    z: float = 0.0       # altitude, m
    mission_type: int = mavlink.MAV_MISSION_TYPE_MISSION

    # --- views -----------------------------------------------------------------

    @property
    def lat_deg(self) -> float:
        return self.x / DEG_E7

    @property
    def lon_deg(self) -> float:
        return self.y / DEG_E7

    @property
    def alt_m(self) -> float:
        return self.z

    @property
    def params(self) -> tuple[float, float, float, float]:
        return (self.param1, self.param2, self.param3, self.param4)

    @property
    def positional(self) -> bool:
        return is_positional(self.command)

    @property
    def relative_alt(self) -> bool:
        return self.frame in RELATIVE_ALT_FRAMES

    @property
    def name(self) -> str:
        return command_name(self.command)

    def with_seq(self, seq: int) -> "MissionItem":
        return replace(self, seq=seq)

    def describe(self) -> str:
        """One human-readable line, e.g. for the ground CLI's mission listing."""
        info = SUPPORTED_COMMANDS.get(self.command)
        parts = [f"{self.seq:3d} {self.name}"]
        if self.positional:
            ref = "rel" if self.relative_alt else "AMSL"
            parts.append(f"lat {self.lat_deg:.7f} lon {self.lon_deg:.7f} alt {self.z:.3f} m {ref}")
        if info is not None:
            for pname, v, d in zip(info.params, self.params, info.defaults):
                if pname and not _same(v, d):
                    parts.append(f"{pname} {v:g}")
        else:
            parts.append("params " + " ".join(f"{v:g}" for v in self.params))
        return "  ".join(parts)

    # --- constructors ----------------------------------------------------------

    @classmethod
    def from_degrees(cls, seq: int, command: int, lat: float, lon: float, alt: float,
                     frame: int = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                     param1: float = 0.0, param2: float = 0.0, param3: float = 0.0,
                     param4: float = 0.0, current: int = 0, autocontinue: int = 1) -> "MissionItem":
        """Item from latitude/longitude in degrees (rounded to degE7) and altitude in m."""
        return cls(seq=seq, frame=frame, command=command, current=current,
                   autocontinue=autocontinue, param1=float(param1), param2=float(param2),
                   param3=float(param3), param4=float(param4),
                   x=deg_to_e7(lat), y=deg_to_e7(lon), z=float(alt))

    @classmethod
    def waypoint(cls, seq: int, lat: float, lon: float, alt: float, hold: float = 0.0,
                 accept_radius: float = 0.0, yaw: float = _NAN,
                 frame: int = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT) -> "MissionItem":
        return cls.from_degrees(seq, mavlink.MAV_CMD_NAV_WAYPOINT, lat, lon, alt, frame,
                                param1=hold, param2=accept_radius, param4=yaw)

    @classmethod
    def loiter_time(cls, seq: int, lat: float, lon: float, alt: float, time_s: float,
                    radius: float = 0.0,
                    frame: int = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT) -> "MissionItem":
        return cls.from_degrees(seq, mavlink.MAV_CMD_NAV_LOITER_TIME, lat, lon, alt, frame,
                                param1=time_s, param3=radius)

    @classmethod
    def takeoff(cls, seq: int, lat: float, lon: float, alt: float,
                frame: int = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT) -> "MissionItem":
        return cls.from_degrees(seq, mavlink.MAV_CMD_NAV_TAKEOFF, lat, lon, alt, frame,
                                param4=_NAN)

    @classmethod
    def return_to_launch(cls, seq: int) -> "MissionItem":
        return cls(seq=seq, frame=mavlink.MAV_FRAME_MISSION,
                   command=mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)

    @classmethod
    def change_speed(cls, seq: int, speed: float, speed_type: int = 1,
                     throttle: float = -1.0) -> "MissionItem":
        """DO_CHANGE_SPEED; ``speed_type`` 1 = ground speed (the default here)."""
        return cls(seq=seq, frame=mavlink.MAV_FRAME_MISSION,
                   command=mavlink.MAV_CMD_DO_CHANGE_SPEED,
                   param1=float(speed_type), param2=float(speed), param3=float(throttle))

    @classmethod
    def set_mode(cls, seq: int, mode: int, custom_mode: int = 0,
                 custom_submode: int = 0) -> "MissionItem":
        return cls(seq=seq, frame=mavlink.MAV_FRAME_MISSION, command=mavlink.MAV_CMD_DO_SET_MODE,
                   param1=float(mode), param2=float(custom_mode), param3=float(custom_submode))

    # --- MAVLink messages --------------------------------------------------------

    @classmethod
    def from_msg(cls, msg) -> "MissionItem":
        """From a pymavlink ``MISSION_ITEM_INT`` (or legacy float ``MISSION_ITEM``) message."""
        kind = msg.get_type()
        mission_type = getattr(msg, "mission_type", mavlink.MAV_MISSION_TYPE_MISSION)
        if kind == "MISSION_ITEM_INT":
            x, y = int(msg.x), int(msg.y)
        elif kind == "MISSION_ITEM":
            if msg.frame in GLOBAL_FRAMES:
                x, y = _e7_or_zero(msg.x), _e7_or_zero(msg.y)
            else:
                x, y = int(round(msg.x)), int(round(msg.y))
        else:
            raise TypeError(f"not a mission item message: {kind}")
        return cls(seq=msg.seq, frame=msg.frame, command=msg.command, current=msg.current,
                   autocontinue=msg.autocontinue, param1=float(msg.param1),
                   param2=float(msg.param2), param3=float(msg.param3), param4=float(msg.param4),
                   x=x, y=y, z=float(msg.z), mission_type=mission_type)

    def to_msg(self, mav, target_system: int, target_component: int):
        """Encode as ``MISSION_ITEM_INT`` with a pymavlink ``MAVLink`` object (``conn.mav``)."""
        return mav.mission_item_int_encode(
            target_system, target_component, self.seq, self.frame, self.command,
            self.current, self.autocontinue, self.param1, self.param2, self.param3,
            self.param4, self.x, self.y, self.z, self.mission_type)


def _e7_or_zero(deg: float) -> int:
    try:
        return deg_to_e7(deg)
    except ValueError:
        return 0


def _same(a: float, b: float) -> bool:
    """Equality that treats NaN as equal to NaN."""
    return (a == b) or (isinstance(a, float) and isinstance(b, float)
                        and math.isnan(a) and math.isnan(b))


def items_equal(a: MissionItem, b: MissionItem) -> bool:
    """Field-by-field equality with NaN == NaN (dataclass ``==`` treats NaN != NaN)."""
    return all(_same(getattr(a, f), getattr(b, f)) for f in MissionItem.__dataclass_fields__)


def items_equal_on_wire(a: MissionItem, b: MissionItem) -> bool:
    """Equality at MISSION_ITEM_INT's precision: params and altitude as float32, NaN == NaN."""
    f32 = lambda v: struct.unpack("<f", struct.pack("<f", v))[0]
    for f in MissionItem.__dataclass_fields__:
        x, y = getattr(a, f), getattr(b, f)
        if isinstance(x, float):
            x, y = f32(x), f32(y)
            if not (x == y or (math.isnan(x) and math.isnan(y))):
                return False
        elif x != y:
            return False
    return True


# --- validation ------------------------------------------------------------------

class MissionProblem(NamedTuple):
    """One thing wrong with an item: the MAV_MISSION_RESULT to answer and why."""

    result: int
    message: str

    def __str__(self) -> str:
        return self.message


def validate_item(item: MissionItem) -> list[MissionProblem]:
    """Every problem of ``item`` (empty list: the autopilot accepts it).

    Checks, in order: mission type (MAV_MISSION_INVALID if not MISSION); command
    in :data:`SUPPORTED_COMMANDS` (MAV_MISSION_UNSUPPORTED); frame
    (MAV_MISSION_UNSUPPORTED_FRAME: a global frame, or MAV_FRAME_MISSION for a
    non-positional command); and for positional commands latitude within ±90°
    (INVALID_PARAM5_X), longitude within ±180° (INVALID_PARAM6_Y) and a finite
    altitude within [-1000, 10000] m (INVALID_PARAM7); then parameters: negative
    hold/loiter time (INVALID_PARAM1), negative acceptance radius (INVALID_PARAM2),
    DO_CHANGE_SPEED speed not > 0 and not -1/-2 (INVALID_PARAM2), non-finite
    required parameters (INVALID_PARAMn).
    """
    problems: list[MissionProblem] = []
    add = lambda result, msg: problems.append(MissionProblem(result, msg))  # noqa: E731

    if item.mission_type != mavlink.MAV_MISSION_TYPE_MISSION:
        add(mavlink.MAV_MISSION_INVALID,
            f"mission_type {item.mission_type} not supported (only 0, MISSION)")

    info = SUPPORTED_COMMANDS.get(item.command)
    if info is None:
        add(mavlink.MAV_MISSION_UNSUPPORTED,
            f"unsupported command {item.command} ({command_name(item.command)})")
        positional = True
    else:
        positional = info.positional

    if item.frame not in SUPPORTED_FRAMES or (positional and item.frame not in GLOBAL_FRAMES):
        add(mavlink.MAV_MISSION_UNSUPPORTED_FRAME,
            f"unsupported frame {item.frame} ({frame_name(item.frame)}) for {command_name(item.command)}")

    if positional:
        if not -90 * DEG_E7 <= item.x <= 90 * DEG_E7:
            add(mavlink.MAV_MISSION_INVALID_PARAM5_X,
                f"latitude {item.x / DEG_E7:.7f} deg outside [-90, 90]")
        if not -180 * DEG_E7 <= item.y <= 180 * DEG_E7:
            add(mavlink.MAV_MISSION_INVALID_PARAM6_Y,
                f"longitude {item.y / DEG_E7:.7f} deg outside [-180, 180]")
        if not (math.isfinite(item.z) and ALT_MIN_M <= item.z <= ALT_MAX_M):
            add(mavlink.MAV_MISSION_INVALID_PARAM7,
                f"altitude {item.z} m outside [{ALT_MIN_M:g}, {ALT_MAX_M:g}]")

    cmd = item.command
    p_codes = (mavlink.MAV_MISSION_INVALID_PARAM1, mavlink.MAV_MISSION_INVALID_PARAM2,
               mavlink.MAV_MISSION_INVALID_PARAM3, mavlink.MAV_MISSION_INVALID_PARAM4)
    if cmd in (mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_LOITER_TIME):
        if not (math.isfinite(item.param1) and item.param1 >= 0):
            add(p_codes[0], f"{info.params[0]} {item.param1} s must be >= 0")
    if cmd == mavlink.MAV_CMD_NAV_WAYPOINT:
        if not (math.isfinite(item.param2) and item.param2 >= 0):
            add(p_codes[1], f"accept_radius {item.param2} m must be >= 0")
    elif cmd == mavlink.MAV_CMD_DO_CHANGE_SPEED:
        if not math.isfinite(item.param1):
            add(p_codes[0], f"speed_type {item.param1} is not a number")
        s = item.param2
        if not (math.isfinite(s) and (s > 0 or s in (-1.0, -2.0))):
            add(p_codes[1], f"speed {s} m/s must be > 0 (or -1 no change, -2 default)")
    elif cmd == mavlink.MAV_CMD_DO_SET_MODE:
        for i in range(3):
            if not math.isfinite(item.params[i]):
                add(p_codes[i], f"{info.params[i]} {item.params[i]} is not a number")
    return problems


def mission_result(item: MissionItem) -> int:
    """The MAV_MISSION_RESULT an autopilot should answer for this item (first problem)."""
    problems = validate_item(item)
    return problems[0].result if problems else mavlink.MAV_MISSION_ACCEPTED
