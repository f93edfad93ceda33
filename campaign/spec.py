"""Campaign files (``params/campaigns/*.yaml``): what to fly, what to vary, how to sample it.

A campaign names one scenario (or mission file), the law(s) and estimator(s)
crossed with every design point, fixed ``--set`` items, the factors to vary and
the design that samples them (a full grid, a Latin hypercube or independent
random draws) with the seeds flown at every point. The schema is the table
:data:`TOP_KEYS`; every problem is a :class:`~dynamics.config.ParamError`
naming the file, the key and the problem (docs/campaigns.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from dynamics.config import ParamError, as_float, load_yaml_mapping, params_path

CAMPAIGN_DIR = params_path("campaigns")
DESIGNS = ("grid", "lhs", "random")
ESTIMATORS = ("truth", "lkfui", "kf")
DISTRIBUTIONS = ("uniform", "loguniform", "normal")
# Factors that are not --set keys: the scenario's disturbance profile scaled on all axes or one.
DISTURBANCE_FACTORS = ("disturbance.scale", "disturbance.x", "disturbance.y", "disturbance.z")

# key -> what it holds (the schema; also the message of an unknown key)
TOP_KEYS = {
    "name": "campaign id (default: the file's stem)",
    "description": "free text",
    "scenario": "scenario name or file (exactly one of scenario, mission)",
    "mission": "mission file (.plan, .waypoints, mission .yaml)",
    "duration": "simulated seconds of every flight (default: the scenario's; 30 for a mission)",
    "controller": "law or list of laws, crossed with every point",
    "estimator": "truth, lkfui, kf or a list of them, crossed with every point",
    "gains": "cascade gain set or linear-law gain file (sim --gains)",
    "rate_hz": "control rate (sim --rate)",
    "set": "--set items applied to every flight (mapping or list of key=value)",
    "design": "grid, lhs or random",
    "points": "number of design points (lhs, random)",
    "design_seed": "seed of the lhs/random draws",
    "seeds": "seeds flown at every point: N (0..N-1), a list, or {start, count}",
    "factors": "mapping factor -> list, {range: [lo, hi], steps: N} or {uniform|loguniform|normal: [a, b]}",
}


@dataclass(frozen=True)
class Factor:
    """One varied key: discrete ``values``, or a continuous ``dist`` with its two parameters.

    A ``range`` with ``steps`` is discrete (``steps`` evenly spaced values, ends included);
    a ``range`` without steps is ``uniform`` on it.
    """

    name: str
    values: tuple | None = None
    dist: str | None = None
    a: float = 0.0
    b: float = 0.0

    @property
    def discrete(self) -> bool:
        return self.values is not None

    def from_unit(self, u: float):
        """The factor's value at quantile ``u`` in (0, 1) (inverse CDF; a discrete factor's strata are equal)."""
        if self.discrete:
            return self.values[min(int(u * len(self.values)), len(self.values) - 1)]
        if self.dist == "uniform":
            v = self.a + u * (self.b - self.a)
        elif self.dist == "loguniform":
            v = math.exp(math.log(self.a) + u * (math.log(self.b) - math.log(self.a)))
        else:
            from scipy.stats import norm

            v = self.a + self.b * float(norm.ppf(u))
        return clean(v)


@dataclass(frozen=True)
class Campaign:
    """A loaded, validated campaign file (its points are :func:`campaign.design.flights`)."""

    name: str
    source: str
    description: str = ""
    scenario: str | None = None
    mission: str | None = None
    duration: float | None = None
    controllers: tuple[str, ...] = ("nlls",)
    estimators: tuple[str | None, ...] = (None,)
    gains: str | None = None
    rate_hz: float | None = None
    fixed: tuple[str, ...] = ()
    design: str = "grid"
    points: int | None = None
    design_seed: int = 0
    seeds: tuple[int, ...] = (0,)
    factors: tuple[Factor, ...] = field(default_factory=tuple)

    @property
    def target(self) -> str:
        """The scenario or mission flown (as the campaign file names it)."""
        return self.scenario if self.scenario is not None else self.mission

    @property
    def factor_names(self) -> list[str]:
        return [f.name for f in self.factors]


def clean(v):
    """A plain Python value, floats kept to 10 significant digits (what the flight, table and command share)."""
    if isinstance(v, bool) or v is None or isinstance(v, str):
        return v
    if isinstance(v, int) or (hasattr(v, "dtype") and v.dtype.kind in "iu"):
        return int(v)
    return float(f"{float(v):.10g}")


def campaign_names() -> list[str]:
    return sorted(p.stem for p in CAMPAIGN_DIR.glob("*.yaml"))


def find_campaign(name_or_path: str | Path) -> Path:
    """A campaign file as given, or ``params/campaigns/NAME.yaml``."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    shipped = CAMPAIGN_DIR / f"{p.stem}.yaml"
    if not p.suffix and shipped.is_file():
        return shipped
    raise ParamError(p, None, f"no such campaign file (shipped: {', '.join(campaign_names())})")


