"""Design points of a campaign and the flights they expand to.

``grid``: the full product of the factors' values (first factor slowest).
``lhs``: a Latin hypercube of ``points`` rows: each factor's (0, 1) range is cut
into ``points`` equal strata, one draw per stratum, strata shuffled independently
per factor (McKay, Beckman & Conover 1979), then mapped through the factor's
inverse CDF. ``random``: ``points`` independent draws. Both draw from
``numpy.random.default_rng(design_seed)``, so a campaign file always gives the
same points. Every point is flown by every law and estimator with the same
seeds (common random numbers: two laws meet the same draws).
"""

from __future__ import annotations

import hashlib
import itertools
import json
from dataclasses import asdict, dataclass

import numpy as np

from dynamics.config import ParamError

from .spec import DISTURBANCE_FACTORS, Campaign, override_text


@dataclass(frozen=True)
class FlightSpec:
    """One flight of a campaign: everything a worker needs, nothing it must look up (picklable)."""

    campaign: str
    flight: int
    point: int
    controller: str
    estimator: str | None
    seed: int
    values: tuple[tuple[str, object], ...]
    scenario: str | None = None
    mission: str | None = None
    duration: float | None = None
    gains: str | None = None
    rate_hz: float | None = None
    fixed: tuple[str, ...] = ()

    @property
    def overrides(self) -> list[str]:
        """The ``--set`` items of this flight: the campaign's fixed ones, then its factor values."""
        return list(self.fixed) + [f"{k}={override_text(v)}" for k, v in self.values if k not in DISTURBANCE_FACTORS]

    @property
    def disturbance_scale(self) -> dict[str, float] | None:
        """Per-axis multipliers of the scenario's force steps from the ``disturbance.*`` factors, or None."""
        vals = dict(self.values)
        if not any(k in vals for k in DISTURBANCE_FACTORS):
            return None
        s = float(vals.get("disturbance.scale", 1.0))
        return {ax: s * float(vals.get(f"disturbance.{ax}", 1.0)) for ax in "xyz"}


def design_points(c: Campaign) -> list[dict[str, object]]:
    """The campaign's points: one mapping factor -> value each (one empty point without factors)."""
    if c.design == "grid":
        return [dict(zip(c.factor_names, combo)) for combo in itertools.product(*(f.values for f in c.factors))]
    rng = np.random.default_rng(c.design_seed)
    n, k = c.points, len(c.factors)
    if c.design == "lhs":
        u = np.empty((n, k))
        for j in range(k):
            u[:, j] = (rng.permutation(n) + rng.random(n)) / n
    else:
        u = rng.random((n, k))
    u = np.clip(u, 1e-12, 1.0 - 1e-12)
    return [{f.name: f.from_unit(float(u[i, j])) for j, f in enumerate(c.factors)} for i in range(n)]


def flights(c: Campaign) -> list[FlightSpec]:
    """Every flight: points x laws x estimators x seeds, in that nesting (the table's row order)."""
    from sim.scenario import load_scenario

    default_est = load_scenario(c.scenario).estimator if c.scenario is not None else "lkfui"
    out = []
    for p, values in enumerate(design_points(c)):
        for law, est, seed in itertools.product(c.controllers, c.estimators, c.seeds):
            out.append(FlightSpec(campaign=c.name, flight=len(out), point=p, controller=law,
                                  estimator=est or default_est,
                                  seed=seed, values=tuple(values.items()), scenario=c.scenario, mission=c.mission,
                                  duration=c.duration, gains=c.gains, rate_hz=c.rate_hz, fixed=c.fixed))
    return out


def plan_digest(specs: list[FlightSpec]) -> str:
    """A short hash of the flight plan (``--resume`` refuses a directory written by another plan)."""
    text = json.dumps([asdict(s) for s in specs], sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def validate(c: Campaign, specs: list[FlightSpec]) -> None:
    """Build the configuration of every distinct point before anything flies.

    Raises
    ------
    ParamError
        ``CAMPAIGN: point P (key=value, ...): problem`` for the first point whose
        values the configuration refuses (out of range, inconsistent files).
    """
    from sim.runner import plan_config
    from sim.scenario import load_scenario

    sc = load_scenario(c.scenario) if c.scenario is not None else None
    seen = set()
    for s in specs:
        key = (s.point, s.controller, s.estimator)
        if key in seen:
            continue
        seen.add(key)
        settings = {"autopilot.rate_hz": s.rate_hz, "autopilot.estimator": s.estimator}
        if s.gains is not None and s.controller.lower() not in ("dstable", "hinf"):
            settings["autopilot.gains"] = s.gains
        try:
            plan_config(s.overrides, scenario=sc, **settings)
        except ParamError as exc:
            where = ", ".join(f"{k}={override_text(v)}" for k, v in s.values) or "the fixed set"
            raise ParamError(c.source, f"point {s.point} ({where})", str(exc)) from None
