"""Small MAVLink value types and names shared by the ground station's client modules."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ground.errors import InputError
from ground.mavlink.statustext import StatusText

KEY_BYTES = 32
Message = Any  # a pymavlink MAVLink_message
NOT_VEHICLES = frozenset({
    mavlink2.MAV_TYPE_GCS, mavlink2.MAV_TYPE_GIMBAL, mavlink2.MAV_TYPE_ADSB,
    mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, mavlink2.MAV_TYPE_CAMERA,
})
"""MAV_TYPEs whose heartbeat is not a vehicle's (MAV_AUTOPILOT_INVALID never is one either)."""


def enum_name(enum: str, value: int, prefix: str = "") -> str:
    """The MAVLink enum entry's name without ``prefix`` (``str(value)`` if unknown)."""
    entry = mavlink2.enums.get(enum, {}).get(int(value))
    return entry.name.removeprefix(prefix) if entry else str(value)


def is_vehicle_heartbeat(msg: Message) -> bool:
    """True for an autopilot's HEARTBEAT (not a GCS, gimbal, camera or companion computer)."""
    return (msg.get_type() == "HEARTBEAT" and msg.type not in NOT_VEHICLES
            and msg.autopilot != mavlink2.MAV_AUTOPILOT_INVALID)


def frame_signed(msg: Message) -> bool:
    """Whether ``msg`` arrived in a signed MAVLink 2 frame (checked or not)."""
    buf = msg.get_msgbuf()
    return bool(buf) and len(buf) > 2 and buf[0] == 0xFD and bool(buf[2] & 0x01)


def read_signing_key(path: str | Path) -> bytes:
    """The 32-byte MAVLink 2 signing key in ``path`` (InputError if unreadable or not 32 B)."""
    try:
        key = Path(path).read_bytes()
    except OSError as exc:
        raise InputError(f"signing key {path} cannot be read: {exc.strerror}") from exc
    if len(key) != KEY_BYTES:
        raise InputError(f"signing key {path} must hold exactly {KEY_BYTES} bytes, "
                         f"not {len(key)}")
    return key


@dataclass(frozen=True, slots=True)
class Vehicle:
    """The vehicle we talk to, from its first heartbeat."""

    sysid: int
    compid: int
    mav_type: int
    autopilot: int
    signed: bool

    @property
    def type_name(self) -> str:
        return enum_name("MAV_TYPE", self.mav_type, "MAV_TYPE_")

    @property
    def autopilot_name(self) -> str:
        return enum_name("MAV_AUTOPILOT", self.autopilot, "MAV_AUTOPILOT_")


@dataclass(frozen=True, slots=True)
class CommandReply:
    """The COMMAND_ACK for one command, and the vehicle's warnings around it."""

    command: int
    result: int
    attempts: int
    texts: tuple[StatusText, ...] = ()

    @property
    def accepted(self) -> bool:
        return self.result == mavlink2.MAV_RESULT_ACCEPTED

    @property
    def result_name(self) -> str:
        return enum_name("MAV_RESULT", self.result, "MAV_RESULT_")

    @property
    def reason(self) -> str:
        """The vehicle's texts (``PreArm: ...``), else the MAV_RESULT name."""
        if self.texts:
            return "; ".join(t.text for t in self.texts)
        return f"{self.result_name} (the vehicle gave no reason)"


def command_name(command: int) -> str:
    return enum_name("MAV_CMD", command, "MAV_CMD_")