def _str_list(src: str, key: str, raw: Any, allowed: tuple[str, ...] | None = None) -> tuple[str, ...]:
    items = raw if isinstance(raw, list) else [raw]
    if not items:
        raise ParamError(src, key, "empty list")
    out = []
    for i, it in enumerate(items):
        if not isinstance(it, str) or not it.strip():
            raise ParamError(src, f"{key}[{i}]" if isinstance(raw, list) else key, f"expected a name, got {it!r}")
        if allowed is not None and it.lower() not in allowed:
            raise ParamError(src, key, f"{it!r} is not one of {', '.join(allowed)}")
        out.append(it.lower() if allowed is not None else it)
    if len(set(out)) != len(out):
        raise ParamError(src, key, "repeated entry")
    return tuple(out)


def _count(src: str, key: str, raw: Any, minimum: int = 1) -> int:
    if isinstance(raw, bool) or not isinstance(raw, int) or raw < minimum:
        raise ParamError(src, key, f"expected an integer >= {minimum}, got {raw!r}")
    return int(raw)


def _seeds(src: str, raw: Any) -> tuple[int, ...]:
    if isinstance(raw, Mapping):
        if set(raw) != {"start", "count"}:
            raise ParamError(src, "seeds", "expected {start, count}")
        start = _count(src, "seeds.start", raw["start"], 0)
        return tuple(range(start, start + _count(src, "seeds.count", raw["count"])))
    if isinstance(raw, list):
        seeds = tuple(_count(src, f"seeds[{i}]", s, 0) for i, s in enumerate(raw))
        if not seeds or len(set(seeds)) != len(seeds):
            raise ParamError(src, "seeds", "expected distinct seeds")
        return seeds
    return tuple(range(_count(src, "seeds", raw)))


def _fixed_sets(src: str, raw: Any) -> tuple[str, ...]:
    from configuration import split_set

    if raw is None:
        return ()
    if isinstance(raw, Mapping):
        items = [f"{k}={override_text(v)}" for k, v in raw.items()]
    elif isinstance(raw, list) and all(isinstance(s, str) and "=" in s for s in raw):
        items = list(raw)
    else:
        raise ParamError(src, "set", "expected a mapping key: value or a list of key=value")
    try:
        split_set(items, command="sim")
    except ParamError as exc:
        raise ParamError(src, "set", exc.problem if exc.key is None else f"{exc.key}: {exc.problem}") from None
    return tuple(items)


def override_text(v) -> str:
    """A value as a ``--set`` item writes it (YAML flow: 0.25, true, [0, 1], thesis)."""
    import json

    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return json.dumps(list(v))
    return repr(v) if isinstance(v, float) else str(v)


def _factor(src: str, name: str, raw: Any) -> Factor:
    from configuration import split_set

    key = f"factors.{name}"
    if name not in DISTURBANCE_FACTORS:
        if name.startswith("disturbance."):
            raise ParamError(src, key, f"unknown disturbance factor (known: {', '.join(DISTURBANCE_FACTORS)})")
        try:
            split_set([f"{name}=0"], command="sim")          # the key exists and sim reads its file
        except ParamError as exc:
            raise ParamError(src, key, exc.problem) from None
    if isinstance(raw, list):
        if not raw:
            raise ParamError(src, key, "empty list of values")
        values = tuple(clean(v) for v in raw)
        if len(set(map(repr, values))) != len(values):
            raise ParamError(src, key, "repeated value")
        return Factor(name, values=values)
    if not isinstance(raw, Mapping):
        raise ParamError(src, key, "expected a list, {range: [lo, hi], steps: N} or "
                                   "{uniform|loguniform|normal: [a, b]}")
    kinds = [k for k in ("range", *DISTRIBUTIONS) if k in raw]
    extra = set(raw) - {"range", "steps", *DISTRIBUTIONS}
    if len(kinds) != 1 or extra or ("steps" in raw and kinds != ["range"]):
        raise ParamError(src, key, "give exactly one of range (with optional steps), uniform, loguniform, normal")
    kind = kinds[0]
    pair = raw[kind]
    if not isinstance(pair, list) or len(pair) != 2:
        raise ParamError(src, f"{key}.{kind}", "expected two numbers [a, b]")
    a, b = (as_float(src, f"{key}.{kind}", v) for v in pair)
    if kind == "normal":
        if b <= 0:
            raise ParamError(src, f"{key}.normal", f"sigma must be positive, got {b}")
        return Factor(name, dist="normal", a=a, b=b)
    if b <= a:
        raise ParamError(src, f"{key}.{kind}", f"expected lo < hi, got [{a}, {b}]")
    if kind == "loguniform" and a <= 0:
        raise ParamError(src, f"{key}.loguniform", "bounds must be positive")
    if kind == "range" and "steps" in raw:
        n = _count(src, f"{key}.steps", raw["steps"], 2)
        return Factor(name, values=tuple(clean(a + (b - a) * i / (n - 1)) for i in range(n)))
    return Factor(name, dist="uniform" if kind == "range" else kind, a=a, b=b)


