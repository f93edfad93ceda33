"""``tiltrotor campaign run|report``: experiment campaigns on a local pool or a Dask cluster (docs/campaigns.md)."""

from __future__ import annotations

import argparse
import json
import os
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    verbs = parser.add_subparsers(dest="verb", metavar="VERB")
    verbs.required = True
    run = verbs.add_parser("run", help="fly every flight of a campaign file into a table",
                           description="Fly every flight of a campaign file; one row per flight in DIR/table.csv.")
    run.add_argument("file", metavar="FILE", help="campaign file, or the name of a shipped one (params/campaigns)")
    run.add_argument("--engine", choices=("local", "dask"), default="local",
                     help="local: a process pool on this machine; dask: a Dask distributed cluster")
    run.add_argument("--address", help="dask scheduler address (tcp://host:8786) or scheduler file (.json); "
                                       "without it --engine dask starts a local cluster on 127.0.0.1")
    run.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                     help="processes of the local pool or of the local Dask cluster (default: the cores)")
    run.add_argument("--out", metavar="DIR", help="output directory (default: campaigns/NAME)")
    run.add_argument("--resume", action="store_true", help="keep the finished rows of DIR and fly the rest")
    run.add_argument("--dry-run", action="store_true", help="validate every point and print the plan; fly nothing")
    run.add_argument("--json", action="store_true", help="print one JSON object (counts, wall time, table path)")
    rep = verbs.add_parser("report", help="plots and worst runs of a campaign table",
                           description="Histograms, metric vs factor, stability map, worst runs with commands.")
    rep.add_argument("directory", metavar="DIR")
    rep.add_argument("-o", "--output", metavar="FILE", help="report.html (default DIR/report.html) or report.png")
    rep.add_argument("--worst", type=int, default=10, metavar="N", help="worst runs listed (default 10)")
    rep.add_argument("--by", default="mse.xyz", metavar="METRIC",
                     help="ranking of the worst runs (default mse.xyz = mse.x + mse.y + mse.z)")
    rep.add_argument("--map", metavar="A,B", help="the two dimensions of the stability map (default: the first two "
                                                  "varied: factors, controller, estimator)")
    rep.add_argument("--json", action="store_true", help="print the worst runs as one JSON object")


def _run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from campaign import load_campaign, make_engine, run_campaign
    from campaign.run import prepare

    from .progress import progress_bar

    c = load_campaign(args.file)
    out = Path(args.out or Path("campaigns") / c.name)
    if args.dry_run:
        from campaign.design import flights, validate

        specs = flights(c)
        validate(c, specs)
        plan = {"campaign": c.name, "flights": len(specs), "points": len({s.point for s in specs}),
                "controllers": list(c.controllers), "estimators": list(dict.fromkeys(s.estimator for s in specs)),
                "seeds": len(c.seeds), "factors": c.factor_names}
        print(json.dumps(plan) if args.json else
              f"campaign {c.name}: {plan['flights']} flights = {plan['points']} points x {len(c.controllers)} laws x "
              f"{len(plan['estimators'])} estimators x {plan['seeds']} seeds; every point valid")
        return 0
    if args.workers < 1:
        from dynamics.config import ParamError

        raise ParamError("--workers", str(args.workers), "must be at least 1")
    engine = make_engine(args.engine, address=args.address, workers=args.workers)
    prepared = prepare(c, out, args.resume)
    todo = len(prepared[0]) - len(prepared[1])
    with engine, progress_bar(f"campaign {c.name}", todo, enabled=not args.json) as advance:
        res = run_campaign(c, out, engine, resume=args.resume, progress=advance, prepared=prepared)
    info = {"campaign": res.campaign, "flights": res.flights, "skipped": res.skipped, "ran": res.ran,
            "failed": res.failed, "unstable": res.unstable, "wall_s": round(res.wall_s, 3),
            "flights_per_minute": round(res.flights_per_minute, 2) if res.ran else None, "engine": res.engine,
            "table": str(out / "table.csv")}
    if args.json:
        print(json.dumps(info))
    else:
        rate = f" ({info['flights_per_minute']:g} per minute)" if res.ran else ""
        print(f"campaign {res.campaign}: {res.ran} flown in {res.wall_s:.1f} s{rate} on {res.engine}, "
              f"{res.skipped} already done; {res.unstable} unstable, {res.failed} failed -> {info['table']}")
    return 0


def _report(args: argparse.Namespace) -> int:
    from campaign.report import write_report

    map_dims = None
    if args.map:
        parts = [p.strip() for p in args.map.split(",")]
        if len(parts) != 2 or not all(parts):
            from dynamics.config import ParamError

            raise ParamError("--map", args.map, "expected two dimensions A,B")
        map_dims = (parts[0], parts[1])
    out, bad = write_report(args.directory, args.output, n_worst=args.worst, by=args.by, map_dims=map_dims)
    if args.json:
        print(json.dumps({"report": str(out), "worst": bad}))
        return 0
    print(f"report -> {out}")
    if bad:
        print(f"worst runs (by {args.by}; unstable first):", file=sys.stdout)
        for b in bad:
            metric = b[args.by]
            text = f"{metric:.4g}" if isinstance(metric, float) else str(metric)
            print(f"  flight {b['flight']:>4}  {b['status']:<9} {args.by}={text}  {b['reason'] or ''}".rstrip())
            print(f"    {b['command']}")
    return 0


def run(args: argparse.Namespace) -> int:
    return _run(args) if args.verb == "run" else _report(args)
