"""``tiltrotor demo`` (``make demo``): the SITL/autopilot pair flies the whole cycle of the thesis square.

Starts both processes on free 127.0.0.1 ports, uploads ``missions/square.plan``
(2.5 m per side at 0.5 m/s, 10 m up) to the autopilot as a ground station would,
and flies the cycle a pilot flies, in lockstep, NLLS on the LKFUI estimate: landed
and disarmed at home (load on the ground, cable slack) -> armed once the pre-arm
checks pass -> the mission takes off (the climb pauses where the load has lifted
off until its swing settles) -> the square -> RTL when the mission is complete ->
the landing sets the load down, then the vehicle -> touchdown detected from the
estimate -> disarmed. Prints the flight's scores with the phase times, the
lift-off swing, the touchdown speed and the landing error, and writes a plot of
it (with the cable and ground panel).
"""

from __future__ import annotations

import argparse

from . import launch_cmd


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--plot", default="demo-square.png", help="figure of the flight (default demo-square.png)")
    parser.add_argument("--log", default="demo-square.csv", help="the SITL's flight log (default demo-square.csv)")


def run(args: argparse.Namespace) -> int:
    from flightlog.log import read_log
    from flightlog.plot import plot_flight

    print("tiltrotor demo: SITL + autopilot over MAVLink UDP (lockstep), mission missions/square.plan, NLLS on LKFUI:"
          " landed -> arm -> take-off (the load lifts off) -> square -> RTL -> landing -> disarmed")
    la = argparse.Namespace(mission="missions/square.plan", mode="NLLS", lockstep=True, duration=150.0, seed=0,
                            estimator="lkfui", scenario=None, log=args.log, gcs=[], json=False, timeout=60.0)
    status = launch_cmd.run(la)
    try:
        panels = plot_flight(read_log(args.log), args.plot, title="Thesis square, the whole cycle from the ground, NLLS on LKFUI, SITL/autopilot pair")
        print(f"plot: {args.plot} ({len(panels)} panels); flight log: {args.log}")
    except (OSError, ValueError) as exc:
        print(f"no plot: {exc}")
    print(_view_hint(args.log))
    return status


def _view_hint(log: str) -> str:
    """How to see the flight in 3-D: the commands, or how to get the ``[view]`` extra first."""
    import importlib.util

    animate = f"tiltrotor animate {log} -o demo-square.gif"
    if importlib.util.find_spec("rerun") is None:
        return (f"3-D view: pip install -e '.[view]' (rerun-sdk), then tiltrotor view {log}; "
                f"without it: {animate}")
    return f"3-D view: tiltrotor view {log} (or --save demo-square.rrd, --web); animation: {animate}"
