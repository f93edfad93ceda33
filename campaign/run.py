"""Run a campaign into a directory: validate every point, skip finished flights, journal each row, write the table."""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

from dynamics.config import ParamError

from .design import FlightSpec, flights, plan_digest, validate
from .spec import Campaign
from .table import MANIFEST, Journal, code_version, write_table


@dataclass
class CampaignRun:
    """What one ``campaign run`` did."""

    campaign: str
    out: str
    flights: int
    skipped: int
    ran: int
    failed: int
    unstable: int
    wall_s: float
    engine: str

    @property
    def flights_per_minute(self) -> float:
        return 60.0 * self.ran / self.wall_s if self.wall_s > 0 else float("nan")


def manifest(c: Campaign, specs: list[FlightSpec]) -> dict:
    """What the output directory records about the plan (the report and ``--resume`` read it)."""
    return {"campaign": c.name, "source": c.source, "description": c.description, "digest": plan_digest(specs),
            "flights": len(specs), "scenario": c.scenario, "mission": c.mission, "duration": c.duration,
            "controllers": list(c.controllers), "estimators": list(c.estimators), "gains": c.gains,
            "rate_hz": c.rate_hz, "set": list(c.fixed), "design": c.design, "points": c.points,
            "design_seed": c.design_seed, "seeds": list(c.seeds), "factors": [asdict(f) for f in c.factors],
            "code_version": code_version()}


def prepare(c: Campaign, out: Path, resume: bool) -> tuple[list[FlightSpec], dict]:
    """The plan and the finished rows of ``out`` (refusing a directory of another plan, or without ``resume``)."""
    specs = flights(c)
    validate(c, specs)
    m = manifest(c, specs)
    mpath = out / MANIFEST
    rows = Journal(out).read()
    if rows:
        if not resume:
            raise ParamError(out, None, f"holds {len(rows)} flights of campaign results already: pass --resume to "
                                        "finish them, or choose another --out")
        old = json.loads(mpath.read_text(encoding="utf-8")) if mpath.exists() else {}
        if old.get("digest") != m["digest"]:
            raise ParamError(out, None, f"was written by another plan (campaign {old.get('campaign')!r}, "
                                        f"digest {old.get('digest')}; this file's is {m['digest']}): "
                                        "the campaign file changed; choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    if not rows:
        mpath.write_text(json.dumps(m, indent=1) + "\n", encoding="utf-8")
    done = rows if resume else {}
    return specs, done


def run_campaign(c: Campaign, out: str | Path, engine, *, resume: bool = False,
                 progress: Callable[[int], None] | None = None, prepared: tuple | None = None) -> CampaignRun:
    """Fly every flight of ``c`` not yet in ``out`` on ``engine`` (an entered engine of :mod:`campaign.engines`).

    Each finished row is appended to ``out/flights.jsonl`` at once, so an interrupted
    run loses only the flights in the air; ``out/table.csv`` is written at the end
    (also after an interruption) from every row so far. ``progress(n)`` gets the
    number of flights finished in this run. ``prepared`` is what :func:`prepare` returned
    for the same arguments (the caller counted the flights to go first).
    """
    out = Path(out)
    specs, done = prepared if prepared is not None else prepare(c, out, resume)
    todo = [s for s in specs if s.flight not in done]
    journal = Journal(out)
    count = {"ran": 0, "failed": 0, "unstable": 0}

    def on_row(row: dict) -> None:
        journal.append(row)
        done[int(row["flight"])] = row
        count["ran"] += 1
        count["failed"] += row["status"] in ("failed", "error")
        count["unstable"] += not row["stable"]
        if progress is not None:
            progress(count["ran"])

    t0 = time.perf_counter()
    try:
        if todo:
            engine.run(todo, on_row)
    finally:
        journal.close()
        write_table(out, done, c.factor_names)
    return CampaignRun(campaign=c.name, out=str(out), flights=len(specs), skipped=len(specs) - len(todo),
                       ran=count["ran"], failed=count["failed"], unstable=count["unstable"],
                       wall_s=time.perf_counter() - t0, engine=engine.describe())
