"""Cascade gain sets (Tables 4.2-4.4) loaded from ``params/controllers.yaml``.

Errors are e = x - x_ref (chapter 4), so stabilising gains are negative.
A gain set holds the inner loops shared by every mode (z, phi, theta, psi, alpha;
levels 1 and 2) and the outer loops of each mode (level 3).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from dynamics.config import ParamError, as_float


@dataclass(frozen=True)
class PID:
    """v = ff + kd de/dt + kp e + ki int(e) dt (4.35)-(4.36)."""

    kp: float = 0.0
    ki: float = 0.0
    kd: float = 0.0


@dataclass(frozen=True)
class InnerGains:
    """Levels 1 and 2: z (PID), phi (PD), theta (PD), psi (PID), alpha_R = alpha_L (PD)."""

    z: PID
    phi: PID
    theta: PID
    psi: PID
    alpha: PID


@dataclass(frozen=True)
class OuterGains:
    """Level 3 of one mode.

    NLPT (4.79)-(4.80): ``x``, ``y`` PID. NLLS (4.83)-(4.84): plus ``load`` PI on the
    load velocity relative to the vehicle, d_dot = d/dt(R_IB d4). PENDULUM
    (4.85)-(4.90): ``x``, ``y`` give the acceleration demand a = ff + kp e + kd de/dt,
    ``d`` is the PID on the load offset d^I - d_ref. NLSD (this project): the NLPT ``x``, ``y``
    PID plus ``swing`` (kp on d - d_ref, kd on d_dot - d_dot_ref, world frame, about the offset
    the reference drives) with the feedback part of the demand bounded by ``accel_limit`` (m/s^2).
    A gain set may leave NLSD out (it then cannot fly it).
    """

    x: PID
    y: PID
    load: PID = field(default_factory=PID)
    d: PID = field(default_factory=PID)
    swing: PID = field(default_factory=PID)
    accel_limit: float = float("inf")
    inner: "InnerGains | None" = None


@dataclass(frozen=True)
class GainSet:
    """One named gain set: the shared inner loops and the outer loops per mode."""

    name: str
    inner: InnerGains
    modes: dict[str, OuterGains]
    max_tilt: float
    thrust_floor: float
    integrator_limit: float
    level3_solution: int
    thrust_filter_tau: float = 0.0
    level2_inertia: str = "locked"

    def inner_for(self, mode: str) -> InnerGains:
        """Inner-loop gains of ``mode``: its own if the mode overrides them, else the shared ones."""
        own = self.outer(mode).inner
        return own if own is not None else self.inner

    def outer(self, mode: str) -> OuterGains:
        try:
            return self.modes[mode]
        except KeyError:
            raise ParamError("controllers", f"gain_sets.{self.name}", f"no gains for mode {mode!r}") from None


MODES = ("nlpt", "nlls", "pendulum", "nlsd")
REQUIRED_MODES = ("nlpt", "nlls", "pendulum")


def _pid(src: str, key: str, value: Any, allowed: tuple[str, ...] = ("kp", "ki", "kd")) -> PID:
    if not isinstance(value, Mapping):
        raise ParamError(src, key, f"expected a mapping of {', '.join(allowed)}")
    for k in value:
        if k not in allowed:
            raise ParamError(src, f"{key}.{k}", f"unknown gain (allowed: {', '.join(allowed)})")
    return PID(**{k: as_float(src, f"{key}.{k}", v) for k, v in value.items()})


def _section(src: str, key: str, value: Any, required: tuple[str, ...], optional: tuple[str, ...] = ()):
    if not isinstance(value, Mapping):
        raise ParamError(src, key, "expected a mapping")
    for k in required:
        if k not in value:
            raise ParamError(src, f"{key}.{k}", "missing key")
    for k in value:
        if k not in required + optional:
            raise ParamError(src, f"{key}.{k}", f"unknown key (allowed: {', '.join(required + optional)})")
    return value


def _inner(src: str, key: str, raw: Any) -> InnerGains:
    sec = _section(src, key, raw, ("z", "phi", "theta", "psi", "alpha"))
    return InnerGains(**{k: _pid(src, f"{key}.{k}", sec[k]) for k in sec})


def _deep_merge(base: Mapping, over: Mapping) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _deep_merge(out[k], v) if isinstance(v, Mapping) and isinstance(out.get(k), Mapping) else v
    return out


def _resolve_base(src: str, name: str, sets: Mapping, seen: tuple = ()) -> Any:
    """A gain set with ``base: OTHER`` is OTHER with this set's entries merged over it."""
    raw = sets[name]
    if not isinstance(raw, Mapping) or "base" not in raw:
        return raw
    base = raw["base"]
    if base not in sets or base in seen + (name,):
        raise ParamError(src, f"gain_sets.{name}.base", f"{base!r} is not another gain set")
    return _deep_merge(_resolve_base(src, base, sets, seen + (name,)), {k: v for k, v in raw.items() if k != "base"})


