"""Mission files: QGroundControl ``.plan``, ``QGC WPL 110`` and the project's YAML.

All three formats load to, and save from, a :class:`Mission`: a list of
:class:`~mavlink_contract.mission.MissionItem` (``MISSION_ITEM_INT`` semantics,
numbered ``seq = 0..n-1`` in file order) plus an optional planned home
``(lat, lon, alt)`` in degrees, degrees and metres AMSL.

API::

    load_mission(path, fmt=None, strict=True) -> Mission
    save_mission(mission, path, fmt=None) -> None
    convert(in_path, out_path, strict=True) -> Mission
    loads_mission(text, fmt, name="<string>", strict=True) -> Mission
    dumps_mission(mission, fmt) -> str
    detect_format(path, text=None) -> "plan" | "wpl" | "yaml"

The format is chosen from the extension (``.plan``; ``.waypoints``/``.txt``;
``.yaml``/``.yml``); for any other extension the content is sniffed (a
``QGC WPL`` header, JSON with ``"fileType": "Plan"``, a YAML mapping with
``items``). Every problem with the input raises :class:`MissionFileError` (a
``ValueError``) whose one-line message names the file, the place (``line N``
for WPL and for JSON/YAML syntax errors, ``mission.items[i]`` / ``items[i]``
with a 0-based index for plan/YAML) and the problem. Loaded items are checked
with :func:`~mavlink_contract.mission.validate_item`: unsupported frame,
latitude outside ±90, longitude outside ±180, absurd altitude and bad
parameters are always errors; a command outside the supported set is an
error unless ``strict=False`` (then it is passed through, e.g. for converting
someone else's mission file).

How the 7 MAVLink parameters map to an item: params 1-4 are ``param1..4``;
param 7 is ``z``; params 5/6 are latitude/longitude in degrees (``x``/``y`` =
round(deg * 1e7)) for the global frames, and the plain integer ``x``/``y`` for
``MAV_FRAME_MISSION`` (none of the supported non-positional commands uses them).
A NaN/null param 5/6 of a non-positional item becomes 0. A home of lat = lon = 0
means "no home" (as in ArduPilot) in both the ``.plan`` and WPL formats.

QGroundControl ``.plan`` (JSON)
-------------------------------
``{"fileType": "Plan", "version": 1, "groundStation": ..., "mission": {...},
"geoFence": {"version": 2, "polygons": [], "circles": []},
"rallyPoints": {"version": 2, "points": []}}`` with ``mission`` =
``{"version": 2, "firmwareType", "vehicleType", "cruiseSpeed", "hoverSpeed",
"plannedHomePosition": [lat, lon, alt], "items": [...]}``. Each item is a
``SimpleItem``: ``{"type": "SimpleItem", "command", "frame", "params": [7 values,
null for NaN], "autoContinue", "doJumpId" (seq + 1, ignored on reading),
"AMSLAltAboveTerrain": null}`` (positional items in frames 0/3 also get QGC's
``Altitude``/``AltitudeMode``, ignored on reading). ``ComplexItem`` (survey,
corridor scan, structure scan) is refused: expand it in QGC first. Fence and
rally points are written empty and ignored on reading. We write
``firmwareType`` 0 (MAV_AUTOPILOT_GENERIC) and ``vehicleType`` 21
(MAV_TYPE_VTOL_TILTROTOR).

QGC WPL 110 (``.waypoints`` / ``.txt``, MAVProxy / Mission Planner)
-------------------------------------------------------------------
First line ``QGC WPL 110``; then one item per line, 12 tab-separated fields
``seq current frame command p1 p2 p3 p4 lat lon alt autocontinue``. Following
MAVProxy and Mission Planner (ArduPilot numbering), the line with seq 0 is the
*home position*, not a mission item: it becomes ``Mission.home`` and the lines
seq 1..n become items 0..n-1. Sequence numbers must be consecutive from 0.
On reading, fields may be separated by any whitespace, and blank lines and
lines starting with ``#`` are skipped. On writing, seq 0 is the home line
(``0 1 0 16 0 0 0 0 lat lon alt 1``, all zeros without a home), latitudes and
longitudes are written with 7 decimals (exactly the degE7 value) and NaN as
``NaN``.

Project YAML (``.yaml`` / ``.yml``)
-----------------------------------
A readable form with short names::

    format: tiltrotor-mission        # optional
    version: 1                       # optional
    description: 2.5 m square        # optional
    home: {lat: -19.869, lon: -43.965, alt: 800.0}     # optional, alt m AMSL
    cruise_speed: 0.5                # optional, m/s (plan's cruiseSpeed)
    hover_speed: 0.5                 # optional, m/s (plan's hoverSpeed)
    items:
      - {command: CHANGE_SPEED, speed: 0.5}
      - {command: WAYPOINT, lat: -19.869, lon: -43.965, alt: 10.0, frame: GLOBAL_RELATIVE_ALT,
         hold: 0.0, accept_radius: 0.2}
      - {command: RETURN_TO_LAUNCH}

Item keys:

* ``command`` (required): a short name (``WAYPOINT``, ``LOITER_TIME``,
  ``RETURN_TO_LAUNCH``, ``TAKEOFF``, ``LAND``, ``SET_MODE``, ``CHANGE_SPEED``), the full
  ``MAV_CMD_...`` name, or the MAV_CMD number.
* ``frame``: short name (``GLOBAL``, ``GLOBAL_RELATIVE_ALT``, ``GLOBAL_INT``,
  ``GLOBAL_RELATIVE_ALT_INT``, ``MISSION``), ``MAV_FRAME_...`` name or number;
  default ``GLOBAL_RELATIVE_ALT`` for positional commands, ``MISSION`` otherwise.
* ``lat``, ``lon`` (degrees), ``alt`` (m): required for positional commands.
* named parameters (defaults in brackets):
  WAYPOINT ``hold`` [0] s, ``accept_radius`` [0] m, ``pass_radius`` [0] m,
  ``yaw`` [NaN] deg; LOITER_TIME ``time`` [0] s, ``heading_required`` [0],
  ``radius`` [0] m, ``xtrack`` [0]; TAKEOFF ``pitch`` [0], ``yaw`` [NaN];
  LAND ``abort_alt`` [0] m, ``land_mode`` [0], ``yaw`` [NaN];
  SET_MODE ``mode`` [0], ``custom_mode`` [0], ``custom_submode`` [0];
  CHANGE_SPEED ``speed_type`` [1 = ground speed], ``speed`` [-1 = no change]
  m/s, ``throttle`` [-1 = no change].
* ``param1`` .. ``param7``: raw parameters, for unnamed slots and commands
  outside the table (``param5..7`` are the same as ``lat/lon/alt``).
* ``current`` [false], ``autocontinue`` [true].

Unknown keys are errors (they are almost always typos). NaN is ``.nan``.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from decimal import Decimal
from pathlib import Path
from typing import Any, NamedTuple

import yaml
from pymavlink.dialects.v20 import common as mavlink

from mavlink_contract.mission import (
    COMMAND_BY_NAME,
    FRAME_BY_NAME,
    FRAME_NAMES,
    GLOBAL_FRAMES,
    SUPPORTED_COMMANDS,
    SUPPORTED_FRAMES,
    MissionItem,
    deg_to_e7,
    is_positional,
    validate_item,
)

__all__ = [
    "Home", "Mission", "MissionFileError", "FORMATS", "EXTENSIONS",
    "detect_format", "load_mission", "loads_mission", "save_mission", "dumps_mission",
    "convert",
]

FORMATS = ("plan", "wpl", "yaml")
EXTENSIONS = {".plan": "plan", ".waypoints": "wpl", ".txt": "wpl", ".yaml": "yaml", ".yml": "yaml"}
WPL_HEADER = "QGC WPL 110"
YAML_FORMAT_TAG = "tiltrotor-mission"

_NAN = float("nan")


class MissionFileError(ValueError):
    """Bad mission file. ``str()`` is one line: ``<file>: <where>: <problem>``."""

    def __init__(self, path, problem: str, line: int | None = None, where: str | None = None):
        self.path = str(path)
        self.problem = problem
        self.line = line
        self.where = where
        loc = where if where is not None else (f"line {line}" if line is not None else None)
        if where is not None and line is not None:
            loc = f"line {line}: {where}"
        msg = f"{self.path}: {loc}: {problem}" if loc else f"{self.path}: {problem}"
        super().__init__(" ".join(msg.split("\n")))


class Home(NamedTuple):
    """Planned home position: degrees, degrees, metres AMSL."""

    lat: float
    lon: float
    alt: float


@dataclass
class Mission:
    """Mission items (``seq`` 0..n-1) plus optional planned home and speeds."""

    items: list[MissionItem] = field(default_factory=list)
    home: Home | None = None
    cruise_speed: float | None = None   # m/s, QGC plan cruiseSpeed
    hover_speed: float | None = None    # m/s, QGC plan hoverSpeed
    description: str | None = None


# --- the 7-parameter form shared by all formats ------------------------------------

def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _item_params(item: MissionItem) -> list[float]:
    """params 1-7 as they appear in a file (degrees for global-frame lat/lon)."""
    if item.frame in GLOBAL_FRAMES:
        p5, p6 = item.x / 1e7, item.y / 1e7
    else:
        p5, p6 = float(item.x), float(item.y)
    return [item.param1, item.param2, item.param3, item.param4, p5, p6, float(item.z)]


def _to_x(v: float, frame: int, positional: bool, what: str) -> int:
    if not math.isfinite(v):
        if positional and frame in GLOBAL_FRAMES:
            raise ValueError(f"{what} {v} is not a finite number")
        return 0
    if frame in GLOBAL_FRAMES:
        limit = 90.0 if what == "latitude" else 180.0
        if positional and not -limit <= v <= limit:
            raise ValueError(f"{what} {v!r} deg outside [{-limit:g}, {limit:g}]")
        return deg_to_e7(v)
    return int(round(v))


def _make_item(seq: int, frame: int, command: int, current: int, autocontinue: int,
               p: list[float], strict: bool) -> MissionItem:
    """Build and check one item; raises ValueError(problem) on anything wrong."""
    known = command in SUPPORTED_COMMANDS
    positional = is_positional(command) and (known or frame != mavlink.MAV_FRAME_MISSION)
    if frame not in SUPPORTED_FRAMES:
        raise ValueError(f"unsupported frame {frame} ({_frame_label(frame)})")
    item = MissionItem(
        seq=seq, frame=frame, command=command, current=int(current),
        autocontinue=int(autocontinue),
        param1=float(p[0]), param2=float(p[1]), param3=float(p[2]), param4=float(p[3]),
        x=_to_x(float(p[4]), frame, positional, "latitude"),
        y=_to_x(float(p[5]), frame, positional, "longitude"),
        z=float(p[6]))
    problems = validate_item(item)
    if not strict and not known:
        # Pass unknown commands through; still insist on a sane frame/position.
        problems = [pr for pr in problems
                    if pr.result != mavlink.MAV_MISSION_UNSUPPORTED
                    and not (pr.result == mavlink.MAV_MISSION_UNSUPPORTED_FRAME
                             and frame in SUPPORTED_FRAMES)
                    and (positional or pr.result not in (mavlink.MAV_MISSION_INVALID_PARAM5_X,
                                                        mavlink.MAV_MISSION_INVALID_PARAM6_Y,
                                                        mavlink.MAV_MISSION_INVALID_PARAM7))]
    if problems:
        raise ValueError("; ".join(pr.message for pr in problems))
    return item


def _frame_label(frame: int) -> str:
    entry = mavlink.enums["MAV_FRAME"].get(frame)
    return entry.name if entry is not None else "unknown frame"


def _check_home(lat, lon, alt) -> Home | None:
    for name, v in (("latitude", lat), ("longitude", lon), ("altitude", alt)):
        if not _is_num(v) or not math.isfinite(v):
            raise ValueError(f"home {name} {v!r} is not a finite number")
    if not -90.0 <= lat <= 90.0:
        raise ValueError(f"home latitude {lat!r} deg outside [-90, 90]")
    if not -180.0 <= lon <= 180.0:
        raise ValueError(f"home longitude {lon!r} deg outside [-180, 180]")
    if lat == 0 and lon == 0:
        return None
    return Home(float(lat), float(lon), float(alt))


# --- format detection and I/O ---------------------------------------------------------

def _read_text(path) -> str:
    try:
        with open(path, encoding="utf-8-sig") as f:
            return f.read()
    except UnicodeDecodeError as e:
        raise MissionFileError(path, f"not a UTF-8 text file ({e.reason} at byte {e.start})") from None


def _sniff(text: str) -> str | None:
    stripped = text.lstrip()
    if stripped.startswith("QGC WPL"):
        return "wpl"
    if stripped.startswith("{"):
        try:
            doc = json.loads(text)
        except ValueError:
            doc = None
        if isinstance(doc, dict) and "fileType" in doc:
            return "plan"
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError:
        return None
    if isinstance(doc, dict) and "items" in doc:
        return "yaml"
    return None


def detect_format(path, text: str | None = None) -> str:
    """``"plan"``, ``"wpl"`` or ``"yaml"`` from the extension, else by sniffing ``text``."""
    ext = Path(path).suffix.lower()
    if ext in EXTENSIONS:
        return EXTENSIONS[ext]
    if text is not None:
        fmt = _sniff(text)
        if fmt is not None:
            return fmt
    raise MissionFileError(
        path, f"unknown format (extension {ext or 'none'!r}; expected .plan, .waypoints/.txt, "
              f".yaml/.yml, or content starting with '{WPL_HEADER}', a QGC plan or mission YAML)")


def _check_fmt(fmt: str, path) -> str:
    if fmt not in FORMATS:
        raise MissionFileError(path, f"unknown format {fmt!r} (expected one of {', '.join(FORMATS)})")
    return fmt


def load_mission(path, fmt: str | None = None, strict: bool = True) -> Mission:
    """Read a mission file (format from ``fmt``, the extension, or the content)."""
    text = _read_text(path)
    fmt = _check_fmt(fmt, path) if fmt is not None else detect_format(path, text)
    return loads_mission(text, fmt, name=str(path), strict=strict)


def loads_mission(text: str, fmt: str, name: str = "<string>", strict: bool = True) -> Mission:
    """Parse mission text in format ``fmt`` (``name`` is used in error messages)."""
    _check_fmt(fmt, name)
    text = text.removeprefix("\ufeff")
    return {"plan": _parse_plan, "wpl": _parse_wpl, "yaml": _parse_yaml}[fmt](text, name, strict)


def dumps_mission(mission: Mission, fmt: str) -> str:
    """Mission as text in format ``fmt``."""
    _check_fmt(fmt, "<string>")
    return {"plan": _dump_plan, "wpl": _dump_wpl, "yaml": _dump_yaml}[fmt](mission)


def save_mission(mission: Mission, path, fmt: str | None = None) -> None:
    """Write a mission file; the format comes from ``fmt`` or the extension."""
    if fmt is None:
        ext = Path(path).suffix.lower()
        if ext not in EXTENSIONS:
            raise MissionFileError(
                path, f"unknown format for writing (extension {ext or 'none'!r}; "
                      f"use .plan, .waypoints/.txt or .yaml/.yml)")
        fmt = EXTENSIONS[ext]
    text = dumps_mission(mission, _check_fmt(fmt, path))
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w", encoding="utf-8", newline="\n") as f:
        f.write(text)
    os.replace(tmp, path)


def convert(in_path, out_path, strict: bool = True) -> Mission:
    """Load ``in_path`` and save it as ``out_path`` (formats from the extensions)."""
    mission = load_mission(in_path, strict=strict)
    save_mission(mission, out_path)
    return mission


# --- QGroundControl .plan ------------------------------------------------------------

def _parse_plan(text: str, name: str, strict: bool) -> Mission:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise MissionFileError(name, f"malformed JSON: {e.msg} (column {e.colno})", line=e.lineno) from None
    if not isinstance(doc, dict):
        raise MissionFileError(name, "not a QGC plan: top level is not a JSON object")
    if doc.get("fileType") != "Plan":
        raise MissionFileError(name, f"not a QGC plan: fileType is {doc.get('fileType')!r}, expected 'Plan'")
    if doc.get("version") != 1:
        raise MissionFileError(name, f"unsupported plan version {doc.get('version')!r} (expected 1)")
    mission = doc.get("mission")
    if not isinstance(mission, dict):
        raise MissionFileError(name, "missing or non-object 'mission'", where="mission")
    if mission.get("version") != 2:
        raise MissionFileError(name, f"unsupported mission version {mission.get('version')!r} (expected 2)",
                               where="mission.version")

    home = None
    hp = mission.get("plannedHomePosition")
    if hp is not None:
        if not isinstance(hp, list) or len(hp) != 3:
            raise MissionFileError(name, f"expected [lat, lon, alt], got {hp!r}",
                                   where="mission.plannedHomePosition")
        try:
            home = _check_home(*hp)
        except ValueError as e:
            raise MissionFileError(name, str(e), where="mission.plannedHomePosition") from None

    speeds = {}
    for key in ("cruiseSpeed", "hoverSpeed"):
        v = mission.get(key)
        if v is not None and not (_is_num(v) and math.isfinite(v)):
            raise MissionFileError(name, f"non-numeric {key} {v!r}", where=f"mission.{key}")
        speeds[key] = None if v is None else float(v)

    raw_items = mission.get("items")
    if not isinstance(raw_items, list):
        raise MissionFileError(name, "missing or non-list 'items'", where="mission.items")
    items = []
    for i, raw in enumerate(raw_items):
        where = f"mission.items[{i}]"
        try:
            items.append(_plan_item(raw, len(items), strict))
        except ValueError as e:
            raise MissionFileError(name, str(e), where=where) from None
    return Mission(items=items, home=home, cruise_speed=speeds["cruiseSpeed"],
                   hover_speed=speeds["hoverSpeed"])


def _plan_item(raw: Any, seq: int, strict: bool) -> MissionItem:
    if not isinstance(raw, dict):
        raise ValueError(f"item is not a JSON object: {raw!r}")
    kind = raw.get("type")
    if kind == "ComplexItem":
        sub = raw.get("complexItemType", "?")
        raise ValueError(f"ComplexItem ({sub}) is not supported, only SimpleItem; "
                         f"convert it to waypoints in QGroundControl first")
    if kind != "SimpleItem":
        raise ValueError(f"unknown item type {kind!r} (expected 'SimpleItem')")
    ints = {}
    for key in ("command", "frame"):
        v = raw.get(key)
        if not _is_num(v) or not float(v).is_integer():
            raise ValueError(f"missing or non-integer {key!r}: {v!r}")
        ints[key] = int(v)
    params = raw.get("params")
    if not isinstance(params, list) or len(params) != 7:
        raise ValueError(f"'params' must be a list of 7 numbers or nulls, got {params!r}")
    p = []
    for k, v in enumerate(params):
        if v is None:
            p.append(_NAN)
        elif _is_num(v):
            p.append(float(v))
        else:
            raise ValueError(f"non-numeric param{k + 1} {v!r}")
    ac = raw.get("autoContinue", True)
    if not isinstance(ac, (bool, int)):
        raise ValueError(f"autoContinue must be true/false, got {ac!r}")
    return _make_item(seq, ints["frame"], ints["command"], 0, int(bool(ac)), p, strict)


def _json_num(v: float):
    return None if math.isnan(v) or math.isinf(v) else v


def _default_speed(mission: Mission) -> float:
    for it in mission.items:
        if it.command == mavlink.MAV_CMD_DO_CHANGE_SPEED and it.param2 > 0:
            return float(it.param2)
    return 1.0


def _dump_plan(mission: Mission) -> str:
    items = []
    for i, it in enumerate(mission.items):
        p = _item_params(it)
        d = {
            "AMSLAltAboveTerrain": None,
            "autoContinue": bool(it.autocontinue),
            "command": it.command,
            "doJumpId": i + 1,
            "frame": it.frame,
            "params": [_json_num(v) for v in p],
            "type": "SimpleItem",
        }
        if is_positional(it.command) and it.frame in (mavlink.MAV_FRAME_GLOBAL,
                                                     mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT):
            d["Altitude"] = _json_num(it.z)
            d["AltitudeMode"] = 1 if it.frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT else 2
        items.append(d)
    home = mission.home or Home(0.0, 0.0, 0.0)
    speed = _default_speed(mission)
    doc = {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "tiltrotor-sitl",
        "mission": {
            "cruiseSpeed": mission.cruise_speed if mission.cruise_speed is not None else speed,
            "firmwareType": mavlink.MAV_AUTOPILOT_GENERIC,
            "hoverSpeed": mission.hover_speed if mission.hover_speed is not None else speed,
            "items": items,
            "plannedHomePosition": [home.lat, home.lon, home.alt],
            "vehicleType": mavlink.MAV_TYPE_VTOL_TILTROTOR,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }
    return json.dumps(doc, indent=4, sort_keys=True, allow_nan=False) + "\n"


# --- QGC WPL 110 ----------------------------------------------------------------------

_WPL_FIELDS = ("seq", "current", "frame", "command", "param1", "param2", "param3", "param4",
               "latitude", "longitude", "altitude", "autocontinue")
_WPL_INT_FIELDS = {0, 1, 2, 3, 11}


def _parse_wpl(text: str, name: str, strict: bool) -> Mission:
    lines = text.splitlines()
    n = 0
    while n < len(lines) and not lines[n].strip():
        n += 1
    if n == len(lines):
        raise MissionFileError(name, f"empty file, expected header '{WPL_HEADER}'", line=1)
    header = lines[n].strip()
    if header.split() != WPL_HEADER.split():
        raise MissionFileError(name, f"wrong header {header[:40]!r}, expected '{WPL_HEADER}'", line=n + 1)

    home = None
    items: list[MissionItem] = []
    expected_seq = 0
    for lineno in range(n + 2, len(lines) + 1):
        line = lines[lineno - 1].strip()
        if not line or line.startswith("#"):
            continue
        fields = line.split()
        if len(fields) != len(_WPL_FIELDS):
            raise MissionFileError(name, f"expected {len(_WPL_FIELDS)} tab-separated fields, "
                                         f"got {len(fields)}", line=lineno)
        vals: list[float | int] = []
        for k, tok in enumerate(fields):
            try:
                v = float(tok)
            except ValueError:
                raise MissionFileError(name, f"non-numeric {_WPL_FIELDS[k]} field {tok[:30]!r}",
                                       line=lineno) from None
            if k in _WPL_INT_FIELDS:
                if not v.is_integer():
                    raise MissionFileError(name, f"{_WPL_FIELDS[k]} field {tok!r} is not an integer",
                                           line=lineno)
                v = int(v)
            vals.append(v)
        seq, current, frame, command = vals[0:4]
        p = vals[4:11]
        autocontinue = vals[11]
        if seq != expected_seq:
            raise MissionFileError(name, f"sequence number {seq}, expected {expected_seq}"
                                   + (" (the first line after the header is home, seq 0)"
                                      if expected_seq == 0 else ""), line=lineno)
        expected_seq += 1
        try:
            if seq == 0:
                home = _check_home(p[4], p[5], p[6])
            else:
                items.append(_make_item(seq - 1, frame, command, current, autocontinue, p, strict))
        except ValueError as e:
            raise MissionFileError(name, str(e), line=lineno) from None
    return Mission(items=items, home=home)


def _fmt(v: float) -> str:
    """Exact, exponent-free decimal text of a float (shortest round-trip digits)."""
    v = float(v)
    if math.isnan(v):
        return "NaN"
    if math.isinf(v):
        return "Infinity" if v > 0 else "-Infinity"
    if v.is_integer() and abs(v) < 1e15:
        return str(int(v))
    return format(Decimal(repr(v)), "f")


def _fmt_deg(item: MissionItem, value: int) -> str:
    if item.frame in GLOBAL_FRAMES:
        return f"{value / 1e7:.7f}"
    return str(value)


def _dump_wpl(mission: Mission) -> str:
    out = [WPL_HEADER]
    h = mission.home or Home(0.0, 0.0, 0.0)
    out.append("\t".join(["0", "1", str(mavlink.MAV_FRAME_GLOBAL), str(mavlink.MAV_CMD_NAV_WAYPOINT),
                          "0", "0", "0", "0", _fmt(h.lat), _fmt(h.lon), _fmt(h.alt), "1"]))
    for i, it in enumerate(mission.items):
        out.append("\t".join([
            str(i + 1), str(int(it.current)), str(it.frame), str(it.command),
            _fmt(it.param1), _fmt(it.param2), _fmt(it.param3), _fmt(it.param4),
            _fmt_deg(it, it.x), _fmt_deg(it, it.y), _fmt(it.z), str(int(it.autocontinue))]))
    return "\n".join(out) + "\n"


# --- project YAML ------------------------------------------------------------------------

_YAML_TOP_KEYS = {"format", "version", "description", "home", "cruise_speed", "hover_speed", "items"}
# params always written for readability (others only when not at their default)
_PRIMARY = {
    mavlink.MAV_CMD_NAV_WAYPOINT: {"hold", "accept_radius"},
    mavlink.MAV_CMD_NAV_LOITER_TIME: {"time"},
    mavlink.MAV_CMD_DO_CHANGE_SPEED: {"speed"},
    mavlink.MAV_CMD_DO_SET_MODE: {"mode"},
}


def _yaml_num(v, what: str) -> float:
    if not _is_num(v):
        raise ValueError(f"non-numeric {what} {v!r}")
    return float(v)


def _yaml_command(v) -> int:
    if _is_num(v) and float(v).is_integer():
        return int(v)
    if isinstance(v, str):
        key = v.strip().upper()
        if key in COMMAND_BY_NAME:
            return COMMAND_BY_NAME[key]
        for cmd, info in SUPPORTED_COMMANDS.items():
            if key == info.mav_name:
                return cmd
        entry = getattr(mavlink, key, None) if key.startswith("MAV_CMD_") else None
        if isinstance(entry, int):
            return entry
    raise ValueError(f"unknown command name {v!r} (known: {', '.join(COMMAND_BY_NAME)})")


def _yaml_frame(v) -> int:
    if _is_num(v) and float(v).is_integer():
        return int(v)
    if isinstance(v, str):
        key = v.strip().upper().removeprefix("MAV_FRAME_")
        if key in FRAME_BY_NAME:
            return FRAME_BY_NAME[key]
        entry = getattr(mavlink, "MAV_FRAME_" + key, None)
        if isinstance(entry, int):
            return entry
    raise ValueError(f"unknown frame name {v!r} (known: {', '.join(FRAME_BY_NAME)})")


def _yaml_flag(v, what: str) -> int:
    if isinstance(v, bool) or (_is_num(v) and v in (0, 1)):
        return int(v)
    raise ValueError(f"{what} must be true/false, got {v!r}")


def _yaml_item(raw: Any, seq: int, strict: bool) -> MissionItem:
    if not isinstance(raw, dict):
        raise ValueError(f"item is not a mapping: {raw!r}")
    raw = dict(raw)
    if "command" not in raw:
        raise ValueError("missing 'command'")
    command = _yaml_command(raw.pop("command"))
    info = SUPPORTED_COMMANDS.get(command)
    positional = info.positional if info is not None else True
    frame = _yaml_frame(raw.pop("frame")) if "frame" in raw else (
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT if positional else mavlink.MAV_FRAME_MISSION)
    current = _yaml_flag(raw.pop("current", False), "current")
    autocontinue = _yaml_flag(raw.pop("autocontinue", True), "autocontinue")

    p: list[float | None] = [None] * 7
    names: dict[str, int] = {"lat": 4, "lon": 5, "alt": 6}
    names.update({f"param{k + 1}": k for k in range(7)})
    if info is not None:
        names.update({pname: k for k, pname in enumerate(info.params) if pname})
    for key, v in raw.items():
        if key not in names:
            label = info.name if info is not None else f"command {command}"
            raise ValueError(f"unknown key {key!r} for {label}")
        k = names[key]
        if p[k] is not None:
            raise ValueError(f"parameter {k + 1} given twice (key {key!r})")
        p[k] = _yaml_num(v, key)
    if positional and (info is not None or frame != mavlink.MAV_FRAME_MISSION):
        missing = [n for n, k in (("lat", 4), ("lon", 5), ("alt", 6)) if p[k] is None]
        if missing:
            raise ValueError(f"missing {', '.join(missing)} for {info.name if info else command}")
    defaults = info.defaults if info is not None else (0.0,) * 4
    full = [p[k] if p[k] is not None else (defaults[k] if k < 4 else 0.0) for k in range(7)]
    return _make_item(seq, frame, command, current, autocontinue, full, strict)


def _parse_yaml(text: str, name: str, strict: bool) -> Mission:
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        raise MissionFileError(name, f"malformed YAML: {problem}",
                               line=mark.line + 1 if mark is not None else None) from None
    if not isinstance(doc, dict) or "items" not in doc:
        raise MissionFileError(name, "not a mission YAML: expected a mapping with 'items'")
    for key in doc:
        if key not in _YAML_TOP_KEYS:
            raise MissionFileError(name, f"unknown top-level key {key!r} "
                                         f"(expected {', '.join(sorted(_YAML_TOP_KEYS))})")
    fmt_tag = doc.get("format", YAML_FORMAT_TAG)
    if fmt_tag != YAML_FORMAT_TAG:
        raise MissionFileError(name, f"format is {fmt_tag!r}, expected {YAML_FORMAT_TAG!r}", where="format")
    if doc.get("version", 1) != 1:
        raise MissionFileError(name, f"unsupported version {doc.get('version')!r} (expected 1)",
                               where="version")

    home = None
    h = doc.get("home")
    if h is not None:
        if not isinstance(h, dict) or set(h) != {"lat", "lon", "alt"}:
            raise MissionFileError(name, f"home must be a mapping {{lat, lon, alt}}, got {h!r}", where="home")
        try:
            home = _check_home(h["lat"], h["lon"], h["alt"])
        except ValueError as e:
            raise MissionFileError(name, str(e), where="home") from None
    speeds = {}
    for key in ("cruise_speed", "hover_speed"):
        v = doc.get(key)
        if v is not None and not (_is_num(v) and math.isfinite(v)):
            raise MissionFileError(name, f"non-numeric {key} {v!r}", where=key)
        speeds[key] = None if v is None else float(v)
    desc = doc.get("description")

    raw_items = doc.get("items")
    if not isinstance(raw_items, list):
        raise MissionFileError(name, "'items' must be a list", where="items")
    items = []
    for i, raw in enumerate(raw_items):
        try:
            items.append(_yaml_item(raw, len(items), strict))
        except ValueError as e:
            raise MissionFileError(name, str(e), where=f"items[{i}]") from None
    return Mission(items=items, home=home, cruise_speed=speeds["cruise_speed"],
                   hover_speed=speeds["hover_speed"],
                   description=None if desc is None else str(desc))


def _same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


def _yaml_value(v: float) -> float:
    return float(v)


def _yaml_item_dict(it: MissionItem) -> dict:
    info = SUPPORTED_COMMANDS.get(it.command)
    d: dict[str, Any] = {"command": info.name if info is not None else it.command}
    p = _item_params(it)
    positional = info.positional if info is not None else it.frame in GLOBAL_FRAMES
    default_frame = (mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT if positional or info is None
                     else mavlink.MAV_FRAME_MISSION)
    if positional:
        d["lat"] = round(p[4], 7)
        d["lon"] = round(p[5], 7)
        d["alt"] = _yaml_value(p[6])
    if positional or it.frame != default_frame:
        d["frame"] = FRAME_NAMES.get(it.frame, it.frame)
    names = info.params if info is not None else ("",) * 4
    defaults = info.defaults if info is not None else (0.0,) * 4
    primary = _PRIMARY.get(it.command, set())
    for k in range(4):
        v = p[k]
        if names[k]:
            if names[k] in primary or not _same(v, defaults[k]):
                d[names[k]] = _yaml_value(v)
        elif not _same(v, 0.0):
            d[f"param{k + 1}"] = _yaml_value(v)
    if not positional:
        for k in (4, 5, 6):
            if not _same(p[k], 0.0):
                d[f"param{k + 1}"] = _yaml_value(p[k])
    if it.current:
        d["current"] = True
    if not it.autocontinue:
        d["autocontinue"] = False
    return d


def _dump_yaml(mission: Mission) -> str:
    doc: dict[str, Any] = {"format": YAML_FORMAT_TAG, "version": 1}
    if mission.description:
        doc["description"] = mission.description
    if mission.home is not None:
        doc["home"] = {"lat": float(mission.home.lat), "lon": float(mission.home.lon),
                       "alt": float(mission.home.alt)}
    if mission.cruise_speed is not None:
        doc["cruise_speed"] = float(mission.cruise_speed)
    if mission.hover_speed is not None:
        doc["hover_speed"] = float(mission.hover_speed)
    doc["items"] = [_yaml_item_dict(it) for it in mission.items]
    head = ("# tiltrotor-sitl mission (format: see ground/missionfile.py). Altitudes in m:\n"
            "# relative to home for GLOBAL_RELATIVE_ALT, AMSL for home and GLOBAL.\n")
    return head + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=1000)
