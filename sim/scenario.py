"""Scenario files (``params/scenarios/*.yaml``): initial state, reference, disturbances.

A scenario names its duration, default controller, vehicle overrides (the tether
is the thesis's rod unless it says ``vehicle: {tether: cable}``), its spawn
(``air``, in hover, unless ``spawn: ground``), which load
equilibrium it flies around (``hanging`` or ``upright``), absolute initial values
of any coordinates (the rest from that equilibrium), the reference, and the
disturbance profile: steps of force on x, y, z applied at the origin of B (the
geometric centre), i.e. the generalized force d = [F_x, F_y, F_z, 0, ..., 0].
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from configuration.loader import read_yaml
from dynamics.config import ParamError, as_float, as_vector, params_path
from dynamics.kinematics import COORDINATE_NAMES

SCENARIO_DIR = params_path("scenarios")
_AXES = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class DisturbanceStep:
    """A force of ``force`` newtons on world axis ``axis`` for start <= t < end."""

    axis: str
    start: float
    end: float
    force: float


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    duration: float
    controller: str
    vehicle: dict[str, Any]
    load: str
    initial: dict[str, float]
    reference: dict[str, Any]
    disturbances: tuple[DisturbanceStep, ...] = ()
    swing_after: float = 5.0
    estimator: str = "truth"
    gains: str | None = None
    force_noise: bool = True
    spawn: str = "air"
    source: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    def disturbance(self, t: float, scale: Mapping[str, float] | None = None) -> np.ndarray:
        """Generalized disturbance force d(t) (10-vector) of the profile at time ``t``."""
        d = np.zeros(10)
        for s in self.disturbances:
            if s.start <= t < s.end:
                d[_AXES[s.axis]] += s.force * (scale or {}).get(s.axis, 1.0)
        return d


def scenario_names() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load ``params/scenarios/NAME.yaml`` (or a path) and validate it."""
    path = Path(name_or_path)
    if not path.suffix:
        path = SCENARIO_DIR / f"{name_or_path}.yaml"
        if not path.exists():
            raise ParamError(path, None, f"unknown scenario {name_or_path!r} "
                                         f"(known: {', '.join(scenario_names())})")
    raw = read_yaml(path)[0]             # parsed once per file version (a study loads it per run)
    src = str(path)
    allowed = {"name", "description", "duration", "controller", "vehicle", "load", "initial", "reference",
               "disturbances", "swing_after", "extra", "estimator", "gains", "force_noise", "spawn"}
    for k in raw:
        if k not in allowed:
            raise ParamError(src, k, f"unknown key (allowed: {', '.join(sorted(allowed))})")
    for k in ("duration", "reference"):
        if k not in raw:
            raise ParamError(src, k, "missing key")
    vehicle = raw.get("vehicle") or {}
    if not isinstance(vehicle, Mapping):
        raise ParamError(src, "vehicle", "expected a mapping of vehicle parameter: value")
    from configuration.schema import VEHICLE

    for k in vehicle:
        if k not in VEHICLE.by_name:
            raise ParamError(src, f"vehicle.{k}", f"unknown vehicle parameter (known: {', '.join(VEHICLE.by_name)})")
    spawn = raw.get("spawn", "air")
    if spawn not in ("air", "ground"):
        raise ParamError(src, "spawn", f"must be air or ground, got {spawn!r}")
    load = raw.get("load", "hanging")
    if load not in ("hanging", "upright"):
        raise ParamError(src, "load", f"must be hanging or upright, got {load!r}")
    initial = raw.get("initial") or {}
    if not isinstance(initial, Mapping):
        raise ParamError(src, "initial", "expected a mapping of coordinate: value")
    init = {}
    for k, v in initial.items():
        if k not in COORDINATE_NAMES and not (k.endswith("_dot") and k[:-4] in COORDINATE_NAMES):
            raise ParamError(src, f"initial.{k}", f"unknown coordinate (known: {', '.join(COORDINATE_NAMES)})")
        init[k] = as_float(src, f"initial.{k}", v)
    ref = raw["reference"]
    if not isinstance(ref, Mapping) or ref.get("type") not in ("hold", "square", "waypoints", "line", "cycle"):
        raise ParamError(src, "reference.type", "must be one of hold, square, waypoints, line, cycle")
    steps = []
    for i, s in enumerate(raw.get("disturbances") or []):
        key = f"disturbances[{i}]"
        if not isinstance(s, Mapping) or set(s) != {"axis", "start", "end", "force"}:
            raise ParamError(src, key, "expected {axis, start, end, force}")
        if s["axis"] not in _AXES:
            raise ParamError(src, f"{key}.axis", "must be x, y or z")
        start, end = as_float(src, f"{key}.start", s["start"]), as_float(src, f"{key}.end", s["end"])
        if end <= start:
            raise ParamError(src, f"{key}.end", "must be after start")
        steps.append(DisturbanceStep(s["axis"], start, end, as_float(src, f"{key}.force", s["force"])))
    return Scenario(name=str(raw.get("name", path.stem)), description=str(raw.get("description", "")),
                    duration=as_float(src, "duration", raw["duration"], positive=True),
                    controller=str(raw.get("controller", "nlls")), vehicle=dict(vehicle),
                    load=load, initial=init, reference=dict(ref), disturbances=tuple(steps),
                    swing_after=as_float(src, "swing_after", raw.get("swing_after", 5.0), nonnegative=True),
                    estimator=str(raw.get("estimator", "truth")), gains=raw.get("gains"),
                    force_noise=bool(raw.get("force_noise", True)), spawn=spawn,
                    source=src, extra=dict(raw.get("extra") or {}))


