"""Speed profiles as MAVLink mission items (mission_type MISSION), both ways.

A :class:`~onboard.modes.Mission` is a list of segments "drive at v for T seconds" or "drive at
v for D metres". Each segment is two items, in this order:

1. ``MAV_CMD_DO_CHANGE_SPEED`` (178): param1 speed type (ignored), **param2 = v** (m/s; the
   MAVLink sentinels -1 "no change" and -2 "default" are refused), param3 = -1 (throttle unused).
2. Either ``MAV_CMD_NAV_DELAY`` (93): **param1 = T** seconds (> 0; param2-4, MAVLink's
   time-of-day fields, are -1), a timed segment; or ``MAV_CMD_NAV_WAYPOINT`` (16) in
   ``MAV_FRAME_LOCAL_OFFSET_NED`` (7, "origin travels with the vehicle"; BODY_OFFSET_NED 9 and
   BODY_FRD 12 are accepted as well): **x = D** metres forward (> 0, y = z = 0), a distance
   segment. The robot's forward axis is local x, so the offset is the segment length.

Why these: every tool knows them by name (QGC shows "Change speed", "Delay", "Waypoint"), the
timed segment (all of the paper's experiments) travels in float params only (no scaling
ambiguity), and a distance is a position offset, which is what the local offset frame means.
When reading, speed carries over: a NAV item without a DO_CHANGE_SPEED before it keeps the
previous speed (0 at the start, i.e. stand still), and a DO_CHANGE_SPEED not followed by a NAV
item is an error (it would be silently lost). No home item at seq 0 (MAV_AUTOPILOT_GENERIC):
an ArduPilot-style WPL file needs its home line removed.

Scaling: in MISSION_ITEM_INT a local-frame x is metres * 1e4 (common.xml); in MISSION_ITEM it
is metres. MAVProxy's ``wp`` module converts file items to MISSION_ITEM_INT with * 1e7 for any
command that has a location; a hand-written local-frame waypoint then arrives 1000 times too
long, which :data:`MAX_DISTANCE_M` refuses for any D > 1 m. Items downloaded from us and
re-uploaded by MAVProxy round-trip exactly (its * 1e7 undoes its own / 1e7).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from onboard.modes import Mission, SpeedSegment

CMD_CHANGE_SPEED = mavlink2.MAV_CMD_DO_CHANGE_SPEED
CMD_DELAY = mavlink2.MAV_CMD_NAV_DELAY
CMD_WAYPOINT = mavlink2.MAV_CMD_NAV_WAYPOINT
FRAME_MISSION = mavlink2.MAV_FRAME_MISSION
FRAME_OFFSET = mavlink2.MAV_FRAME_LOCAL_OFFSET_NED
DISTANCE_FRAMES = frozenset({FRAME_OFFSET, 9, 12})  # + BODY_OFFSET_NED, BODY_FRD
LOCAL_SCALE = 1e4  # MISSION_ITEM_INT: local x in metres * 1e4
MAX_ITEMS = 512
MAX_DISTANCE_M = 1000.0
MAX_DURATION_S = 3600.0
SPEED_TYPE_GROUND = 1


@dataclass(frozen=True, slots=True)
class Item:
    """One mission item with x, y in metres (float form of MISSION_ITEM / _INT)."""

    command: int
    frame: int = FRAME_MISSION
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0


class MissionItemError(ValueError):
    """An item the encoding cannot take: ``result`` is the MAV_MISSION_RESULT to send."""

    def __init__(self, seq: int, result: int, reason: str) -> None:
        super().__init__(f"item {seq}: {reason}")
        self.seq = seq
        self.result = result


def encode(mission: Mission) -> list[Item]:
    """Two items per segment (DO_CHANGE_SPEED, then NAV_DELAY or NAV_WAYPOINT)."""
    items: list[Item] = []
    for seg in mission.segments:
        items.append(Item(CMD_CHANGE_SPEED, FRAME_MISSION, SPEED_TYPE_GROUND, seg.speed_m_s, -1.0))
        if seg.duration_s is not None:
            items.append(Item(CMD_DELAY, FRAME_MISSION, seg.duration_s, -1.0, -1.0, -1.0))
        else:
            items.append(Item(CMD_WAYPOINT, FRAME_OFFSET, x=float(seg.distance_m or 0.0)))
    return items


def check_item(seq: int, item: Item) -> None:
    """Raise :class:`MissionItemError` for an item that is not part of the encoding."""
    R = mavlink2
    if item.command == CMD_CHANGE_SPEED:
        v = item.param2
        if not math.isfinite(v) or v in (-1.0, -2.0):
            raise MissionItemError(
                seq, R.MAV_MISSION_INVALID_PARAM2, f"DO_CHANGE_SPEED speed {v:g} (need m/s)"
            )
    elif item.command == CMD_DELAY:
        t = item.param1
        if not (math.isfinite(t) and 0.0 < t <= MAX_DURATION_S):
            raise MissionItemError(
                seq, R.MAV_MISSION_INVALID_PARAM1, f"NAV_DELAY {t:g} s (need 0-{MAX_DURATION_S:g})"
            )
    elif item.command == CMD_WAYPOINT:
        if item.frame not in DISTANCE_FRAMES:
            raise MissionItemError(
                seq, R.MAV_MISSION_UNSUPPORTED_FRAME,
                f"NAV_WAYPOINT frame {item.frame}: use 7 LOCAL_OFFSET_NED, x = distance (m)",
            )
        if not (math.isfinite(item.x) and 0.0 < item.x <= MAX_DISTANCE_M):
            raise MissionItemError(
                seq, R.MAV_MISSION_INVALID_PARAM5_X,
                f"distance {item.x:g} m (need 0-{MAX_DISTANCE_M:g})",
            )
        if abs(item.y) > 1e-3:
            raise MissionItemError(seq, R.MAV_MISSION_INVALID_PARAM6_Y, "y must be 0")
        if not math.isfinite(item.z) or abs(item.z) > 1e-3:
            raise MissionItemError(seq, R.MAV_MISSION_INVALID_PARAM7, "z must be 0")
    else:
        raise MissionItemError(
            seq, R.MAV_MISSION_UNSUPPORTED,
            f"command {item.command} unsupported (use 178 speed, 93 delay, 16 distance)",
        )


def decode(items: list[Item]) -> Mission:
    """The Mission the items describe (:class:`MissionItemError` if they describe none)."""
    if len(items) > MAX_ITEMS:
        raise MissionItemError(MAX_ITEMS, mavlink2.MAV_MISSION_NO_SPACE, "too many items")
    segments: list[SpeedSegment] = []
    speed = 0.0
    pending_speed_seq: int | None = None
    for seq, item in enumerate(items):
        check_item(seq, item)
        if item.command == CMD_CHANGE_SPEED:
            speed = float(item.param2)
            pending_speed_seq = seq
        elif item.command == CMD_DELAY:
            segments.append(SpeedSegment(speed, duration_s=float(item.param1)))
            pending_speed_seq = None
        else:
            segments.append(SpeedSegment(speed, distance_m=float(item.x)))
            pending_speed_seq = None
    if pending_speed_seq is not None:
        raise MissionItemError(
            pending_speed_seq, mavlink2.MAV_MISSION_ERROR,
            "DO_CHANGE_SPEED must be followed by NAV_DELAY or NAV_WAYPOINT",
        )
    return Mission(tuple(segments))


def from_message(msg: object) -> Item:
    """An :class:`Item` from MISSION_ITEM_INT (local x, y scaled by 1e4) or MISSION_ITEM."""
    is_int = getattr(msg, "get_type", lambda: "")() == "MISSION_ITEM_INT"
    scale = LOCAL_SCALE if is_int else 1.0
    m: Any = msg
    return Item(
        int(m.command), int(m.frame),
        float(m.param1), float(m.param2), float(m.param3), float(m.param4),
        float(m.x) / scale, float(m.y) / scale, float(m.z),
    )


def to_message(item: Item, seq: int, target: tuple[int, int], *, as_int: bool = True) -> object:
    """MISSION_ITEM_INT (default) or MISSION_ITEM for ``item`` at ``seq``."""
    args = (target[0], target[1], seq, item.frame, item.command, 0, 1,
            item.param1, item.param2, item.param3, item.param4)
    if as_int:
        return mavlink2.MAVLink_mission_item_int_message(
            *args, int(round(item.x * LOCAL_SCALE)), int(round(item.y * LOCAL_SCALE)), item.z, 0
        )
    return mavlink2.MAVLink_mission_item_message(*args, item.x, item.y, item.z, 0)
