"""Ground-station services run by the autopilot inside its control loop.

* :class:`~autopilot.gcs.link.GcsLink`: non-blocking MAVLink 2 UDP endpoints;
* :class:`~autopilot.gcs.services.GcsServices`: heartbeat, commands, modes,
  telemetry streams, parameters and missions, stepped with ``update(now)``;
* :class:`~autopilot.gcs.vehicle.Vehicle` / :class:`~autopilot.gcs.vehicle.Telemetry`:
  what the autopilot provides;
* :class:`~autopilot.gcs.params.ParamRegistry`: the tunable parameters.
"""

from .link import GcsLink, LinkStats
from .mission_service import MissionService
from .params import Param, ParamRegistry, ParamService
from .services import DEFAULT_RATES_HZ, GcsServices, statustext_msgs
from .vehicle import Telemetry, Vehicle

__all__ = ["GcsLink", "LinkStats", "MissionService", "Param", "ParamRegistry", "ParamService",
           "DEFAULT_RATES_HZ", "GcsServices", "statustext_msgs", "Telemetry", "Vehicle"]
