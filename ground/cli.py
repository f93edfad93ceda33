"""``tiltrotor ground`` / ``tiltrotor-ground``: a small ground station for the terminal.

Verbs (connection options ``--url``, ``--sysid``, ``--timeout`` go before or after the verb)::

    mission upload FILE | download [FILE] | clear | show FILE | current N | convert IN OUT
    mode STANDBY|TAKEOFF|HOLD|MISSION|RTL|LAND   (a law's name switches the law, as ``law``)
    law NLPT|NLLS|PENDULUM|DSTABLE|HINF|NLSD|N   (parameter CTL_LAW)
    arm [--force] | disarm [--force] | takeoff [ALT] | land | start [--first N] [--last N]
    hold | pause | continue | rtl
    goto LAT LON ALT [--relative] [--speed M_S]
    param list [PATTERN] | get NAME | set NAME VALUE | save FILE | load FILE [--dry-run]
    watch [--duration S] [--once] [--rate HZ]
    record FILE.tlog [--duration S]
    plot LOG -o FILE.png [--title TEXT]
    mavproxy-map [--install]   (MAVProxy's custom_mode_map.json: print it, or write ~/.pymavlink/)

Exit codes: 0 done; 1 the autopilot refused, failed or did not answer within
``--timeout`` (the message says what did not answer); 2 bad input (file,
coordinate, mode, parameter name or value), reported on one line before
anything is sent; 130 interrupted.

The ground station talks only MAVLink (:mod:`ground.client`); it imports no
autopilot, SITL or simulator code.
"""

from __future__ import annotations

import argparse
import fnmatch
import math
import os
import sys
import time
from pathlib import Path

__all__ = ["main", "add_arguments", "run", "InputError"]

PROG = "tiltrotor-ground"
URL_KINDS = ("udpin", "udpout", "udp", "udpbcast", "tcp", "tcpin")


class InputError(Exception):
    """Bad user input (exit code 2); the message is one line."""


# --- argument parsing ---------------------------------------------------------------------

def _url(text: str) -> str:
    kind, _, rest = text.partition(":")
    if kind in URL_KINDS:
        host, _, port = rest.rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise argparse.ArgumentTypeError(f"{text!r}: expected {kind}:HOST:PORT")
        return text
    if os.path.exists(text):        # a serial device
        return text
    raise argparse.ArgumentTypeError(
        f"{text!r}: expected udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or a serial device")


