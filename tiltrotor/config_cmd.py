"""``tiltrotor config show``: the effective configuration of a command, each value with its source."""

from __future__ import annotations

import argparse
import json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from configuration import COMMAND_FILES

    parser.add_argument("verb", choices=("show",), help="show: print every effective value and where it comes from")
    parser.add_argument("--command", choices=tuple(COMMAND_FILES), default="sim",
                        help="the command whose configuration to show (default sim)")
    parser.add_argument("--scenario", help="apply a scenario's vehicle overrides (sim, sweep, sitl, launch)")
    parser.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], dest="overrides",
                        help="namespace.key=value (vehicle.l=2, sitl.rate_hz=200, gps.rate_hz=5) or an "
                             "unambiguous bare key, exactly as the command takes it (repeatable)")
    from configuration.presets import add_preset_argument

    add_preset_argument(parser)
    parser.add_argument("--json", action="store_true",
                        help='one object {"command", "files": {ns: {"path", "values": {key: '
                             '{"value", "unit", "source"}}}}}')


def _text(value) -> str:
    if isinstance(value, float):
        return f"{value:.10g}"
    if isinstance(value, list):
        return "[" + ", ".join(_text(v) for v in value) + "]"
    return str(value)


def run(args: argparse.Namespace) -> int:
    from configuration import load_config

    cfg = load_config(args.overrides, command=args.command, scenario=args.scenario, preset=args.preset)
    if args.json:
        print(json.dumps(cfg.as_json()))
        return 0
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"tiltrotor {args.command}: effective configuration")
    table.add_column("key")
    table.add_column("value", justify="right", overflow="fold")
    table.add_column("unit")
    table.add_column("source", overflow="fold")
    for e in cfg.entries():
        table.add_row(f"{e.namespace}.{e.key}", _text(e.value), e.unit, e.source)
    Console(width=160).print(table)
    return 0
