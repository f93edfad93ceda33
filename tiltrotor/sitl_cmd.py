"""``tiltrotor sitl``: the simulated vehicle as a MAVLink UDP process."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--port", type=int, help="UDP port to listen on at 127.0.0.1 (= --set sitl.port=P)")
    pace = parser.add_mutually_exclusive_group()
    pace.add_argument("--lockstep", dest="lockstep", action="store_true", default=True,
                      help="advance one control period per actuator message (default)")
    pace.add_argument("--realtime", dest="lockstep", action="store_false", help="pace by the wall clock")
    parser.add_argument("--duration", type=float, help="stop after this many simulated seconds")
    parser.add_argument("--seed", type=int, help="seeds the DGPS, sensor noise and parameter draw (= --set sitl.seed=N)")
    parser.add_argument("--uncertainty", type=float,
                        help="draw the true masses and inertias within +-this fraction of nominal "
                             "(= --set sitl.uncertainty=F)")
    parser.add_argument("--scenario", help="take the disturbance profile (and vehicle overrides) of a scenario")
    parser.add_argument("--log", metavar="FILE.csv", help="write the true state, one row per control period")
    parser.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], dest="overrides",
                        help="vehicle.KEY, sitl.KEY or gps.KEY (vehicle.l=2.0, sitl.spawn_altitude_m=20, "
                             "gps.outages=[[5,12]]); unambiguous bare keys too (docs/configuration.md)")
    from configuration.presets import add_preset_argument

    add_preset_argument(parser)
    parser.add_argument("--connect-timeout", type=float, default=30.0,
                        help="seconds to wait for the autopilot's first message")
    from .view_cmd import add_live_arguments

    add_live_arguments(parser)
    parser.add_argument("--report-json", metavar="FILE",
                        help="at exit, write the final figures to FILE as one JSON object (status, exit_code, "
                             "t_end, steps, wall_s, realtime_factor, resent_frames, bad_packets, pid, log)")


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from configuration import COMMAND_FILES, load_config, split_set

    from sitl.process import main_loop
    from sitl.vehicle import SitlVehicle

    from configuration.presets import with_preset

    files = COMMAND_FILES["sitl"]
    per = split_set(with_preset(args.preset, args.overrides, files), files, "sitl")
    per["sitl"].update({k: v for k, v in (("port", args.port), ("seed", args.seed),
                                          ("uncertainty", args.uncertainty)) if v is not None})
    sc = None
    disturbance, inverted = None, False
    if args.scenario:
        from sim.scenario import load_scenario

        sc = load_scenario(args.scenario)
        disturbance = sc.disturbance
        inverted = sc.load == "upright"
    conf = load_config(per, command="sitl", scenario=sc)
    cfg, sensors, nominal = conf.sitl, conf.gps, conf.vehicle
    meta = {"source": "sitl", "seed": cfg.seed, "uncertainty": cfg.uncertainty, "rate_hz": cfg.rate_hz}
    if sc is not None:
        meta["scenario"] = sc.name
    params = nominal.perturbed(cfg.uncertainty, np.random.default_rng(cfg.seed)) if cfg.uncertainty else nominal
    vehicle = SitlVehicle(params, cfg, sensors, seed=cfg.seed, disturbance=disturbance, inverted=inverted)
    return main_loop(vehicle, cfg.port, args.lockstep, args.duration,
                     args.log, meta, connect_timeout=args.connect_timeout,
                     on_report=_reporter(args.report_json, args.log, vehicle), view=_live_view(args))


def _live_view(args):
    """``view(vehicle, meta, tee)`` for :func:`sitl.process.main_loop` with ``--view`` / ``--view-save``, else None."""
    from .view_cmd import check_live

    if not check_live(args):
        return None
    from .view_cmd import live_writer

    return lambda vehicle, meta, tee: live_writer(args, "sitl", vehicle.params, meta, gps=vehicle.gps, tee=tee)


def _reporter(path: str | None, log_path: str | None, vehicle=None):
    """``on_report`` for :func:`sitl.process.main_loop`: the final figures to ``path`` (``--report-json``).

    ``gamma_eq`` is the plant's hanging equilibrium (its true, perhaps drawn, parameters): the centre of the
    load swing that ``launch`` scores, as the offline runner does.
    """
    if not path:
        return None
    gamma_eq = [float(g) for g in vehicle.equilibrium.q[8:10]] if vehicle is not None else None

    def write(rep) -> None:
        from .report import write_report

        write_report(path, {"process": "sitl", "status": rep.status.name.lower(), "exit_code": rep.status.value,
                            "t_end": float(rep.t_end), "steps": int(rep.steps), "wall_s": float(rep.wall_s),
                            "realtime_factor": rep.realtime_factor if rep.wall_s > 0 else None,
                            "resent_frames": int(rep.resent_frames), "bad_packets": int(rep.rx_errors),
                            "log": log_path, "gamma_eq": gamma_eq, "stages": rep.stages})
    return write