def _sysid(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 1 <= v <= 255:
        raise argparse.ArgumentTypeError(f"{v} outside 1..255")
    return v


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{text!r} must be a positive number of seconds")
    return v


def _connection_options(parser, suppress: bool) -> None:
    d = (lambda v: argparse.SUPPRESS) if suppress else (lambda v: v)
    g = parser.add_argument_group("connection")
    g.add_argument("--url", type=_url, default=d("udpin:0.0.0.0:14550"),
                   help="MAVLink endpoint: udpin:HOST:PORT (listen, default udpin:0.0.0.0:14550) "
                        "or udpout:HOST:PORT (send to the autopilot)")
    g.add_argument("--sysid", type=_sysid, default=d(None),
                   help="autopilot system id (default: the first autopilot heard)")
    g.add_argument("--timeout", type=_positive, default=d(5.0), metavar="SECONDS",
                   help="how long to wait for any answer (default 5)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the connection options and the verbs to ``parser`` (``tiltrotor ground``)."""
    parser.description = parser.description or "A small ground station for the terminal (MAVLink 2)."
    _connection_options(parser, suppress=False)
    parser.set_defaults(_prog=parser.prog)
    conn = argparse.ArgumentParser(add_help=False)
    _connection_options(conn, suppress=True)
    verbs = parser.add_subparsers(dest="verb", metavar="VERB")
    verbs.required = True

    def verb(sub, name, func, help_text):
        p = sub.add_parser(name, parents=[conn], help=help_text, description=help_text)
        p.set_defaults(_func=func)
        return p

    # mission
    mission = verbs.add_parser("mission", parents=[conn], help="upload, download, show, convert missions",
                               description="Missions: QGC .plan, QGC WPL 110 (.waypoints/.txt) and YAML.")
    ms = mission.add_subparsers(dest="mission_verb", metavar="ACTION")
    ms.required = True
    p = verb(ms, "upload", _mission_upload, "upload a mission file to the autopilot")
    p.add_argument("file")
    p = verb(ms, "download", _mission_download,
             "download the mission (to FILE: .plan, .waypoints/.txt or .yaml; else print it)")
    p.add_argument("file", nargs="?")
    verb(ms, "clear", _mission_clear, "clear the mission on the autopilot")
    p = verb(ms, "show", _mission_show, "print a mission file as a table (no connection)")
    p.add_argument("file")
    p.add_argument("--lenient", action="store_true", help="accept commands outside the supported set")
    p = verb(ms, "current", _mission_current, "make item N the next one to fly")
    p.add_argument("n", metavar="N")
    p = verb(ms, "convert", _mission_convert, "convert a mission file (formats from the extensions)")
    p.add_argument("input", metavar="IN")
    p.add_argument("output", metavar="OUT")
    p.add_argument("--lenient", action="store_true", help="pass unsupported commands through")

    # modes and commands
    from mavlink_contract.modes import LAWS, MODES
    p = verb(verbs, "mode", _mode, "switch the flight mode (or, given a law's name, the control law)")
    p.add_argument("mode", metavar="|".join(m.name for m in MODES if m.name != "OFFBOARD"))
    p = verb(verbs, "law", _law, "switch the control law (parameter CTL_LAW); bumpless in flight")
    p.add_argument("law", metavar="|".join(m.name for m in LAWS) + "|N")
    p = verb(verbs, "takeoff", _takeoff, "take off (armed) to ALT m above home (default: MIS_TAKEOFF_ALT)")
    p.add_argument("alt", nargs="?", metavar="ALT")
    verb(verbs, "land", _land, "land where the vehicle is and disarm")
    verb(verbs, "pause", _pause, "pause the mission (hold where it is)")
    verb(verbs, "continue", _continue, "resume the paused mission")
    for name, func, text in (("arm", _arm, "arm the motors"), ("disarm", _disarm, "disarm the motors")):
        p = verb(verbs, name, func, text)
        p.add_argument("--force", action="store_true", help="skip checks (param2 = 21196)")
    p = verb(verbs, "start", _start, "fly the uploaded mission")
    p.add_argument("--first", type=int, default=0, help="first item (default 0)")
    p.add_argument("--last", type=int, default=0, help="last item (default 0: to the end)")
    verb(verbs, "hold", _hold, "hold the current position")
    verb(verbs, "rtl", _rtl, "return to launch")
    p = verb(verbs, "goto", _goto, "fly to a point and hold it (DO_REPOSITION)")
    p.add_argument("lat", metavar="LAT")
    p.add_argument("lon", metavar="LON")
    p.add_argument("alt", metavar="ALT", help="metres AMSL (or above home with --relative)")
    p.add_argument("--relative", action="store_true", help="ALT is above home (COMMAND_INT)")
    p.add_argument("--speed", default="-1", help="ground speed m/s (default: the autopilot's)")

    # parameters
    param = verbs.add_parser("param", parents=[conn], help="list, get, set, save, load parameters",
                             description="Autopilot parameters.")
    ps = param.add_subparsers(dest="param_verb", metavar="ACTION")
    ps.required = True
    p = verb(ps, "list", _param_list, "list parameters (PATTERN: glob or substring, any case)")
    p.add_argument("pattern", nargs="?", metavar="PATTERN")
    p = verb(ps, "get", _param_get, "read one parameter")
    p.add_argument("name", metavar="NAME")
    p = verb(ps, "set", _param_set, "write one parameter and read it back")
    p.add_argument("name", metavar="NAME")
    p.add_argument("value", metavar="VALUE")
    p = verb(ps, "save", _param_save, "save every parameter to a YAML file")
    p.add_argument("file")
    p = verb(ps, "load", _param_load, "write the parameters of a YAML file (diff shown first)")
    p.add_argument("file")
    p.add_argument("--dry-run", action="store_true", help="show the diff, write nothing")

    p = verbs.add_parser("mavproxy-map", help="MAVProxy's custom_mode_map.json for our flight modes",
                         description="Print the custom_mode_map.json that gives MAVProxy (pymavlink) the names of "
                                     "the flight modes, or install it as ~/.pymavlink/custom_mode_map.json.")
    p.add_argument("--install", action="store_true", help="write ~/.pymavlink/custom_mode_map.json")
    p.set_defaults(_func=_mavproxy_map)

    # telemetry
    p = verb(verbs, "watch", _watch, "live dashboard (q or Ctrl-C to quit)")
    p.add_argument("--duration", type=_positive, metavar="S", help="quit after S seconds")
    p.add_argument("--once", action="store_true", help="print one snapshot and exit")
    p.add_argument("--rate", type=_positive, default=8.0, metavar="HZ", help="refresh rate (default 8)")
    p = verb(verbs, "record", _record, "record the MAVLink stream to a .tlog")
    p.add_argument("file")
    p.add_argument("--duration", type=_positive, metavar="S", help="stop after S seconds (default: Ctrl-C)")
    p = verb(verbs, "plot", _plot, "plot a flight (.tlog or SITL .csv/.npz log) to a PNG")
    p.add_argument("log", metavar="LOG")
    p.add_argument("-o", "--output", required=True, metavar="FILE.png")
    p.add_argument("--title")


def _prog(args) -> str:
    return getattr(args, "_prog", PROG)


def run(args: argparse.Namespace) -> int:
    """Run the verb chosen in ``args``; return the exit code (never raises on bad input)."""
    from ground.client import GroundError
    from ground.missionfile import MissionFileError

    prog = _prog(args)
    try:
        return int(args._func(args) or 0)
    except (InputError, MissionFileError) as exc:
        _err(prog, str(exc))
        return 2
    except GroundError as exc:
        _err(prog, str(exc))
        return exc.exit_code
    except KeyboardInterrupt:
        _err(prog, "interrupted")
        return 130
    except Exception as exc:  # a one-line report rather than a traceback
        from flightlog.log import FlightLogError
        if isinstance(exc, FlightLogError):
            _err(prog, str(exc))
            return 2
        if isinstance(exc, OSError):
            _err(prog, f"{exc.filename + ': ' if getattr(exc, 'filename', None) else ''}"
                       f"{exc.strerror or exc}")
            return 2      # a file named on the command line cannot be read or written
        raise


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``tiltrotor-ground``."""
    parser = argparse.ArgumentParser(prog=PROG, description="A small ground station for the terminal "
                                                            "(MAVLink 2) for the tilt-rotor SITL.")
    add_arguments(parser)
    return run(parser.parse_args(argv))


# --- helpers --------------------------------------------------------------------------------

def _err(prog: str, text: str) -> None:
    print(f"{prog}: error: {' '.join(str(text).split())}", file=sys.stderr)


def _console():
    from rich.console import Console
    width = None if sys.stdout.isatty() else 120
    # soft_wrap: a message line (e.g. one naming a long file path) stays one line when piped;
    # tables still fit the width.
    return Console(highlight=False, width=width, soft_wrap=True)


def _connect(args, on_message=None):
    from ground.client import Client
    c = Client(args.url, sysid=args.sysid, timeout=args.timeout, on_message=on_message)
    try:
        c.connect()
    except BaseException:
        c.close()
        raise
    return c


def _number(text: str, what: str) -> float:
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise InputError(f"{what}: {text!r} is not a number") from None
    if not math.isfinite(v):
        raise InputError(f"{what}: {text!r} is not a finite number")
    return v


def _fmt(v: float) -> str:
    """Shortest text of a float32 value (``0.2`` rather than ``0.20000000298``)."""
    import numpy as np
    if not math.isfinite(v):
        return str(v)
    return np.format_float_positional(np.float32(v), unique=True, trim="-")


def _print_outcome(console, out) -> int:
    from ground.client import command_text
    style = "green" if out.accepted else "red"
    console.print(f"COMMAND_ACK {command_text(out.command)}: [{style}]{out.words}[/{style}]"
                  + (f"  (after {out.attempts} attempts)" if out.attempts > 1 else ""))
    for t in out.statustexts:
        console.print(f"  autopilot: {t}")
    return 0 if out.accepted else 1


def _simple_command(args, command: int, *params) -> int:
    console = _console()
    with _connect(args) as c:
        return _print_outcome(console, c.command(command, *params))


# --- mission --------------------------------------------------------------------------------

def _mission_table(mission, title: str):
    from rich.table import Table

    from mavlink_contract.mission import SUPPORTED_COMMANDS, command_name, frame_name
    t = Table(title=title, title_justify="left")
    for col in ("seq", "command", "frame", "lat", "lon", "alt (m)", "parameters"):
        t.add_column(col, justify="right" if col in ("seq", "lat", "lon", "alt (m)") else "left")
    for it in mission.items:
        info = SUPPORTED_COMMANDS.get(it.command)
        if it.positional:
            lat, lon, alt = f"{it.x / 1e7:.7f}", f"{it.y / 1e7:.7f}", f"{it.z:g}"
        else:
            lat = lon = alt = ""
        names = info.params if info is not None else ("p1", "p2", "p3", "p4")
        ps = [f"{n}={v:g}" for n, v in zip(names, it.params[:4])
              if n and not (info is not None and _same(v, info.defaults[names.index(n)]))]
        if it.current:
            ps.append("current")
        if not it.autocontinue:
            ps.append("autocontinue=0")
        t.add_row(str(it.seq), command_name(it.command), frame_name(it.frame).removeprefix("MAV_FRAME_"),
                  lat, lon, alt, " ".join(ps))
    return t


def _same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


def _mission_show(args) -> int:
    from ground.missionfile import detect_format, load_mission
    mission = load_mission(args.file, strict=not args.lenient)
    console = _console()
    fmt = detect_format(args.file, Path(args.file).read_text(encoding="utf-8-sig"))
    head = f"{args.file} ({fmt}, {len(mission.items)} items)"
    if mission.description:
        head += f" — {mission.description}"
    console.print(_mission_table(mission, head))
    if mission.home is not None:
        h = mission.home
        console.print(f"home {h.lat:.7f} {h.lon:.7f} {h.alt:g} m AMSL")
    return 0


def _mission_convert(args) -> int:
    from ground.missionfile import EXTENSIONS, MissionFileError, convert, detect_format
    if Path(args.output).suffix.lower() not in EXTENSIONS:
        raise MissionFileError(args.output, "unknown format for writing (use .plan, .waypoints/.txt "
                                            "or .yaml/.yml)")
    mission = convert(args.input, args.output, strict=not args.lenient)
    fin = detect_format(args.input, Path(args.input).read_text(encoding="utf-8-sig"))
    fout = EXTENSIONS[Path(args.output).suffix.lower()]
    _console().print(f"{args.input} ({fin}) -> {args.output} ({fout}): {len(mission.items)} items")
    return 0


def _progress(console, label: str):
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn
    return Progress(TextColumn(label), BarColumn(), MofNCompleteColumn(), console=console,
                    transient=False)


def _mission_upload(args) -> int:
    import pymavlink.dialects.v20.all as mavlink

    from ground.client import mission_result_text
    from ground.missionfile import load_mission
    mission = load_mission(args.file)         # bad files stop here: nothing is sent
    console = _console()
    n = len(mission.items)
    with _connect(args) as c:
        t0 = time.monotonic()
        with _progress(console, f"uploading {n} items") as bar:
            task = bar.add_task("upload", total=max(n, 1))
            result = c.upload_mission(mission.items,
                                      progress=lambda done, total: bar.update(task, completed=done))
            if result == mavlink.MAV_MISSION_ACCEPTED:
                bar.update(task, completed=max(n, 1))
        ok = result == mavlink.MAV_MISSION_ACCEPTED
        style = "green" if ok else "red"
        console.print(f"MISSION_ACK: [{style}]{mission_result_text(result)}[/{style}]"
                      + (f" — {n} items from {args.file}" if ok else ""))
        for t in c.texts_since(t0):
            console.print(f"  autopilot: {t}")
        return 0 if ok else 1


def _mission_download(args) -> int:
    import pymavlink.dialects.v20.all as mavlink

    from ground.missionfile import EXTENSIONS, Home, Mission, MissionFileError, save_mission
    if args.file is not None and Path(args.file).suffix.lower() not in EXTENSIONS:
        raise MissionFileError(args.file, "unknown format for writing (use .plan, .waypoints/.txt "
                                          "or .yaml/.yml)")
    console = _console()
    with _connect(args) as c:
        with _progress(console, "downloading") as bar:
            task = bar.add_task("download", total=None)
            items = c.download_mission(
                progress=lambda done, total: bar.update(task, completed=done, total=max(total, 1)))
        home = None
        hp = c.request_message(mavlink.MAVLINK_MSG_ID_HOME_POSITION, "HOME_POSITION", timeout=1.0)
        if hp is not None and (hp.latitude or hp.longitude):
            home = Home(hp.latitude / 1e7, hp.longitude / 1e7, hp.altitude / 1e3)
    mission = Mission(items=[_tidy(it) for it in items], home=home)
    if args.file is None:
        console.print(_mission_table(mission, f"mission on the autopilot ({len(items)} items)"))
    else:
        save_mission(mission, args.file)
        console.print(f"downloaded {len(items)} items to {args.file}")
    return 0


def _tidy(item):
    """Float32 wire values as their shortest decimal (0.2, not 0.20000000298023224)."""
    import dataclasses
    fields = {k: (float(_fmt(v)) if math.isfinite(v) else v)
              for k, v in ((k, getattr(item, k)) for k in ("param1", "param2", "param3", "param4", "z"))}
    return dataclasses.replace(item, **fields)


def _mission_clear(args) -> int:
    import pymavlink.dialects.v20.all as mavlink

    from ground.client import mission_result_text
    console = _console()
    with _connect(args) as c:
        result = c.clear_mission()
    ok = result == mavlink.MAV_MISSION_ACCEPTED
    console.print(f"MISSION_ACK: [{'green' if ok else 'red'}]{mission_result_text(result)}[/]")
    return 0 if ok else 1


def _mission_current(args) -> int:
    import pymavlink.dialects.v20.all as mavlink
    try:
        n = int(args.n)
    except ValueError:
        raise InputError(f"mission current: {args.n!r} is not an item number") from None
    if n < 0:
        raise InputError(f"mission current: item {n} is negative")
    return _simple_command(args, mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, float(n))


# --- modes and commands ------------------------------------------------------------------------

def _mode(args) -> int:
    import pymavlink.dialects.v20.all as mavlink

    from mavlink_contract.modes import LAW_BY_NAME, MODES, flight_mode_by_name, mode_name
    if args.mode.upper() in LAW_BY_NAME:             # `mode NLLS`: the law, as before flight modes existed
        args.law = args.mode
        return _law(args)
    info = flight_mode_by_name(args.mode)
    if info is None:
        raise InputError(f"unknown mode {args.mode!r} (expected one of {', '.join(m.name for m in MODES)}, "
                         f"or a law: {', '.join(LAW_BY_NAME)})")
    number = int(info.mode)
    console = _console()
    with _connect(args) as c:
        out = c.command(mavlink.MAV_CMD_DO_SET_MODE, float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
                        float(number))
        code = _print_outcome(console, out)
        if code:
            return code
        hb = c.wait_heartbeat(lambda m: int(m.custom_mode) == number)
        if hb is None:
            now = mode_name(c.heartbeat.custom_mode) if c.heartbeat is not None else "unknown"
            console.print(f"[red]the HEARTBEAT still shows mode {now} after {args.timeout:g} s[/red]")
            return 1
        console.print(f"HEARTBEAT: mode {mode_name(hb.custom_mode)}")
    return 0


def _law(args) -> int:
    from mavlink_contract.modes import LAW_BY_NAME, LAW_BY_NUMBER, law_name
    key = args.law.strip().upper()
    if key in LAW_BY_NAME:
        number = int(LAW_BY_NAME[key].number)
    else:
        try:
            value = float(args.law)
        except ValueError:
            value = math.nan
        if not math.isfinite(value) or value != int(value) or value < 1:
            raise InputError(f"unknown law {args.law!r} (expected one of {', '.join(LAW_BY_NAME)} or a number)")
        number = int(value)
    console = _console()
    with _connect(args) as c:
        cur = c.param_get("CTL_LAW")
        if cur is None:
            console.print("[red]the autopilot has no parameter CTL_LAW[/red]")
            return 1
        out = c.param_set("CTL_LAW", float(number), old=cur.value, param_type=cur.type)
    if out.accepted:
        console.print(f"law {law_name(int(out.old)) if out.old is not None else '?'} -> {law_name(number)} "
                      "[green](accepted)[/green]")
        return 0
    why = "; ".join(out.statustexts) or "the autopilot kept the old law"
    name = law_name(number) if number in LAW_BY_NUMBER else f"law {number}"
    console.print(f"[red]refused[/red] {name}, still {law_name(int(out.value))}: {why}")
    return 1


def _takeoff(args) -> int:
    import pymavlink.dialects.v20.all as mavlink
    alt = math.nan if args.alt is None else _number(args.alt, "takeoff: altitude")
    if math.isfinite(alt) and not 0.0 < alt <= 1000.0:
        raise InputError(f"takeoff: altitude {alt:g} m outside (0, 1000] above home")
    console = _console()
    with _connect(args) as c:    # COMMAND_INT, relative frame: the altitude means above home, unambiguously
        out = c.command_int(mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                            math.nan, 0.0, 0.0, math.nan, 0, 0, alt)
        return _print_outcome(console, out)


def _land(args) -> int:
    import pymavlink.dialects.v20.all as mavlink
    return _simple_command(args, mavlink.MAV_CMD_NAV_LAND, 0.0, 0.0, 0.0, math.nan, math.nan, math.nan, math.nan)


def _pause(args) -> int:
    import pymavlink.dialects.v20.all as mavlink
    return _simple_command(args, mavlink.MAV_CMD_DO_PAUSE_CONTINUE, 0.0)


def _continue(args) -> int:
    import pymavlink.dialects.v20.all as mavlink
    return _simple_command(args, mavlink.MAV_CMD_DO_PAUSE_CONTINUE, 1.0)


def _arm(args) -> int:
    import pymavlink.dialects.v20.all as mavlink
    return _simple_command(args, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0,
                           21196.0 if args.force else 0.0)


def _disarm(args) -> int:
    import pymavlink.dialects.v20.all as mavlink
    return _simple_command(args, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0,
                           21196.0 if args.force else 0.0)


def _start(args) -> int:
    import pymavlink.dialects.v20.all as mavlink
    if args.first < 0 or args.last < 0:
        raise InputError("start: --first and --last must be >= 0")
    return _simple_command(args, mavlink.MAV_CMD_MISSION_START, float(args.first), float(args.last))


def _hold(args) -> int:
    import pymavlink.dialects.v20.all as mavlink
    return _simple_command(args, mavlink.MAV_CMD_NAV_LOITER_UNLIM)


def _rtl(args) -> int:
    import pymavlink.dialects.v20.all as mavlink
    return _simple_command(args, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)


def _goto(args) -> int:
    import pymavlink.dialects.v20.all as mavlink

    from mavlink_contract.mission import ALT_MAX_M, ALT_MIN_M
    lat = _number(args.lat, "goto: latitude")
    lon = _number(args.lon, "goto: longitude")
    alt = _number(args.alt, "goto: altitude")
    speed = _number(args.speed, "goto: --speed")
    if not -90.0 <= lat <= 90.0:
        raise InputError(f"goto: latitude {lat:g} deg outside [-90, 90]")
    if not -180.0 <= lon <= 180.0:
        raise InputError(f"goto: longitude {lon:g} deg outside [-180, 180]")
    if not ALT_MIN_M <= alt <= ALT_MAX_M:
        raise InputError(f"goto: altitude {alt:g} m outside [{ALT_MIN_M:g}, {ALT_MAX_M:g}]")
    flags = float(mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE)
    console = _console()
    with _connect(args) as c:
        if args.relative:
            out = c.command_int(mavlink.MAV_CMD_DO_REPOSITION,
                                mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, speed, flags, 0.0,
                                math.nan, int(round(lat * 1e7)), int(round(lon * 1e7)), alt)
        else:
            out = c.command(mavlink.MAV_CMD_DO_REPOSITION, speed, flags, 0.0, math.nan, lat, lon, alt)
        return _print_outcome(console, out)


def _mavproxy_map(args) -> int:
    import json

    from mavlink_contract.modes import MAV_TYPE, mavproxy_mode_map
    text = json.dumps(mavproxy_mode_map(), indent=2) + "\n"
    if not args.install:
        sys.stdout.write(text)
        return 0
    path = Path.home() / ".pymavlink" / "custom_mode_map.json"
    merged = {}
    if path.exists():                      # keep the entries of other vehicle types
        try:
            merged = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise InputError(f"{path}: not a JSON mode map ({exc}); nothing was written") from None
        if not isinstance(merged, dict):
            raise InputError(f"{path}: not a JSON object; nothing was written")
    merged.update(mavproxy_mode_map())
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(merged, indent=2) + "\n")
    print(f"wrote {path}: MAV_TYPE {int(MAV_TYPE)} modes {', '.join(mavproxy_mode_map()[str(int(MAV_TYPE))].values())}")
    return 0


# --- parameters ---------------------------------------------------------------------------------

def _check_name(name: str) -> str:
    if not name or len(name) > 16 or not name.isascii() or not name.isprintable() or " " in name:
        raise InputError(f"parameter name {name!r} is not 1..16 printable ASCII characters")
    return name


def _param_table(values, title: str):
    from rich.table import Table
    from rich.console import Group
    from rich.text import Text
    t = Table()
    t.add_column("index", justify="right")
    t.add_column("name")
    t.add_column("value", justify="right")
    for pv in values:
        t.add_row(str(pv.index), pv.name, _fmt(pv.value))
    return Group(Text(title), t)


def _fetch_all(c, console):
    with _progress(console, "reading parameters") as bar:
        task = bar.add_task("params", total=None)
        return c.param_list(progress=lambda done, total: bar.update(task, completed=done, total=total))


def _param_list(args) -> int:
    console = _console()
    with _connect(args) as c:
        params = _fetch_all(c, console)
    pat = args.pattern
    values = list(params.values())
    if pat:
        glob = pat if any(ch in pat for ch in "*?[") else f"*{pat}*"
        values = [pv for pv in values if fnmatch.fnmatchcase(pv.name.upper(), glob.upper())]
    console.print(_param_table(values, f"{len(values)} of {len(params)} parameters"
                               + (f" matching {pat!r}" if pat else "")))
    return 0


def _param_get(args) -> int:
    name = _check_name(args.name)
    console = _console()
    with _connect(args) as c:
        pv = c.param_get(name)
    if pv is None:
        raise InputError(f"unknown parameter {name!r} (the autopilot has no such parameter)")
    console.print(f"{pv.name} = {_fmt(pv.value)}")
    return 0


def _param_set(args) -> int:
    name = _check_name(args.name)
    value = _number(args.value, f"param set {name}")
    console = _console()
    with _connect(args) as c:
        cur = c.param_get(name)
        if cur is None:
            raise InputError(f"unknown parameter {name!r} (nothing was written)")
        out = c.param_set(name, value, old=cur.value, param_type=cur.type)
    return _report_set(console, out)


def _report_set(console, out) -> int:
    if out.accepted:
        console.print(f"{out.name}: {_fmt(out.old) if out.old is not None else '?'} -> "
                      f"{_fmt(out.value)} [green](accepted)[/green]")
        return 0
    why = "; ".join(out.statustexts) or "the autopilot kept the old value"
    console.print(f"{out.name}: [red]refused[/red] {_fmt(out.requested)}, still {_fmt(out.value)}: {why}")
    return 1


def _param_save(args) -> int:
    import yaml
    console = _console()
    out = Path(args.file)
    if out.parent and not out.parent.exists():
        raise InputError(f"{args.file}: directory {str(out.parent)!r} does not exist")
    with _connect(args) as c:
        params = _fetch_all(c, console)
    body = yaml.safe_dump({pv.name: float(_fmt(pv.value)) for pv in params.values()},
                          sort_keys=False, default_flow_style=False)
    header = (f"# tiltrotor parameters of system {c.sysid}, saved "
              f"{time.strftime('%Y-%m-%d %H:%M:%S')}; load with: param load FILE\n")
    out.write_text(header + body, encoding="utf-8")
    console.print(f"saved {len(params)} parameters to {args.file}")
    return 0


def read_param_file(path) -> list[tuple[str, float, int]]:
    """``(name, value, line)`` of a parameter YAML file (a mapping NAME: number).

    A top-level ``params:`` mapping is accepted too. Raises :class:`InputError`
    naming the file and the line of the first problem.
    """
    import yaml
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise InputError(f"{path}: {exc.strerror or exc}") from None
    try:
        root = yaml.compose(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}: " if mark is not None else ""
        raise InputError(f"{path}: {where}not valid YAML ({getattr(exc, 'problem', None) or exc})") from None
    if root is None:
        raise InputError(f"{path}: empty file (expected NAME: value lines)")
    if isinstance(root, yaml.MappingNode) and len(root.value) == 1 \
            and getattr(root.value[0][0], "value", None) == "params":
        root = root.value[0][1]
    if not isinstance(root, yaml.MappingNode):
        raise InputError(f"{path}: line {root.start_mark.line + 1}: expected a mapping of NAME: value")
    out, seen = [], set()
    for k, v in root.value:
        line = k.start_mark.line + 1
        name = k.value if isinstance(k, yaml.ScalarNode) else None
        if not isinstance(name, str) or not name:
            raise InputError(f"{path}: line {line}: bad parameter name")
        try:
            _check_name(name)
        except InputError as exc:
            raise InputError(f"{path}: line {line}: {exc}") from None
        if name in seen:
            raise InputError(f"{path}: line {line}: {name} given twice")
        seen.add(name)
        value = None
        if isinstance(v, yaml.ScalarNode) and v.style is None and v.tag != "tag:yaml.org,2002:bool":
            try:
                value = float(v.value.replace("_", ""))    # also 1e3, which YAML 1.1 reads as text
            except ValueError:
                value = None
        if value is None:
            shown = v.value if isinstance(v, yaml.ScalarNode) else "a " + type(v).__name__[:-4].lower()
            raise InputError(f"{path}: line {v.start_mark.line + 1}: value {shown!r} of {name} "
                             f"is not a number")
        if not math.isfinite(value):
            raise InputError(f"{path}: line {v.start_mark.line + 1}: value {v.value!r} of {name} "
                             f"is not finite")
        out.append((name, float(value), line))
    return out


def _param_load(args) -> int:
    from rich.table import Table

    from ground.client import f32
    wanted = read_param_file(args.file)
    console = _console()
    with _connect(args) as c:
        params = _fetch_all(c, console)
        for name, _v, line in wanted:
            if name not in params:
                raise InputError(f"{args.file}: line {line}: unknown parameter {name} "
                                 f"(nothing was written)")
        changes = [(name, params[name], v) for name, v, _ in wanted if f32(v) != params[name].value]
        if not changes:
            console.print(f"{args.file}: all {len(wanted)} parameters already have these values")
            return 0
        t = Table(title=f"{len(changes)} of {len(wanted)} parameters change", title_justify="left")
        for col in ("name", "current", "new"):
            t.add_column(col, justify="left" if col == "name" else "right")
        for name, pv, v in changes:
            t.add_row(name, _fmt(pv.value), _fmt(v))
        console.print(t)
        if args.dry_run:
            console.print("dry run: nothing written")
            return 0
        refused = 0
        for name, pv, v in changes:
            refused += _report_set(console, c.param_set(name, v, old=pv.value, param_type=pv.type))
    if refused:
        console.print(f"[red]{refused} of {len(changes)} values refused[/red]")
        return 1
    console.print(f"wrote {len(changes)} parameters")
    return 0


# --- telemetry ----------------------------------------------------------------------------------

def _watch(args) -> int:
    from rich.console import Console

    from ground.dashboard import run_watch
    console = Console() if sys.stdout.isatty() else _console()
    with _connect(args) as c:
        return run_watch(c, console, duration=args.duration, once=args.once, refresh_hz=args.rate)


def _record(args) -> int:
    from ground.record import TlogWriter, record
    out = Path(args.file)
    if out.parent and not out.parent.exists():
        raise InputError(f"{args.file}: directory {str(out.parent)!r} does not exist")
    console = _console()
    writer = TlogWriter(out)
    try:
        try:
            c = _connect(args, on_message=writer.write)
        except BaseException:
            writer.close()
            out.unlink(missing_ok=True)     # no autopilot: leave no empty log behind
            raise
        with c:
            console.print(f"recording system {c.sysid} to {args.file}"
                          + (f" for {args.duration:g} s" if args.duration else " (Ctrl-C to stop)"))
            seconds = record(c, writer, args.duration)
    finally:
        writer.close()
    console.print(f"recorded {writer.count} messages ({len(writer.types)} types) in {seconds:.1f} s "
                  f"to {args.file}")
    return 0


def _plot(args) -> int:
    from flightlog import plot_flight, read_log
    if Path(args.output).suffix.lower() != ".png":
        raise InputError(f"{args.output}: the plot is written as PNG (use a .png name)")
    log = read_log(args.log)
    titles = plot_flight(log, args.output, title=args.title)
    console = _console()
    console.print(f"{args.log}: {len(log)} samples -> {args.output}")
    for t in titles:
        console.print(f"  {t}")
    return 0
