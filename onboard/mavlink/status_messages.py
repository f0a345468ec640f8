"""The messages ground stations ask for while connecting: EXTENDED_SYS_STATE, HOME_POSITION,
MISSION_CURRENT, PROTOCOL_VERSION and MAVLink's standard modes (AVAILABLE_MODES, CURRENT_MODE).

Standard modes: pymavlink's ``common`` module (which the vehicle speaks) predates them; its
``development`` module defines AVAILABLE_MODES and CURRENT_MODE with the wire format (CRC extra
134 and 193) that PX4, ArduPilot and QGroundControl use. Only these two message classes are
taken from it; the vehicle's parser and every other message stay ``common``. PROTOCOL_VERSION is
in no pymavlink module (MAVLink marks it work in progress): :class:`ProtocolVersionMessage`
packs it (CRC extra 217, as MAVLink's C headers define it).

Frames: home is the course origin (local x = 0); the robot's forward axis is local x.
"""

from __future__ import annotations

import math
import struct

from pymavlink.dialects.v20 import common as mavlink2
from pymavlink.dialects.v20 import development

from onboard.mavlink.link import Message
from onboard.mavlink.vehicle_api import Telemetry
from onboard.modes import MODE_NUMBERS

MSG_EXTENDED_SYS_STATE = mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
MSG_HOME_POSITION = mavlink2.MAVLINK_MSG_ID_HOME_POSITION
MSG_MISSION_CURRENT = mavlink2.MAVLINK_MSG_ID_MISSION_CURRENT
MSG_AVAILABLE_MODES = development.MAVLINK_MSG_ID_AVAILABLE_MODES
MSG_CURRENT_MODE = development.MAVLINK_MSG_ID_CURRENT_MODE
MSG_PROTOCOL_VERSION = 300
MAVLINK_VERSION = 200
"""PROTOCOL_VERSION version, min and max: the vehicle sends MAVLink 2 only."""

AUTO_MODE = next(number for number, name in MODE_NUMBERS.items() if name == "AUTO")
STANDARD_MODES = {AUTO_MODE: development.MAV_STANDARD_MODE_MISSION}
"""Our modes that are MAVLink standard modes; HOLD and GUIDED have no standard equivalent
(POSITION_HOLD is a manual stick mode) and go out as NON_STANDARD with their names."""


class ProtocolVersionMessage(mavlink2.MAVLink_message):  # type: ignore[misc]
    """PROTOCOL_VERSION (300): version, min_version, max_version, two 8-byte hashes."""

    id = MSG_PROTOCOL_VERSION
    msgname = "PROTOCOL_VERSION"
    fieldnames = ["version", "min_version", "max_version", "spec_version_hash",
                  "library_version_hash"]
    ordered_fieldnames = fieldnames
    crc_extra = 217
    unpacker = struct.Struct("<HHH8s8s")

    def __init__(self, version: int, min_version: int, max_version: int) -> None:
        mavlink2.MAVLink_message.__init__(self, self.id, self.msgname)
        self._fieldnames = self.fieldnames
        self.version, self.min_version, self.max_version = version, min_version, max_version
        self.spec_version_hash = self.library_version_hash = bytes(8)  # unknown: zeros

    def pack(self, mav: object, force_mavlink1: bool = False) -> bytes:
        payload = self.unpacker.pack(self.version, self.min_version, self.max_version,
                                     self.spec_version_hash, self.library_version_hash)
        return bytes(self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1))


def protocol_version() -> Message:
    return ProtocolVersionMessage(MAVLINK_VERSION, MAVLINK_VERSION, MAVLINK_VERSION)


def extended_sys_state(_t: Telemetry) -> Message:
    """A spherical robot never leaves the ground: ON_GROUND, no VTOL state."""
    return mavlink2.MAVLink_extended_sys_state_message(
        mavlink2.MAV_VTOL_STATE_UNDEFINED, mavlink2.MAV_LANDED_STATE_ON_GROUND)


def home_position(t: Telemetry) -> Message | None:
    """The course origin (local 0, 0, 0) with the course heading as q; None if unknown."""
    if not (math.isfinite(t.home_lat_deg) and math.isfinite(t.home_lon_deg)):
        return None
    half_yaw = math.radians(t.home_heading_deg) / 2.0
    alt = t.home_alt_m if math.isfinite(t.home_alt_m) else 0.0
    return mavlink2.MAVLink_home_position_message(
        int(round(t.home_lat_deg * 1e7)), int(round(t.home_lon_deg * 1e7)),
        int(round(alt * 1000.0)), 0.0, 0.0, 0.0,
        [math.cos(half_yaw), 0.0, 0.0, math.sin(half_yaw)], 0.0, 0.0, 0.0,
        int(max(0.0, t.time_s) * 1e6),
    )


def mission_current(t: Telemetry) -> Message:
    """The mission item in progress: segment k is items 2k (speed) and 2k+1 (its NAV item);
    after the last segment the last item stays current, with state COMPLETE."""
    total = max(0, int(t.mission_items))
    started = t.mission_run > 0
    done = started and 2 * t.mission_segment >= total
    seq = min(2 * t.mission_segment + 1, total - 1) if started and total else 0
    in_auto = t.custom_mode == AUTO_MODE
    if total == 0:
        state = mavlink2.MISSION_STATE_NO_MISSION
    elif done:
        state = mavlink2.MISSION_STATE_COMPLETE
    elif in_auto:
        state = mavlink2.MISSION_STATE_ACTIVE
    else:
        state = mavlink2.MISSION_STATE_PAUSED if started else mavlink2.MISSION_STATE_NOT_STARTED
    return mavlink2.MAVLink_mission_current_message(max(seq, 0), total, state,
                                                    1 if in_auto else 2)


def current_mode(t: Telemetry) -> Message:
    custom = int(t.custom_mode) & 0xFFFFFFFF
    standard = STANDARD_MODES.get(custom, development.MAV_STANDARD_MODE_NON_STANDARD)
    return development.MAVLink_current_mode_message(standard, custom, custom)


def available_modes(index: float) -> list[Message]:
    """AVAILABLE_MODES for mode ``index`` (1-based, as QGroundControl asks) or all (0);
    [] for an index we do not have."""
    modes = sorted(MODE_NUMBERS.items())
    wanted = range(1, len(modes) + 1) if index == 0 else [int(index)]
    out = []
    for i in wanted:
        if not 1 <= i <= len(modes):
            return []
        custom, name = modes[i - 1]
        standard = STANDARD_MODES.get(custom, development.MAV_STANDARD_MODE_NON_STANDARD)
        out.append(development.MAVLink_available_modes_message(
            len(modes), i, standard, custom, 0, name.encode("ascii")))
    return out
