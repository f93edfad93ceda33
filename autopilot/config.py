"""``params/autopilot.yaml``: the autopilot process's settings, validated on load.

The keys, units and ranges are declared in :data:`configuration.schema.AUTOPILOT`.
``rate_hz`` is the one home of the control rate; ``sitl_port`` defaults to
:data:`mavlink_contract.sim_link.SITL_PORT`. The autopilot is not told where the
vehicle spawns (that is ``params/sitl.yaml``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path


@dataclass(frozen=True)
class AutopilotConfig:
    """Validated ``params/autopilot.yaml`` (SI units; gain files as absolute paths)."""

    rate_hz: float
    sitl_port: int
    sysid: int
    compid: int
    law: str
    gains: str
    estimator: str
    dstable_gains: str
    hinf_gains: str
    gps_hold_s: float
    gps_land_s: float
    gcs_loss_s: float
    sitl_silent_s: float
    mission_speed_m_s: float
    acceptance_radius_m: float
    turn_time_s: float
    rtl_altitude_m: float
    landed_height_m: float
    servo_hold_kp: float
    servo_hold_kd: float
    takeoff_altitude_m: float
    takeoff_speed_m_s: float
    load_clearance_m: float
    swing_settle_deg: float
    swing_settle_s: float
    swing_settle_timeout_s: float
    land_speed_m_s: float
    land_crawl_speed_m_s: float
    land_detect_s: float
    land_max_speed_m_s: float
    land_thrust_frac: float
    disarm_land_s: float
    disarm_preflight_s: float
    prearm_max_sigma_m: float
    prearm_max_tilt_deg: float

    def with_overrides(self, overrides) -> "AutopilotConfig":
        """A copy with some keys replaced, validated like the file."""
        from configuration.loader import revalidate

        data = revalidate("autopilot", asdict(self), overrides, "params/autopilot.yaml")
        return self if data is None else AutopilotConfig(**data)


def load_autopilot_config(path: str | Path | None = None, overrides=None) -> AutopilotConfig:
    """Load and validate ``params/autopilot.yaml`` (or ``path``), then apply overrides (bare keys of this file).

    Raises
    ------
    ParamError
        Naming the file, the key and the problem.
    """
    from configuration.loader import load_file

    return AutopilotConfig(**load_file("autopilot", path, overrides).values)
