"""The MAVLink mission protocol, client side (mission_type MISSION), with time-outs and retries.

Upload: MISSION_COUNT -> the vehicle asks for each item (MISSION_REQUEST_INT, or the legacy
MISSION_REQUEST) -> MISSION_ITEM_INT -> the vehicle's MISSION_ACK. When the vehicle goes quiet
for ``item_timeout_s`` we repeat what we sent last (the count, or the last item), up to the
operation's time-out. Download: MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_REQUEST_INT
per item (re-sent when unanswered) -> MISSION_ITEM_INT -> our MISSION_ACK.

Items are wire-level (MISSION_ITEM_INT fields: ``x``/``y`` integers, scaled as the frame says);
what they mean (e.g. a speed profile) is for the caller.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ground.errors import NoReplyError, RefusedError
from ground.mavlink.link import Link
from ground.mavlink.mavtypes import Message, enum_name

TYPE_MISSION = mavlink2.MAV_MISSION_TYPE_MISSION
ITEM_TIMEOUT_S = 1.0
_REQUESTS = ("MISSION_REQUEST_INT", "MISSION_REQUEST")


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One MISSION_ITEM_INT's content (``seq`` is its position in the list)."""

    command: int
    frame: int = mavlink2.MAV_FRAME_MISSION
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    autocontinue: int = 1


def mission_result_name(result: int) -> str:
    return enum_name("MAV_MISSION_RESULT", result, "MAV_MISSION_")


class MissionClient:
    """Mission upload and download on ``link``'s vehicle."""

    def __init__(self, link: Link, *, timeout_s: float | None = None,
                 item_timeout_s: float = ITEM_TIMEOUT_S) -> None:
        self._link = link
        self._timeout_s = link.options.timeout_s if timeout_s is None else timeout_s
        self._item_timeout_s = item_timeout_s

    def _mission_msg(self, msg: Message, types: Sequence[str]) -> bool:
        return (msg.get_type() in types and self._link.from_vehicle(msg)
                and self._link.for_us(msg)
                and int(getattr(msg, "mission_type", TYPE_MISSION)) == TYPE_MISSION)

    def _item_message(self, seq: int, item: MissionItem) -> Message:
        v = self._link.vehicle
        return mavlink2.MAVLink_mission_item_int_message(
            v.sysid, v.compid, seq, item.frame, item.command, 0, item.autocontinue,
            item.param1, item.param2, item.param3, item.param4, item.x, item.y, item.z,
            TYPE_MISSION)

    def upload(self, items: Sequence[MissionItem]) -> None:
        """Send ``items`` as the vehicle's mission; RefusedError on a MISSION_ACK refusal."""
        v = self._link.vehicle
        mark = self._link.texts.last_seq
        last: Message = mavlink2.MAVLink_mission_count_message(
            v.sysid, v.compid, len(items), TYPE_MISSION)
        self._link.send(last)
        progress_at = time.monotonic()
        sent: set[int] = set()
        while True:
            msg = self._link.wait_for(
                lambda m: self._mission_msg(m, (*_REQUESTS, "MISSION_ACK")),
                self._item_timeout_s)
            if msg is None:
                if time.monotonic() - progress_at > self._timeout_s:
                    raise NoReplyError(f"mission upload: vehicle {v.sysid} went quiet after "
                                       f"{len(sent)} of {len(items)} items"
                                       f"{self._link.warning_hint(mark)}")
                self._link.send(last)
                continue
            if msg.get_type() == "MISSION_ACK":
                result = int(msg.type)
                if result == mavlink2.MAV_MISSION_ACCEPTED:
                    return
                texts = self._link.warnings_since(mark) or self._link.await_warnings(mark, 0.6)
                reason = "; ".join(t.text for t in texts) if texts else "no reason given"
                raise RefusedError(f"mission refused ({mission_result_name(result)}): {reason}")
            seq = int(msg.seq)
            if not 0 <= seq < len(items):
                continue  # a request for an item we do not have: the vehicle will time out
            if seq not in sent:
                progress_at = time.monotonic()
            sent.add(seq)
            last = self._item_message(seq, items[seq])
            self._link.send(last)

    def download(self) -> list[MissionItem]:
        """The vehicle's mission items (RefusedError when it answers with a MISSION_ACK)."""
        v = self._link.vehicle
        count_msg = self._exchange(
            mavlink2.MAVLink_mission_request_list_message(v.sysid, v.compid, TYPE_MISSION),
            "MISSION_COUNT", None)
        items: list[MissionItem] = []
        for seq in range(int(count_msg.count)):
            msg = self._exchange(mavlink2.MAVLink_mission_request_int_message(
                v.sysid, v.compid, seq, TYPE_MISSION), "MISSION_ITEM_INT", seq)
            items.append(MissionItem(int(msg.command), int(msg.frame), float(msg.param1),
                                     float(msg.param2), float(msg.param3), float(msg.param4),
                                     int(msg.x), int(msg.y), float(msg.z),
                                     int(msg.autocontinue)))
        self._link.send(mavlink2.MAVLink_mission_ack_message(
            v.sysid, v.compid, mavlink2.MAV_MISSION_ACCEPTED, TYPE_MISSION))
        return items

    def _exchange(self, request: Message, reply: str, seq: int | None) -> Message:
        """Send ``request`` every ``item_timeout_s`` until the ``reply`` (with ``seq``) comes."""
        def match(m: Message) -> bool:
            if not self._mission_msg(m, (reply, "MISSION_ACK")):
                return False
            return m.get_type() == "MISSION_ACK" or seq is None or int(m.seq) == seq

        deadline = time.monotonic() + self._timeout_s
        what = reply if seq is None else f"item {seq}"
        while (remaining := deadline - time.monotonic()) > 0:
            self._link.send(request)
            msg = self._link.wait_for(match, min(self._item_timeout_s, remaining))
            if msg is not None and msg.get_type() == "MISSION_ACK":
                raise RefusedError(f"mission download refused at {what}: "
                                   f"{mission_result_name(int(msg.type))}")
            if msg is not None:
                return msg
        raise NoReplyError(f"mission download: no {what} from vehicle "
                           f"{self._link.vehicle.sysid} within {self._timeout_s:g} s")