def build_reference(scenario: Scenario, origin: np.ndarray):
    """The scenario's reference trajectory, positions relative to ``origin`` (the start point)."""
    from autopilot.control import reference as refmod

    r = scenario.reference
    src = f"{scenario.source}: reference"
    kind = r["type"]
    try:
        if kind == "hold":
            return refmod.from_waypoints([origin], yaw="fixed", psi0=float(r.get("psi", 0.0)))
        if kind == "square":
            return refmod.square_path(side=float(r.get("side", 2.5)), segment_time=float(r.get("segment_time", 5.0)),
                                      altitude=float(origin[2]), origin=(float(origin[0]), float(origin[1])),
                                      yaw=r.get("yaw", "along_path"), turn_time=float(r.get("turn_time", 1.0)),
                                      start_time=float(r.get("start_time", 0.0)))
        if kind == "cycle":
            kw = {k: float(r[k]) for k in ("hold", "climb_rate", "hover", "descent_rate", "land_depth", "ramp_time")
                  if k in r}
            return refmod.vertical_cycle(origin, height=float(r["height"]), psi0=float(r.get("psi", 0.0)), **kw)
        if kind == "line":
            return refmod.line_path(velocity=tuple(as_vector(src, "velocity", r["velocity"], 3)),
                                    duration=float(r.get("motion_time", scenario.duration)),
                                    start=tuple(origin), ramp_time=float(r.get("ramp_time", 2.0)),
                                    start_time=float(r.get("start_time", 0.0)), yaw="fixed",
                                    psi0=float(r.get("psi", 0.0)))
        pts = np.asarray(r["points"], dtype=float) + origin
        kw = {"yaw": r.get("yaw", "fixed"), "psi0": float(r.get("psi", 0.0))}
        if "durations" in r:
            kw["durations"] = r["durations"]
        else:
            kw["speed"] = float(r["speed"])
        return refmod.from_waypoints(pts, mode=r.get("mode", "rest"), start_time=float(r.get("start_time", 0.0)),
                                     **kw)
    except (KeyError, TypeError, ValueError) as exc:
        raise ParamError(scenario.source, "reference", str(exc)) from None
