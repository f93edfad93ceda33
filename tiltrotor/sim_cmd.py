"""``tiltrotor sim``: fly a scenario or a mission offline: the SITL's vehicle and the autopilot's core in one process."""

from __future__ import annotations

import argparse
import json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", metavar="SCENARIO|MISSION",
                        help="scenario name (params/scenarios/NAME.yaml), a scenario file, or a mission file "
                             "(.plan, .waypoints, mission .yaml) flown as `launch --lockstep` flies it")
    parser.add_argument("--controller", "--mode", dest="controller",
                        help="control law: nlpt, nlls, pendulum, dstable, hinf (default: the scenario's; NLLS "
                             "for a mission)")
    parser.add_argument("--duration", type=float,
                        help="simulated seconds (default: the scenario's; a mission from the ground: until landed and "
                             "disarmed, at most 300; airborne: 30)")
    parser.add_argument("--gains", help="cascade gain set (default, thesis, gps) or, for dstable/hinf, a gain file")
    parser.add_argument("--estimator", choices=("truth", "lkfui", "kf"),
                        help="position/velocity from the true state or a filter on the emulated DGPS "
                             "(default: the scenario's)")
    parser.add_argument("--rate", type=float, dest="rate_hz", help="controller rate in Hz (default 100)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the parameter draw and noise")
    parser.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], dest="overrides",
                        help="vehicle override (e.g. l=2.0) or uncertainty=0.3 (repeatable)")
    from configuration.presets import add_preset_argument

    add_preset_argument(parser)
    parser.add_argument("--json", action="store_true", help="print the scores as one JSON object")
    parser.add_argument("--plot", metavar="FILE.png", help="write a figure of the flight")
    parser.add_argument("--log", metavar="FILE.csv", help="write the flight log (one row per control period)")
    from .view_cmd import add_live_arguments

    add_live_arguments(parser)


def print_table(summary: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{summary['scenario']} - {summary['controller'].upper()} at {summary['rate_hz']:g} Hz "
                        f"(seed {summary['seed']})")
    table.add_column("metric")
    table.add_column("x", justify="right")
    table.add_column("y", justify="right")
    table.add_column("z", justify="right")
    table.add_column("psi", justify="right")
    m = summary["mse"]
    table.add_row("MSE (m², rad²)", *(f"{m[k]:.3e}" for k in ("x", "y", "z", "psi")))
    i = summary["iavu"]
    table.add_row("IAVU f_R, f_L, τ_αR, τ_αL", *(f"{i[k]:.4g}" for k in ("fR", "fL", "tauR", "tauL")))
    s = summary["max_swing"]
    table.add_row("max swing γ1, γ2 (deg)", f"{s['g1']:.3f}", f"{s['g2']:.3f}", "", "")
    table.add_row("saturation (s)", f"{summary['saturation_s']:.2f}", "", "", "")
    table.add_row("thrust inside limits (%)", f"{100 * summary['thrust_inside_limits']:.2f}", "", "", "")
    if "est_err" in summary:
        e = summary["est_err"]
        table.add_row("estimation error 95 % (m)", *(f"{e['p95'][k]:.3f}" for k in "xyz"), "")
        table.add_row("estimation error 99.8 % (m)", *(f"{e['p998'][k]:.3f}" for k in "xyz"), "")
        table.add_row("disturbance RMS error (N)", *(f"{summary['dist_rms'][k]:.3f}" for k in "xyz"), "")
        table.add_row("tracking within ±0.30 m", *(f"{summary['track_within_30cm'][k]:.1%}" for k in "xyz"), "")
    stable = "yes" if summary["stable"] else f"NO - {summary.get('reason', '')}"
    table.add_row("stable", stable, "", "", "")
    Console().print(table)


def _live_view(args):
    """``view(flight, meta, tee)`` for the runner when ``--view`` / ``--view-save`` is given, else None."""
    from .view_cmd import check_live

    if not check_live(args):
        return None

    def view(flight, meta, tee):
        from .view_cmd import live_writer

        ap, v = flight.autopilot.ap, flight.sitl.v

        def status() -> str:
            return (f"{ap.law_name.upper()}, {ap.flight_mode.name.lower()}, {ap.landed_state.name.lower()}, "
                    f"mission item {ap.mission_current}")
        return live_writer(args, "sim", v.params, meta, gps=v.gps, status=status, tee=tee)
    return view


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from sim.runner import is_mission_file, run_mission, run_scenario
    from sim.scenario import load_scenario

    from configuration.presets import with_preset

    from .progress import progress_bar

    args.overrides = with_preset(args.preset, args.overrides)
    view = _live_view(args)
    if is_mission_file(args.scenario):
        from configuration import sitl_spawn
        from sim.runner import MISSION_DURATION_AIR_S, MISSION_DURATION_GROUND_S

        ground = sitl_spawn(args.overrides) == "ground"
        duration = args.duration or (MISSION_DURATION_GROUND_S if ground else MISSION_DURATION_AIR_S)
        with progress_bar(f"sim {args.scenario}", duration, enabled=not args.json) as advance:
            res = run_mission(args.scenario, args.controller or "nlls", duration=duration, seed=args.seed,
                              estimator=args.estimator or "lkfui", overrides=args.overrides, log_path=args.log,
                              progress=advance, view=view, gains=args.gains, rate_hz=args.rate_hz)
    else:
        sc = load_scenario(args.scenario)
        if args.duration:
            sc = replace(sc, duration=args.duration)
        with progress_bar(f"sim {sc.name}", sc.duration, enabled=not args.json) as advance:
            res = run_scenario(sc, args.controller, seed=args.seed,
                               rate_hz=args.rate_hz, gains=args.gains, overrides=args.overrides,
                               estimator=args.estimator, progress=advance, log_path=args.log, view=view)
    if args.plot:
        from flightlog.plot import plot_flight

        plot_flight(res.log, args.plot,
                    title=f"{res.scenario} - {res.controller.upper()} at {res.rate_hz:g} Hz")
    summary = res.summary()
    if args.json:
        print(json.dumps(summary))
    else:
        print_table(summary)
    return 0