def load_campaign(path: str | Path) -> Campaign:
    """Load and validate a campaign file (its keys; every point is checked by :func:`campaign.design.validate`).

    Raises
    ------
    ParamError
        ``FILE: KEY: problem`` for an unknown or missing key, a bad value, an unknown
        ``--set`` or factor key, a grid over a continuous factor.
    """
    path = find_campaign(path)
    src = str(path)
    raw = load_yaml_mapping(path)
    for k in raw:
        if k not in TOP_KEYS:
            raise ParamError(src, k, f"unknown key (allowed: {', '.join(TOP_KEYS)})")
    if ("scenario" in raw) == ("mission" in raw):
        raise ParamError(src, "scenario", "give exactly one of scenario, mission")
    scenario = mission = None
    if "scenario" in raw:
        from sim.scenario import load_scenario

        scenario = str(raw["scenario"])
        try:
            load_scenario(scenario)
        except ParamError as exc:
            raise ParamError(src, "scenario", str(exc)) from None
    else:
        from configuration import data_path
        from sim.runner import is_mission_file

        mission = str(raw["mission"])
        if not is_mission_file(str(data_path(mission))):
            raise ParamError(src, "mission", f"{mission!r} is not a mission file (.plan, .waypoints, mission .yaml)")
    duration = as_float(src, "duration", raw["duration"], positive=True) if "duration" in raw else None
    controllers = _str_list(src, "controller", raw.get("controller", "nlls"))
    from autopilot.control.law import is_builtin, load_law_class

    for c in controllers:
        if not is_builtin(c):
            try:
                load_law_class(c)
            except ParamError as exc:
                raise ParamError(src, "controller", str(exc)) from None
    estimators = _str_list(src, "estimator", raw["estimator"], ESTIMATORS) if "estimator" in raw else (None,)
    design = raw.get("design", "grid")
    if design not in DESIGNS:
        raise ParamError(src, "design", f"must be one of {', '.join(DESIGNS)}, got {design!r}")
    factors_raw = raw.get("factors") or {}
    if not isinstance(factors_raw, Mapping):
        raise ParamError(src, "factors", "expected a mapping factor -> values or distribution")
    factors = tuple(_factor(src, str(k), v) for k, v in factors_raw.items())
    if design == "grid":
        if "points" in raw:
            raise ParamError(src, "points", "a grid's points are the product of its factors' values; drop points")
        for f in factors:
            if not f.discrete:
                raise ParamError(src, f"factors.{f.name}", f"a grid needs values ({f.dist} given): "
                                                           "a list or a range with steps")
        points = None
    else:
        if "points" not in raw:
            raise ParamError(src, "points", f"missing key (number of {design} draws)")
        if not factors:
            raise ParamError(src, "factors", f"an {design} design needs at least one factor")
        points = _count(src, "points", raw["points"])
    if mission is not None and any(f.name in DISTURBANCE_FACTORS for f in factors):
        raise ParamError(src, "factors", "a mission has no disturbance profile to scale")
    gains = raw.get("gains")
    if gains is not None and not isinstance(gains, str):
        raise ParamError(src, "gains", f"expected a gain set name or file, got {gains!r}")
    rate = as_float(src, "rate_hz", raw["rate_hz"], positive=True) if "rate_hz" in raw else None
    if mission is not None and (gains is not None or rate is not None):
        raise ParamError(src, "gains" if gains is not None else "rate_hz",
                         "a mission takes its gains and rate from --set (autopilot.gains, autopilot.rate_hz)")
    name = str(raw.get("name", path.stem))
    if not name or any(c in name for c in "/\\ \t,"):
        raise ParamError(src, "name", f"expected an id without spaces, slashes or commas, got {name!r}")
    return Campaign(name=name, source=src, description=str(raw.get("description", "")).strip(),
                    scenario=scenario, mission=mission, duration=duration, controllers=controllers,
                    estimators=estimators, gains=gains, rate_hz=rate, fixed=_fixed_sets(src, raw.get("set")),
                    design=design, points=points,
                    design_seed=_count(src, "design_seed", raw.get("design_seed", 0), 0),
                    seeds=_seeds(src, raw.get("seeds", 1)), factors=factors)
