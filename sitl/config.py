"""``params/sitl.yaml``: the SITL process's link, pacing, spawn, plant draw and sensor-noise settings.

The keys, units and ranges are declared in :data:`configuration.schema.SITL`;
``port`` defaults to :data:`mavlink_contract.sim_link.SITL_PORT`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping


@dataclass(frozen=True)
class SitlConfig:
    """Validated ``params/sitl.yaml`` (SI units).

    ``uncertainty`` and ``seed`` are the run's plant draw (true masses and
    inertias within +-uncertainty of nominal, sections 3.4 and 4.4.2) and the
    seed of that draw and of every sensor noise stream.
    """

    port: int
    rate_hz: float
    substep: float
    spawn: str
    spawn_altitude_m: float
    spawn_load_offset_m: tuple[float, float]
    crash_touchdown_speed_m_s: float
    crash_tilt_deg: float
    uncertainty: float
    seed: int
    silent_hold_s: float
    peer_timeout_s: float
    send_truth: bool
    attitude_sigma_rad: float
    gyro_sigma_rad_s: float
    servo_sigma_rad: float
    servo_rate_sigma_rad_s: float
    load_sigma_rad: float
    load_rate_sigma_rad_s: float
    lockstep_speedup: float = 0.0

    def with_overrides(self, overrides: Iterable[str] | Mapping[str, Any] | None) -> "SitlConfig":
        """A copy with some keys replaced, validated like the file."""
        from configuration.loader import revalidate

        data = revalidate("sitl", asdict(self), overrides, "params/sitl.yaml")
        return self if data is None else SitlConfig(**data)


def load_sitl_config(path: str | Path | None = None, overrides=None) -> SitlConfig:
    """Load and validate ``params/sitl.yaml`` (or ``path``), then apply overrides (bare keys of this file).

    Raises
    ------
    ParamError
        Naming the file, the key and the problem.
    """
    from configuration.loader import load_file

    return SitlConfig(**load_file("sitl", path, overrides).values)
