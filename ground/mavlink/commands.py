"""Vehicle commands (arm, disarm, mode, speed, stop) over :class:`~ground.mavlink.link.Link`.

Mode names are resolved per vehicle type with pymavlink's ArduPilot tables, as MAVProxy does
(Rover: HOLD 4, GUIDED 15, AUTO 10; a Copter's GUIDED is 4). Every refusal raises
:class:`RefusedError` whose one-line message carries the vehicle's reason
(``arm refused: PreArm: estimator not ready``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ground.errors import InputError, RefusedError
from ground.mavlink.link import Link
from ground.mavlink.mavtypes import CommandReply, Message, enum_name

FORCE_MAGIC = 21196  # MAV_CMD_COMPONENT_ARM_DISARM param2: skip the checks
SPEED_TYPE_GROUND = 1.0
SPEED_NO_CHANGE, SPEED_DEFAULT = -1.0, -2.0  # MAVLink's DO_CHANGE_SPEED sentinels
SPHEREPILOT_MODES = ("HOLD", "GUIDED", "AUTO")
AUTO_MODE = 10  # Rover's AUTO custom_mode (HEARTBEAT.custom_mode)
CMD_ARM = mavlink2.MAV_CMD_COMPONENT_ARM_DISARM
CMD_SET_MODE = mavlink2.MAV_CMD_DO_SET_MODE
CMD_CHANGE_SPEED = mavlink2.MAV_CMD_DO_CHANGE_SPEED


def known_mode_names() -> frozenset[str]:
    """Every mode name pymavlink knows for some ArduPilot vehicle type."""
    return frozenset(n for table in mavutil.AP_MAV_TYPE_MODE_MAP.values() for n in table.values())


@dataclass(frozen=True, slots=True)
class ModeRequest:
    """A mode asked for by name (resolved per vehicle type) or by custom_mode number."""

    name: str | None = None
    number: int | None = None

    @classmethod
    def parse(cls, text: str) -> ModeRequest:
        """``GUIDED`` (any case) or a number; ValueError for anything else."""
        word = text.strip().upper()
        if word.isdigit():
            return cls(number=int(word))
        if word in known_mode_names():
            return cls(name=word)
        raise ValueError(f"unknown mode {text!r} (use {', '.join(SPHEREPILOT_MODES)} or a "
                         "mode number)")

    def resolve(self, mav_type: int) -> tuple[int, str]:
        """(custom_mode, label) for a vehicle of ``mav_type`` (InputError if it lacks it)."""
        table = mavutil.mode_mapping_bynumber(mav_type) or {}
        if self.number is not None:
            return self.number, table.get(self.number, f"Mode({self.number})")
        by_name = mavutil.mode_mapping_byname(mav_type) or {}
        if self.name not in by_name:
            kind = enum_name("MAV_TYPE", mav_type, "MAV_TYPE_")
            names = ", ".join(sorted(by_name)) or "none known: give a mode number"
            raise InputError(f"mode {self.name}: not a mode of this vehicle ({kind}; modes: "
                             f"{names})")
        return int(by_name[self.name]), str(self.name)


def mode_label(heartbeat: Message) -> str:
    """The mode a heartbeat announces, by name when pymavlink knows the vehicle type."""
    return str(mavutil.mode_string_v10(heartbeat))


def parse_speed(text: str) -> float:
    """A DO_CHANGE_SPEED speed in m/s; ValueError for non-numbers and the MAVLink sentinels."""
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"speed must be a number in m/s, not {text!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"speed must be finite, not {text}")
    if value in (SPEED_NO_CHANGE, SPEED_DEFAULT):
        raise ValueError(f"speed {value:g} is MAVLink's 'no change'/'default' marker, not a "
                         "speed")
    return value


def _expect(reply: CommandReply, what: str, link: Link) -> CommandReply:
    if not reply.accepted:
        raise RefusedError(f"{what} refused: {reply.reason}{_signing_hint(reply, link)}",
                           reply)
    return reply


def _signing_hint(reply: CommandReply, link: Link) -> str:
    v = link.vehicle
    if reply.result == mavlink2.MAV_RESULT_DENIED and v.signed and (
            link.options.signing_key is None):
        return " (the vehicle signs its messages: give --signing-key)"
    return ""


def arm(link: Link, *, force: bool = False) -> CommandReply:
    """Arm (``force`` skips the vehicle's pre-arm checks)."""
    reply = link.command_long(CMD_ARM, (1.0, FORCE_MAGIC if force else 0.0))
    return _expect(reply, "arm", link)


def disarm(link: Link, *, force: bool = False) -> CommandReply:
    """Disarm (``force``: even where the vehicle would refuse, e.g. moving)."""
    reply = link.command_long(CMD_ARM, (0.0, FORCE_MAGIC if force else 0.0))
    return _expect(reply, "disarm", link)


def set_mode(link: Link, request: ModeRequest) -> tuple[CommandReply, int, str]:
    """MAV_CMD_DO_SET_MODE (CUSTOM_MODE_ENABLED + custom_mode); returns (reply, number, name)."""
    number, label = request.resolve(link.vehicle.mav_type)
    reply = link.command_long(
        CMD_SET_MODE, (float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(number)))
    return _expect(reply, f"mode {label}", link), number, label


def change_speed(link: Link, speed_m_s: float) -> CommandReply:
    """MAV_CMD_DO_CHANGE_SPEED: ground speed ``speed_m_s`` (param2), throttle unchanged."""
    reply = link.command_long(CMD_CHANGE_SPEED, (SPEED_TYPE_GROUND, speed_m_s, -1.0))
    return _expect(reply, f"speed {speed_m_s:g}", link)


def stop(link: Link) -> tuple[CommandReply, CommandReply]:
    """HOLD at once, then speed 0 (so a later GUIDED does not resume the old speed); returns
    both answers."""
    hold, _number, _label = set_mode(link, ModeRequest(name="HOLD"))
    return hold, change_speed(link, 0.0)
