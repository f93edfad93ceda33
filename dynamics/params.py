"""Vehicle parameters (Table 2.1, eq. 2.68) loaded from ``params/vehicle.yaml``.

The keys, units and ranges are declared in :data:`configuration.schema.VEHICLE`.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from .config import ParamError


def _readonly(values) -> np.ndarray:
    a = np.array(values, dtype=float)
    a.setflags(write=False)
    return a


# The thesis's model (Table 2.1, eq. 2.68, section 2.6): what controllers are designed on.
MODEL_KEYS = ("m1", "m2", "m3", "m4", "d1", "d2", "d3", "I1", "I2", "I3", "I4", "l", "g", "k_tau", "b", "beta", "mu",
              "thrust_min", "thrust_max", "servo_torque_max")


@dataclass(frozen=True)
class VehicleParams:
    """Physical parameters of the tilt-rotor with suspended load (SI units).

    Bodies: 1 main body, 2 right rotor group, 3 left rotor group, 4 load.
    ``d_i`` are offsets in the body frame B (FLU) from the origin of B,
    ``I_i`` principal inertias in each body's own frame C_i (Table 2.1).
    ``mu`` is the diagonal of the friction matrix of (2.68), applied as the
    generalized force ``-mu * qdot`` (see model notes: friction opposes motion).
    The keys after ``servo_torque_max`` are the plant's beyond the thesis's model
    (tether, ground contact, actuator dynamics); :data:`MODEL_KEYS` are the
    thesis's, the ones controllers are designed on and :meth:`fingerprint` covers.
    """

    m1: float
    m2: float
    m3: float
    m4: float
    d1: tuple[float, float, float]
    d2: tuple[float, float, float]
    d3: tuple[float, float, float]
    I1: tuple[float, float, float]
    I2: tuple[float, float, float]
    I3: tuple[float, float, float]
    I4: tuple[float, float, float]
    l: float
    g: float
    k_tau: float
    b: float
    beta: float
    mu: tuple[float, ...]
    thrust_min: float
    thrust_max: float
    servo_torque_max: float
    tether: str = "rod"
    restitution: float = 0.0
    load_drag: float = 0.0
    gear_points: tuple[tuple[float, float, float], ...] = ((0.15, 0.2, -0.15), (0.15, -0.2, -0.15),
                                                           (-0.15, 0.2, -0.15), (-0.15, -0.2, -0.15))
    ground_stiffness: float = 2000.0
    ground_damping: float = 10.0
    anchor_stiffness: float = 1000.0
    anchor_damping: float = 5.0
    load_ground_stiffness: float = 500.0
    load_ground_damping: float = 2.0
    load_anchor_stiffness: float = 250.0
    load_anchor_damping: float = 1.0
    friction_static: float = 0.8
    friction_kinetic: float = 0.6
    rotor_time_constant: float = 0.0
    thrust_slew_rate: float = 0.0
    servo_speed_max: float = 0.0
    source: str = dataclasses.field(default="<code>", compare=False)

    @property
    def mass(self) -> float:
        """Total mass m = sum m_i (2.44)."""
        return self.m1 + self.m2 + self.m3 + self.m4

    @property
    def d_y(self) -> float:
        """Rotor lateral arm d_y = |d_y2| = d_y3 (2.58)."""
        return abs(self.d2[1])

    @property
    def d_z(self) -> float:
        """Rotor vertical arm d_z = d_z2 = d_z3 (2.58)."""
        return self.d2[2]

    @functools.cached_property
    def u_min(self) -> np.ndarray:
        """Lower actuator limits [f_R, f_L, tau_aR, tau_aL] (read-only, computed once)."""
        return _readonly([self.thrust_min, self.thrust_min, -self.servo_torque_max, -self.servo_torque_max])

    @functools.cached_property
    def u_max(self) -> np.ndarray:
        """Upper actuator limits [f_R, f_L, tau_aR, tau_aL] (read-only, computed once)."""
        return _readonly([self.thrust_max, self.thrust_max, self.servo_torque_max, self.servo_torque_max])

    def saturate(self, u: np.ndarray) -> np.ndarray:
        """Clip an input vector to the actuator limits of section 2.6."""
        return np.minimum(np.maximum(u, self.u_min), self.u_max)

    def as_dict(self) -> dict[str, Any]:
        """Plain mapping of every parameter (lists for vectors), without ``source``."""
        out = {}
        for f in dataclasses.fields(self):
            if f.name == "source":
                continue
            v = getattr(self, f.name)
            out[f.name] = list(v) if isinstance(v, tuple) else v
        return out

    def fingerprint(self) -> str:
        """Short SHA-256 of the model's values (:data:`MODEL_KEYS`), to tie designed gains to a vehicle."""
        values = self.as_dict()
        blob = json.dumps({k: np.round(np.asarray(values[k], float), 12).tolist() for k in MODEL_KEYS},
                          sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def with_overrides(self, overrides: Iterable[str] | Mapping[str, Any] | None,
                       source: str = "--set") -> "VehicleParams":
        """A copy with some keys replaced, validated like the file (:func:`configuration.loader.revalidate`)."""
        from configuration.loader import revalidate

        data = revalidate("vehicle", self.as_dict(), overrides, self.source, source)
        return self if data is None else VehicleParams(**data, source=f"{self.source} + {source}")

    def perturbed(self, fraction: float, rng: np.random.Generator) -> "VehicleParams":
        """Masses and inertias each scaled by an independent factor in [1-fraction, 1+fraction].

        Used for the thesis's +-30 % robustness runs (section 3.4 and 4.4.2).
        """
        if not 0 <= fraction < 1:
            raise ParamError("uncertainty", "fraction", f"must be in [0, 1), got {fraction}")
        data = self.as_dict()
        for key in ("m1", "m2", "m3", "m4"):
            data[key] = data[key] * float(rng.uniform(1 - fraction, 1 + fraction))
        for key in ("I1", "I2", "I3", "I4"):
            data[key] = [v * float(rng.uniform(1 - fraction, 1 + fraction)) for v in data[key]]
        from configuration.loader import spec, validate

        src = f"{self.source} (perturbed +-{fraction:.0%})"
        return VehicleParams(**validate(spec("vehicle"), data, src), source=src)


def load_vehicle(path: str | Path | None = None,
                 overrides: Iterable[str] | Mapping[str, Any] | None = None) -> VehicleParams:
    """Load and validate ``params/vehicle.yaml`` (or ``path``), then apply overrides.

    Raises
    ------
    ParamError
        Naming the file, the key and the problem (missing key, wrong type or
        shape, non-positive mass or inertia, unknown key).
    """
    from configuration.loader import load_file

    ld = load_file("vehicle", path, overrides)
    return VehicleParams(**ld.values, source=ld.source)
