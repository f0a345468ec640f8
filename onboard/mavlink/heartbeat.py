"""HEARTBEAT out (1 Hz, from the Telemetry snapshot) and GCS heartbeats in (GCS failsafe).

We announce ``MAV_TYPE_GROUND_ROVER`` / ``MAV_AUTOPILOT_GENERIC`` with Rover's mode numbers in
``custom_mode``. pymavlink (so MAVProxy) maps mode names by MAV_TYPE for any non-PX4 autopilot,
so ``mode GUIDED`` and the HOLD/GUIDED/AUTO prompt work; QGroundControl has no firmware plugin
naming GENERIC modes and takes their names from AVAILABLE_MODES (:mod:`status_messages`);
MAVSDK decodes ``custom_mode`` as PX4's for any autopilot but ArduPilot and reads UNKNOWN
(docs/clients.md).
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink2

from onboard.mavlink.link import Inbound, Message
from onboard.mavlink.vehicle_api import Telemetry, VehicleCommands

GUIDED_MODES = frozenset({15, 10})  # GUIDED, AUTO: the vehicle follows its own or given targets


def base_mode(t: Telemetry) -> int:
    """CUSTOM_MODE_ENABLED, + SAFETY_ARMED when armed, + GUIDED_ENABLED in GUIDED/AUTO."""
    mode = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if t.armed:
        mode |= mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
    if t.custom_mode in GUIDED_MODES:
        mode |= mavlink2.MAV_MODE_FLAG_GUIDED_ENABLED
    return mode


def heartbeat(t: Telemetry) -> Message:
    """Our HEARTBEAT for this snapshot."""
    return mavlink2.MAVLink_heartbeat_message(
        mavlink2.MAV_TYPE_GROUND_ROVER,
        mavlink2.MAV_AUTOPILOT_GENERIC,
        base_mode(t),
        int(t.custom_mode) & 0xFFFFFFFF,
        int(t.system_status) & 0xFF,
        3,
    )


class HeartbeatService:
    """Tracks who is on the link; authenticated GCS heartbeats feed the vehicle's failsafe."""

    def __init__(self, vehicle: VehicleCommands, time_fn: Callable[[], float]) -> None:
        self._vehicle = vehicle
        self._time_fn = time_fn
        self._lock = threading.Lock()
        self._peers: dict[tuple[int, int], tuple[int, float]] = {}

    def handlers(self) -> dict[str, Callable[[Inbound], None]]:
        return {"HEARTBEAT": self.on_heartbeat}

    def on_heartbeat(self, inbound: Inbound) -> None:
        now = self._time_fn()
        msg = inbound.msg
        with self._lock:
            self._peers[(inbound.src_system, inbound.src_component)] = (int(msg.type), now)
        if msg.type == mavlink2.MAV_TYPE_GCS and inbound.authenticated:
            self._vehicle.gcs_heartbeat(now)

    def peers(self) -> dict[tuple[int, int], tuple[int, float]]:
        """``{(sysid, compid): (MAV_TYPE, last seen)}`` of everyone who sent a heartbeat."""
        with self._lock:
            return dict(self._peers)
