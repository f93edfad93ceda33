"""``tiltrotor animate``: a short 3-D animation of a flight log (GIF, or MP4 with ffmpeg), no display needed."""

from __future__ import annotations

import argparse
import sys
import time


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", metavar="LOG", help="flight log: the SITL's .csv / .npz or the ground CLI's .tlog")
    parser.add_argument("-o", "--output", required=True, metavar="FILE.gif|FILE.mp4", help="the animation")
    parser.add_argument("--fps", type=int, default=12, help="frames per second (default 12)")
    parser.add_argument("--duration", type=float, default=8.0,
                        help="length of the clip in seconds; the flight is time-compressed to fit (default 8)")
    parser.add_argument("--size", default="640x320", metavar="WxH", help="frame size in pixels (default 640x320)")
    parser.add_argument("--title", help="title (default: mission or scenario, law, estimator)")
    parser.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], dest="overrides",
                        help="vehicle key drawn (l=2.0 for a flight flown with --set vehicle.l=2.0)")


def run(args: argparse.Namespace) -> int:
    from flightlog.log import FlightLogError, read_log
    from flightview.animate import AnimateError, animate_flight

    from .progress import progress_bar
    from .view_cmd import vehicle_for_view

    try:
        w, h = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        print(f"tiltrotor animate: --size {args.size!r}: expected WIDTHxHEIGHT in pixels, e.g. 640x320",
              file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    try:
        log = read_log(args.log)
        n = max(1, int(round(args.fps * args.duration)))
        with progress_bar(f"animate {args.output}", n) as advance:
            out = animate_flight(log, vehicle_for_view(args.overrides), args.output, fps=args.fps,
                                 duration=args.duration, title=args.title, size_px=(w, h), progress=advance)
    except (FlightLogError, AnimateError) as exc:
        print(f"tiltrotor animate: {exc}", file=sys.stderr)
        return 2
    print(f"{args.output}: {out['frames']} frames at {out['fps']} fps ({out['speedup']:.1f}x the flight), "
          f"{out['bytes'] / 1e6:.2f} MB in {time.perf_counter() - t0:.1f} s")
    return 0
