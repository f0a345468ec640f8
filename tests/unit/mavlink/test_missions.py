"""Given the endpoint: mission upload / download round trips, refusals, retries; the codec."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from onboard.mavlink import mission_codec as codec
from onboard.modes import Mission, SpeedSegment

M = mavlink2
PROFILE = Mission((
    SpeedSegment(3.0, duration_s=20.0),
    SpeedSegment(0.0, duration_s=2.5),
    SpeedSegment(1.5, distance_m=12.25),
))


def upload(gcs, items, *, as_int: bool = True, skip_first: bool = False):
    """Run the GCS side of an upload; returns the MISSION_ACK (or None)."""
    gcs.mav.mission_count_send(1, 1, len(items), 0)
    served = 0
    while True:
        m = gcs.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 3.0)
        if m is None or m.get_type() == "MISSION_ACK":
            return m
        if skip_first and served == 0 and m.seq == 0:
            skip_first = False  # lose the first answer: the vehicle must ask again
            continue
        served += 1
        gcs.mav.send(codec.to_message(items[m.seq], m.seq, (1, 1), as_int=as_int))


def download(gcs, *, as_int: bool = True):
    gcs.mav.mission_request_list_send(1, 1, 0)
    count = gcs.recv("MISSION_COUNT").count
    items = []
    for seq in range(count):
        if as_int:
            gcs.mav.mission_request_int_send(1, 1, seq, 0)
            m = gcs.recv("MISSION_ITEM_INT", 3.0, lambda m, s=seq: m.seq == s)
        else:
            gcs.mav.mission_request_send(1, 1, seq, 0)
            m = gcs.recv("MISSION_ITEM", 3.0, lambda m, s=seq: m.seq == s)
        items.append(codec.from_message(m))
    gcs.mav.mission_ack_send(1, 1, M.MAV_MISSION_ACCEPTED, 0)
    return items


def test_upload_then_download_round_trip(link, vehicle) -> None:
    _endpoint, gcs = link
    items = codec.encode(PROFILE)
    ack = upload(gcs, items)
    assert ack.type == M.MAV_MISSION_ACCEPTED and ack.target_system == 255
    assert vehicle.mission_value == PROFILE
    back = download(gcs)
    assert codec.decode(back) == PROFILE
    assert [i.command for i in back] == [178, 93, 178, 93, 178, 16]
    assert codec.decode(download(gcs, as_int=False)) == PROFILE  # legacy MISSION_REQUEST


def test_legacy_mission_item_upload(link, vehicle) -> None:
    _endpoint, gcs = link
    ack = upload(gcs, codec.encode(PROFILE), as_int=False)
    assert ack.type == M.MAV_MISSION_ACCEPTED and vehicle.mission_value == PROFILE


def test_lost_item_is_requested_again(link_factory, vehicle) -> None:
    _endpoint, gcs = link_factory(mission_timeout_s=0.2)
    ack = upload(gcs, codec.encode(PROFILE), skip_first=True)
    assert ack.type == M.MAV_MISSION_ACCEPTED and vehicle.mission_value == PROFILE


def test_upload_that_stops_answering_is_cancelled(link_factory, vehicle) -> None:
    _endpoint, gcs = link_factory(mission_timeout_s=0.1, mission_retries=2)
    gcs.mav.mission_count_send(1, 1, 4, 0)
    ack = gcs.recv("MISSION_ACK", 3.0)
    assert ack.type == M.MAV_MISSION_OPERATION_CANCELLED
    assert len(gcs.collect("MISSION_REQUEST_INT", 0.2)) == 0
    assert vehicle.called("upload_mission") == []


def test_unsupported_item_is_refused_with_its_error(link, vehicle) -> None:
    _endpoint, gcs = link
    takeoff = codec.Item(M.MAV_CMD_NAV_TAKEOFF, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, z=10.0)
    ack = upload(gcs, [*codec.encode(PROFILE)[:2], takeoff])
    assert ack.type == M.MAV_MISSION_UNSUPPORTED
    assert "command 22 unsupported" in gcs.recv("STATUSTEXT", 2.0).text
    global_wp = codec.Item(M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL, x=48.0, y=11.0)
    assert upload(gcs, [global_wp]).type == M.MAV_MISSION_UNSUPPORTED_FRAME
    assert vehicle.called("upload_mission") == []


def test_vehicle_refusal_comes_back_as_mission_ack(link, vehicle) -> None:
    _endpoint, gcs = link
    ack = upload(gcs, codec.encode(Mission((SpeedSegment(9.0, duration_s=1.0),))))
    assert ack.type == M.MAV_MISSION_INVALID
    assert gcs.recv("STATUSTEXT", 2.0).text == "Mission: speed above 5 m/s"


def test_count_zero_and_clear_all_empty_the_mission(link, vehicle) -> None:
    _endpoint, gcs = link
    assert upload(gcs, codec.encode(PROFILE)).type == M.MAV_MISSION_ACCEPTED
    gcs.mav.mission_clear_all_send(1, 1, 0)
    assert gcs.recv("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    assert vehicle.mission_value == Mission()
    assert upload(gcs, []).type == M.MAV_MISSION_ACCEPTED


def test_fence_and_rally_are_unsupported(link) -> None:
    _endpoint, gcs = link
    gcs.mav.mission_request_list_send(1, 1, M.MAV_MISSION_TYPE_FENCE)
    ack = gcs.recv("MISSION_ACK")
    assert ack.type == M.MAV_MISSION_UNSUPPORTED and ack.mission_type == M.MAV_MISSION_TYPE_FENCE
    gcs.mav.mission_count_send(1, 1, 3, M.MAV_MISSION_TYPE_RALLY)
    assert gcs.recv("MISSION_ACK").type == M.MAV_MISSION_UNSUPPORTED


def test_request_out_of_range_is_invalid_sequence(link) -> None:
    _endpoint, gcs = link
    gcs.mav.mission_request_int_send(1, 1, 5, 0)
    assert gcs.recv("MISSION_ACK").type == M.MAV_MISSION_INVALID_SEQUENCE


# --- the codec alone -----------------------------------------------------------------------
def test_codec_round_trip_through_both_wire_forms() -> None:
    items = codec.encode(PROFILE)
    for as_int in (True, False):
        wire = [codec.to_message(i, s, (1, 1), as_int=as_int) for s, i in enumerate(items)]
        mav = M.MAVLink(None, 255, 190)
        parsed = [mav.parse_char(m.pack(mav)) for m in wire]
        assert codec.decode([codec.from_message(m) for m in parsed]) == PROFILE
    assert wire_x(items[-1]) == 122500  # local x in metres * 1e4


def wire_x(item: codec.Item) -> int:
    return int(codec.to_message(item, 0, (1, 1)).x)


def test_speed_carries_over_and_starts_at_zero() -> None:
    delay = codec.Item(codec.CMD_DELAY, param1=2.0)
    speed = codec.Item(codec.CMD_CHANGE_SPEED, param2=1.0)
    mission = codec.decode([delay, speed, delay, delay])
    assert [s.speed_m_s for s in mission.segments] == [0.0, 1.0, 1.0]


@pytest.mark.parametrize(
    ("items", "result"),
    [
        ([codec.Item(codec.CMD_CHANGE_SPEED, param2=1.0)], M.MAV_MISSION_ERROR),
        ([codec.Item(codec.CMD_CHANGE_SPEED, param2=-1.0)], M.MAV_MISSION_INVALID_PARAM2),
        ([codec.Item(codec.CMD_CHANGE_SPEED, param2=math.nan)], M.MAV_MISSION_INVALID_PARAM2),
        ([codec.Item(codec.CMD_DELAY, param1=0.0)], M.MAV_MISSION_INVALID_PARAM1),
        ([codec.Item(codec.CMD_DELAY, param1=-1.0)], M.MAV_MISSION_INVALID_PARAM1),
        ([codec.Item(codec.CMD_WAYPOINT, codec.FRAME_OFFSET, x=1e4)],
         M.MAV_MISSION_INVALID_PARAM5_X),
        ([codec.Item(codec.CMD_WAYPOINT, codec.FRAME_OFFSET, x=1.0, y=2.0)],
         M.MAV_MISSION_INVALID_PARAM6_Y),
        ([codec.Item(codec.CMD_WAYPOINT, M.MAV_FRAME_LOCAL_NED, x=1.0)],
         M.MAV_MISSION_UNSUPPORTED_FRAME),
    ],
)
def test_codec_refusals(items, result) -> None:
    with pytest.raises(codec.MissionItemError) as info:
        codec.decode(items)
    assert info.value.result == result
