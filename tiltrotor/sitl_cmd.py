"""``tiltrotor sitl``: the simulated vehicle as a MAVLink UDP process."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--port", type=int, help="UDP port to listen on at 127.0.0.1 (default params/sitl.yaml)")
    pace = parser.add_mutually_exclusive_group()
    pace.add_argument("--lockstep", dest="lockstep", action="store_true", default=True,
                      help="advance one control period per actuator message (default)")
    pace.add_argument("--realtime", dest="lockstep", action="store_false", help="pace by the wall clock")
    parser.add_argument("--duration", type=float, help="stop after this many simulated seconds")
    parser.add_argument("--seed", type=int, default=0, help="seeds the DGPS, sensor noise and parameter draw")
    parser.add_argument("--uncertainty", type=float, default=0.0,
                        help="draw the true masses and inertias within +-this fraction of nominal")
    parser.add_argument("--scenario", help="take the disturbance profile (and vehicle overrides) of a scenario")
    parser.add_argument("--log", metavar="FILE.csv", help="write the true state, one row per control period")
    parser.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], dest="overrides",
                        help="vehicle parameter (l=2.0), params/sitl.yaml key (spawn_altitude_m=20) or "
                             "params/sensors.yaml key (outages=[[5,12]], dropout_prob=0.1)")
    parser.add_argument("--connect-timeout", type=float, default=30.0,
                        help="seconds to wait for the autopilot's first message")


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from dynamics.config import parse_overrides
    from dynamics.params import load_vehicle

    from sitl.config import SitlConfig, load_sitl_config
    from sitl.gps import SensorParams, load_sensors
    from sitl.process import main_loop
    from sitl.vehicle import SitlVehicle

    ov = parse_overrides(args.overrides)
    sitl_keys = set(SitlConfig.__dataclass_fields__)
    cfg = load_sitl_config(overrides={k: v for k, v in ov.items() if k in sitl_keys})
    sensor_keys = set(SensorParams.__dataclass_fields__) - {"source"}
    sensors = load_sensors(overrides={k: v for k, v in ov.items() if k in sensor_keys})
    vehicle_ov = {k: v for k, v in ov.items() if k not in sitl_keys | sensor_keys}
    disturbance, inverted = None, False
    meta = {"source": "sitl", "seed": args.seed, "uncertainty": args.uncertainty, "rate_hz": cfg.rate_hz}
    if args.scenario:
        from sim.scenario import load_scenario

        sc = load_scenario(args.scenario)
        vehicle_ov = {**sc.vehicle, **vehicle_ov}
        disturbance = sc.disturbance
        inverted = sc.load == "upright"
        meta["scenario"] = sc.name
    nominal = load_vehicle(overrides=vehicle_ov)
    params = nominal.perturbed(args.uncertainty, np.random.default_rng(args.seed)) if args.uncertainty else nominal
    vehicle = SitlVehicle(params, cfg, sensors, seed=args.seed, disturbance=disturbance, inverted=inverted)
    return main_loop(vehicle, args.port if args.port is not None else cfg.port, args.lockstep, args.duration,
                     args.log, meta, connect_timeout=args.connect_timeout)
