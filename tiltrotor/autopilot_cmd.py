"""``tiltrotor autopilot``: the autopilot as a MAVLink UDP process (SITL link + ground stations)."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--sitl-port", type=int, help="UDP port of the SITL on 127.0.0.1 (default 14560)")
    parser.add_argument("--gcs", action="append", default=[], metavar="udpout:HOST:PORT|udpin:HOST:PORT",
                        help="ground-station endpoint, repeatable (default udpout:127.0.0.1:14550)")
    pace = parser.add_mutually_exclusive_group()
    pace.add_argument("--lockstep", dest="lockstep", action="store_true", default=True,
                      help="answer each SITL frame at once (default)")
    pace.add_argument("--realtime", dest="lockstep", action="store_false", help="100 Hz wall-clock loop")
    parser.add_argument("--mode", help="initial control law: NLPT, NLLS, PENDULUM, DSTABLE, HINF")
    parser.add_argument("--estimator", choices=("lkfui", "kf", "truth"))
    parser.add_argument("--sysid", type=int)
    parser.add_argument("--compid", type=int)
    parser.add_argument("--signing-key", metavar="HEX64",
                        help="sign the ground-station link with this 32-byte key (64 hex digits); off by default")
    parser.add_argument("--duration", type=float, help="stop after this many simulated seconds")
    parser.add_argument("--exit-on-sitl-loss", type=float, metavar="S",
                        help="exit when the SITL has been silent this long (default: keep serving ground stations)")
    parser.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], dest="overrides",
                        help="params/autopilot.yaml key (e.g. gains=thesis) or vehicle parameter")


def run(args: argparse.Namespace) -> int:
    from autopilot.config import AutopilotConfig, load_autopilot_config
    from autopilot.core import Autopilot
    from autopilot.process import AutopilotProcess, install_sigterm
    from dynamics.config import ParamError, parse_overrides
    from dynamics.model import TiltrotorModel
    from dynamics.params import load_vehicle
    from mavlink_contract.geodesy import field_home

    ov = parse_overrides(args.overrides)
    keys = set(AutopilotConfig.__dataclass_fields__)
    cli = {k: v for k, v in (("mode", args.mode), ("estimator", args.estimator), ("sysid", args.sysid),
                             ("compid", args.compid), ("sitl_port", args.sitl_port)) if v is not None}
    cfg = load_autopilot_config(overrides={**{k: v for k, v in ov.items() if k in keys}, **cli})
    model = TiltrotorModel(load_vehicle(overrides={k: v for k, v in ov.items() if k not in keys}))
    home = field_home()
    key = None
    if args.signing_key is not None:
        try:
            key = bytes.fromhex(args.signing_key)
        except ValueError:
            key = b""
        if len(key) != 32:
            raise ParamError("--signing-key", None, "expected 64 hexadecimal digits (a 32-byte key)")
    install_sigterm()
    ap = Autopilot(cfg, model, home)
    proc = AutopilotProcess(ap, cfg.sitl_port, args.gcs, args.lockstep, cfg.sysid, cfg.compid, signing_key=key)
    proc.say(f"autopilot: {cfg.mode} on {cfg.estimator}, SITL at 127.0.0.1:{cfg.sitl_port}, "
             f"ground stations {', '.join(args.gcs) or 'udpout:127.0.0.1:14550'}")
    return proc.run(args.duration, args.exit_on_sitl_loss)
