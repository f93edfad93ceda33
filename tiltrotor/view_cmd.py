"""``tiltrotor view``: replay a flight log in Rerun (3-D scene, time series, events), or write it as ``.rrd``.

Also the ``--view`` / ``--view-save`` options of ``sim``, ``sitl`` and ``launch``
(:func:`add_live_arguments`, :func:`live_writer`), which stream the flight as it
is flown. Needs the ``[view]`` extra (rerun-sdk).
"""

from __future__ import annotations

import argparse
import os
import sys
import time


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", metavar="LOG", help="flight log: the SITL's .csv / .npz or the ground CLI's .tlog")
    parser.add_argument("--save", metavar="FILE.rrd", help="write the recording to FILE.rrd (no window)")
    parser.add_argument("--web", action="store_true",
                        help="serve the web viewer on a free port (print its URL) until Ctrl-C")
    parser.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], dest="overrides",
                        help="vehicle key drawn (l=2.0 for a flight flown with --set vehicle.l=2.0)")
    parser.add_argument("--json", action="store_true", help="print what was recorded as one JSON object")


def add_live_arguments(parser: argparse.ArgumentParser) -> None:
    """``--view`` and ``--view-save`` of the commands that fly."""
    parser.add_argument("--view", action="store_true",
                        help="stream the flight to the Rerun viewer as it is flown (needs the [view] extra)")
    parser.add_argument("--view-save", metavar="FILE.rrd",
                        help="write the live Rerun recording to FILE.rrd as the flight is flown (no window)")


def vehicle_for_view(overrides):
    """The vehicle drawn: ``params/vehicle.yaml`` with ``KEY=VALUE`` (or ``vehicle.KEY=VALUE``) overrides."""
    from dynamics.params import load_vehicle

    return load_vehicle(None, [o.removeprefix("vehicle.") for o in overrides] or None)


def _display_check(option: str) -> None:
    """ParamError when the native viewer cannot open a window (Linux without X11 or Wayland)."""
    from dynamics.config import ParamError

    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise ParamError(option, None, "no display (DISPLAY and WAYLAND_DISPLAY unset) for the viewer window; "
                                       "write the recording instead (view --save / --view-save FILE.rrd) "
                                       "or serve it (view --web)")


def _require() -> None:
    """ParamError naming the extra to install when rerun-sdk is missing."""
    from dynamics.config import ParamError

    from flightview.rerun_view import INSTALL_HINT

    try:
        import rerun  # noqa: F401
    except ImportError:
        raise ParamError("rerun-sdk", None, f"not installed; the 3-D view needs it: {INSTALL_HINT}") from None


def check_live(args) -> bool:
    """True if ``--view`` or ``--view-save`` is given; ParamError (exit 2) if rerun is missing or ``--view`` has
    no display, so a command fails before it flies."""
    if not (getattr(args, "view", False) or getattr(args, "view_save", None)):
        return False
    _require()
    if args.view:
        _display_check("--view")
    return True


def live_writer(args, command: str, params, meta: dict, *, gps=None, status=None, tee=None):
    """A :class:`flightview.rerun_view.RerunLogWriter` for ``--view`` / ``--view-save``, or None if neither.

    Raises ParamError (exit 2) when rerun is missing or ``--view`` has no display.
    """
    if not check_live(args):
        return None
    from flightview.rerun_view import RerunLogWriter, open_recording

    name = f"tiltrotor {command} " + " ".join(str(meta[k]) for k in ("mission", "scenario") if meta.get(k))
    rec = open_recording(name.strip(), save=args.view_save, spawn=args.view)
    return RerunLogWriter(rec, params, meta, gps=gps, status=status, tee=tee)


def run(args: argparse.Namespace) -> int:
    import json

    from flightlog.log import FlightLogError, read_log

    try:
        log = read_log(args.log)
    except FlightLogError as exc:
        print(f"tiltrotor view: {exc}", file=sys.stderr)
        return 2
    _require()
    if not args.save and not args.web:
        _display_check("viewer")
    from flightview.rerun_view import log_flight, open_recording
    from flightview.sources import dgps_fixes, tlog_extras

    params = vehicle_for_view(args.overrides)
    if log.meta.get("source") == "tlog":
        fixes, events = tlog_extras(args.log)
    else:
        fixes, events = dgps_fixes(log), []
    t0 = time.perf_counter()
    rec = open_recording(os.path.basename(args.log), save=args.save, spawn=not args.save and not args.web,
                         web=args.web, has_estimate=log.est_pos is not None)
    counts = log_flight(rec, log, params, fixes=fixes, events=events)
    wall = time.perf_counter() - t0
    out = {"log": args.log, **counts, "wall_s": round(wall, 3)}
    if args.save:
        rec.disconnect()
        out.update(rrd=args.save, bytes=os.path.getsize(args.save))
    if args.json:
        print(json.dumps(out))
    else:
        where = f" -> {args.save} ({out['bytes'] / 1e6:.1f} MB)" if args.save else ""
        print(f"{args.log}: {counts['rows']} rows, {counts['fixes']} DGPS fixes, {counts['events']} events{where} "
              f"in {wall:.2f} s")
    if args.web:
        print("serving the web viewer; Ctrl-C to stop", flush=True)
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass
    return 0
