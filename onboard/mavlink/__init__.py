"""The onboard MAVLink 2 endpoint (see ``docs/interfaces.md``, "MAVLink surface").

:class:`MavlinkEndpoint` serves HEARTBEAT and telemetry streams, the parameter, command and
mission protocols and optional signing to MAVProxy, QGroundControl and ``spherepilot-gcs``;
it talks to the vehicle only through :mod:`onboard.mavlink.vehicle_api`.
"""

from onboard.mavlink.endpoint import DEFAULT_URL, MavlinkEndpoint
from onboard.mavlink.mission_codec import MissionItemError
from onboard.mavlink.mission_codec import decode as items_to_mission
from onboard.mavlink.mission_codec import encode as mission_to_items
from onboard.mavlink.signing import SigningConfig
from onboard.mavlink.vehicle_api import CommandOutcome, SensorHealth, Telemetry, VehicleCommands

__all__ = [
    "DEFAULT_URL",
    "CommandOutcome",
    "MavlinkEndpoint",
    "MissionItemError",
    "SensorHealth",
    "SigningConfig",
    "Telemetry",
    "VehicleCommands",
    "items_to_mission",
    "mission_to_items",
]