def _gain_set(src: str, name: str, raw: Any, defaults: Mapping[str, Any]) -> GainSet:
    key = f"gain_sets.{name}"
    sec = _section(src, key, raw, ("inner",) + REQUIRED_MODES, ("nlsd", "max_tilt", "thrust_floor", "integrator_limit",
                                                        "level3_solution", "thrust_filter_tau",
                                                        "level2_inertia"))
    inner = _inner(src, f"{key}.inner", sec["inner"])
    modes = {}
    for mode in (m for m in MODES if m in sec):
        m = _section(src, f"{key}.{mode}", sec[mode], ("x", "y"), ("load", "d", "swing", "accel_limit", "inner"))
        outer = {k: _pid(src, f"{key}.{mode}.{k}", v, ("kp", "kd") if k == "swing" else ("kp", "ki", "kd"))
                 for k, v in m.items() if k not in ("inner", "accel_limit")}
        if "accel_limit" in m:
            outer["accel_limit"] = as_float(src, f"{key}.{mode}.accel_limit", m["accel_limit"], positive=True)
        if "inner" in m:
            outer["inner"] = _inner(src, f"{key}.{mode}.inner", m["inner"])
        modes[mode] = OuterGains(**outer)
    opts = {**defaults, **{k: sec[k] for k in ("max_tilt", "thrust_floor", "integrator_limit",
                                               "level3_solution", "thrust_filter_tau", "level2_inertia")
                           if k in sec}}
    solution = opts["level3_solution"]
    if solution not in (1, 2):
        raise ParamError(src, f"{key}.level3_solution", f"must be 1 or 2, got {solution!r}")
    if opts["level2_inertia"] not in ("locked", "free_load"):
        raise ParamError(src, f"{key}.level2_inertia", f"must be locked or free_load, got {opts['level2_inertia']!r}")
    max_tilt = as_float(src, f"{key}.max_tilt", opts["max_tilt"], positive=True)
    if max_tilt > 1.5707963267948966:
        raise ParamError(src, f"{key}.max_tilt", "must not exceed pi/2")
    return GainSet(name=name, inner=inner, modes=modes, max_tilt=max_tilt,
                   thrust_floor=as_float(src, f"{key}.thrust_floor", opts["thrust_floor"], positive=True),
                   integrator_limit=as_float(src, f"{key}.integrator_limit", opts["integrator_limit"],
                                             positive=True),
                   level3_solution=int(solution),
                   thrust_filter_tau=as_float(src, f"{key}.thrust_filter_tau", opts["thrust_filter_tau"],
                                              nonnegative=True),
                   level2_inertia=opts["level2_inertia"])


@dataclass(frozen=True)
class ControllerParams:
    """Everything in ``params/controllers.yaml`` (the named gain sets) and the control rate.

    ``rate_hz`` is not a key of this file: it is ``autopilot.rate_hz``
    (``params/autopilot.yaml``), the one home of the control rate.
    """

    rate_hz: float
    default_gain_set: str
    gain_sets: dict[str, GainSet]
    source: str

    def gains(self, name: str | None = None) -> GainSet:
        name = name or self.default_gain_set
        if name not in self.gain_sets:
            raise ParamError(self.source, "gain_sets", f"unknown gain set {name!r} "
                                                       f"(known: {', '.join(self.gain_sets)})")
        return self.gain_sets[name]


def build_controllers(loaded, rate_hz: float) -> ControllerParams:
    """The gain sets of a file read by :func:`configuration.loader.load_file` (namespace ``controllers``)."""
    raw, src = loaded.values, loaded.source
    defaults = _section(src, "defaults", raw["defaults"],
                        ("max_tilt", "thrust_floor", "integrator_limit", "level3_solution",
                         "thrust_filter_tau", "level2_inertia"))
    sets_raw = raw["gain_sets"]
    if not isinstance(sets_raw, Mapping) or not sets_raw:
        raise ParamError(src, "gain_sets", "expected a non-empty mapping of named gain sets")
    sets_raw = {name: _resolve_base(src, name, sets_raw) for name in sets_raw}
    sets = {name: _gain_set(src, name, g, defaults) for name, g in sets_raw.items()}
    if raw["default_gain_set"] not in sets:
        raise ParamError(src, "default_gain_set", f"{raw['default_gain_set']!r} is not a gain set")
    return ControllerParams(rate_hz=float(rate_hz), default_gain_set=raw["default_gain_set"], gain_sets=sets,
                            source=src)


def load_controllers(path: str | Path | None = None, overrides: Mapping[str, Any] | list[str] | None = None,
                     *, rate_hz: float | None = None) -> ControllerParams:
    """Load and validate the controller parameter file.

    ``overrides`` take dotted keys, e.g. ``["gain_sets.default.nlls.x.kp=-3.0"]``.
    ``rate_hz`` defaults to ``autopilot.rate_hz`` of ``params/autopilot.yaml``.
    """
    from configuration.loader import load_file

    if rate_hz is None:
        from autopilot.config import load_autopilot_config

        rate_hz = load_autopilot_config().rate_hz
    return build_controllers(load_file("controllers", path, overrides), rate_hz)
