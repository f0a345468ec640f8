"""The ground station with a key: everything it sends is signed with it (its heartbeat,
commands, parameter and mission traffic), with timestamps that keep up with the wall clock."""

from __future__ import annotations

import hashlib
import time
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ground.mavlink.link import Link, LinkOptions, signing_ticks
from ground.mavlink.mission_client import MissionClient, MissionItem
from ground.mavlink.params_client import ParamClient

KEY = hashlib.sha256(b"spherepilot").digest()


def stamp(frame: bytes) -> int:
    return int.from_bytes(frame[-12:-6], "little")


def options(vehicle: Any, **kwargs: Any) -> LinkOptions:
    return LinkOptions(master=f"udpin:127.0.0.1:{vehicle.gcs[1]}", signing_key=KEY,
                       timeout_s=3.0, **kwargs)


def test_given_a_key_then_heartbeat_params_and_mission_traffic_is_signed(
    fake_vehicle: Any,
) -> None:
    vehicle = fake_vehicle(key=KEY).start()
    with Link.connect(options(vehicle, heartbeat_period_s=0.2)) as link:
        params = ParamClient(link, gap_s=0.2)
        params.fetch_all()
        params.set("FAI_K1", 0.8)
        params.get("FAI_K1")
        MissionClient(link, item_timeout_s=0.3).upload(
            [MissionItem(mavlink2.MAV_CMD_DO_CHANGE_SPEED, param1=1.0, param2=2.0)])
        link.pump(0.5)
    kinds = {m.get_type() for m in vehicle.received}
    assert {"HEARTBEAT", "PARAM_REQUEST_LIST", "PARAM_SET", "PARAM_REQUEST_READ",
            "MISSION_COUNT", "MISSION_ITEM_INT"} <= kinds
    assert all(f[0] == 0xFD and f[2] & 0x01 for f in vehicle.raw_frames)  # every frame signed
    assert all(m.get_signed() for m in vehicle.received)  # and verified with the key


def test_a_long_session_signs_with_wall_clock_timestamps(fake_vehicle: Any) -> None:
    vehicle = fake_vehicle(key=KEY).start()
    with Link.connect(options(vehicle, heartbeat_period_s=60.0)) as link:
        # as after an hour at a few messages a second: pymavlink's own count is far behind
        link._conn.mav.signing.timestamp = signing_ticks(time.time()) - 3600 * 100_000
        before = signing_ticks(time.time())
        link.command_long(mavlink2.MAV_CMD_DO_CHANGE_SPEED, (1.0, 2.0, -1.0))
    last = vehicle.raw_frames[-1]
    assert stamp(last) >= before  # still a fresh stream for a vehicle that just restarted
    stamps = [stamp(f) for f in vehicle.raw_frames]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
