"""Given an endpoint and a pymavlink GCS: the conventions MAVSDK and QGroundControl rely on
(NaN = default in commands, PX4 mode pairs, the connection handshake's messages)."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink2
from pymavlink.dialects.v20 import development
from pymavlink.generator.mavcrc import x25crc

from onboard.mavlink import status_messages as sm
from onboard.mavlink.missions import MissionService
from onboard.mavlink.vehicle_api import Telemetry

M = mavlink2
NAN = math.nan
AUTO, HOLD, GUIDED = 10, 4, 15


def nan_but(values: dict[int, float]) -> list[float]:
    """Seven parameters, NaN except ``values`` (index -> value)."""
    return [values.get(i, NAN) for i in range(7)]


@pytest.mark.parametrize(("command", "needed", "call"), [
    (M.MAV_CMD_COMPONENT_ARM_DISARM, {0: 1.0}, ("arm", (True, False))),
    (M.MAV_CMD_DO_SET_MODE, {0: 1.0, 1: 15.0}, ("set_mode", 15)),
    (M.MAV_CMD_DO_CHANGE_SPEED, {1: 2.0}, ("change_speed", 2.0)),
    (M.MAV_CMD_MISSION_START, {}, ("start_mission", None)),
    (M.MAV_CMD_SET_MESSAGE_INTERVAL, {0: 245.0, 1: 1e6}, None),
    (M.MAV_CMD_REQUEST_MESSAGE, {0: 148.0}, None),
    (M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, {}, None),
    (M.MAV_CMD_REQUEST_PROTOCOL_VERSION, {}, None),
    (M.MAV_CMD_GET_HOME_POSITION, {}, None),
])
def test_given_nan_in_every_parameter_the_command_does_not_need_then_it_is_accepted(
        link, vehicle, command, needed, call) -> None:
    _endpoint, gcs = link
    vehicle.snapshot = Telemetry(home_lat_deg=47.0, home_lon_deg=8.0, home_alt_m=400.0)
    assert gcs.command(command, *nan_but(needed)).result == M.MAV_RESULT_ACCEPTED
    if call is not None:
        assert vehicle.called(call[0]) == [call[1]]


@pytest.mark.parametrize(("command", "values", "text"), [
    (M.MAV_CMD_COMPONENT_ARM_DISARM, {}, "ARM_DISARM: param1 (arm) not a number"),
    (M.MAV_CMD_DO_SET_MODE, {0: 1.0}, "DO_SET_MODE: param2 (custom mode) not a number"),
    (M.MAV_CMD_DO_CHANGE_SPEED, {0: 1.0}, "DO_CHANGE_SPEED: param2 (speed) not a number"),
    (M.MAV_CMD_SET_MESSAGE_INTERVAL, {0: 30.0},
     "SET_MSG_INTERVAL: param2 (interval) not a number"),
    (M.MAV_CMD_REQUEST_MESSAGE, {}, "REQUEST_MESSAGE: param1 (message id) not a number"),
    (M.MAV_CMD_INJECT_FAILURE, {0: 1.0}, "INJECT_FAILURE: param2 (failure type) not a number"),
])
def test_given_nan_where_the_command_needs_a_value_then_it_is_denied_naming_the_parameter(
        link, vehicle, command, values, text) -> None:
    _endpoint, gcs = link
    assert gcs.command(command, *nan_but(values)).result == M.MAV_RESULT_DENIED
    assert gcs.recv("STATUSTEXT", 2.0, lambda m: m.text == text) is not None
    assert vehicle.calls == []


def test_every_refusal_text_fits_one_statustext(link) -> None:
    endpoint, _gcs = link
    for spec in endpoint.commands._table.values():
        texts = [spec.resolve([NAN] * 7)[1], spec.resolve([math.inf] * 7)[1]]
        assert all(len(text) <= 50 for text in texts), texts


def test_given_infinity_in_an_optional_parameter_then_the_command_is_denied(link, vehicle) -> None:
    _endpoint, gcs = link
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, math.inf).result == M.MAV_RESULT_DENIED
    assert vehicle.called("arm") == []


def test_given_command_int_with_nan_params_then_nan_means_default(link, vehicle) -> None:
    _endpoint, gcs = link
    gcs.mav.command_int_send(1, 1, 0, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 1, NAN, NAN, NAN,
                             0, 0, NAN)
    ack = gcs.recv("COMMAND_ACK", 3.0, lambda m: m.command == M.MAV_CMD_COMPONENT_ARM_DISARM)
    assert ack.result == M.MAV_RESULT_ACCEPTED and vehicle.called("arm") == [(True, False)]


def test_given_mavsdk_px4_mode_pairs_then_they_select_the_mode_they_name(link, vehicle) -> None:
    _endpoint, gcs = link
    mode = M.MAV_CMD_DO_SET_MODE
    assert gcs.command(mode, 1, 4, 4, NAN, NAN, NAN, NAN).result == M.MAV_RESULT_ACCEPTED
    assert gcs.command(mode, 1, 4, 3, NAN, NAN, NAN, NAN).result == M.MAV_RESULT_ACCEPTED
    assert vehicle.called("set_mode") == [AUTO, HOLD]
    assert gcs.command(mode, 1, 4, 5).result == M.MAV_RESULT_DENIED  # PX4 RTL: we have none
    assert gcs.command(mode, 1, 6, 1).result == M.MAV_RESULT_DENIED
    assert vehicle.called("set_mode") == [AUTO, HOLD]


def test_given_ping_requests_then_each_is_answered_to_its_sender(link) -> None:
    _endpoint, gcs = link
    gcs.mav.ping_send(123456, 7, 0, 0)
    reply = gcs.recv("PING", 3.0)
    assert (reply.time_usec, reply.seq, reply.target_system, reply.target_component) == (
        123456, 7, 255, 190)


def test_given_mavsdk_asks_for_extended_sys_state_then_it_streams_on_ground(link) -> None:
    _endpoint, gcs = link
    ack = gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 245, 1e5, NAN, NAN, NAN, NAN, NAN)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    states = gcs.collect_n("EXTENDED_SYS_STATE", 2)
    assert [s.landed_state for s in states] == [M.MAV_LANDED_STATE_ON_GROUND] * 2


def test_given_a_home_then_home_position_is_the_course_origin(link, vehicle) -> None:
    _endpoint, gcs = link
    assert gcs.command(M.MAV_CMD_REQUEST_MESSAGE, 242).result == M.MAV_RESULT_FAILED  # unknown
    vehicle.snapshot = Telemetry(home_lat_deg=47.397742, home_lon_deg=8.545594, home_alt_m=488.0,
                                 home_heading_deg=90.0)
    assert gcs.command(M.MAV_CMD_REQUEST_MESSAGE, 242).result == M.MAV_RESULT_ACCEPTED
    home = gcs.recv("HOME_POSITION")
    assert (home.latitude, home.longitude, home.altitude) == (473977420, 85455940, 488000)
    assert (home.x, home.y, home.z) == (0.0, 0.0, 0.0)
    assert home.q[0] == pytest.approx(math.sqrt(0.5)) and home.q[3] == pytest.approx(
        math.sqrt(0.5))


def test_given_a_request_for_protocol_version_then_mavlink2_only_is_answered(link) -> None:
    endpoint, gcs = link
    gcs.drain()
    assert gcs.command(M.MAV_CMD_REQUEST_MESSAGE, 300).result == M.MAV_RESULT_ACCEPTED
    assert endpoint.stats()["tx_errors"] == 0
    packed = sm.protocol_version().pack(mavlink2.MAVLink(None, 1, 1))
    assert packed[0] == 0xFD and int.from_bytes(packed[7:10], "little") == 300
    assert packed[1] == 5 and packed[10:15] == bytes([200, 0, 200, 0, 200])  # zeros trimmed


def test_protocol_version_crc_extra_is_the_definitions_one() -> None:
    crc = x25crc(b"PROTOCOL_VERSION ")
    for kind, name, length in (("uint16_t", "version", 0), ("uint16_t", "min_version", 0),
                               ("uint16_t", "max_version", 0), ("uint8_t", "spec_version_hash", 8),
                               ("uint8_t", "library_version_hash", 8)):
        crc.accumulate_str(f"{kind} ")
        crc.accumulate_str(f"{name} ")
        if length:
            crc.accumulate([length])
    assert sm.ProtocolVersionMessage.crc_extra == (crc.crc & 0xFF) ^ (crc.crc >> 8)


def test_given_qgc_asks_mode_by_mode_then_available_modes_name_each(link) -> None:
    _endpoint, gcs = link
    gcs.conn.mav = development.MAVLink(gcs.conn, srcSystem=255, srcComponent=190)
    gcs.mav = gcs.conn.mav
    modes = []
    for index in (1, 2, 3):
        assert gcs.command(M.MAV_CMD_REQUEST_MESSAGE, 435, index).result == M.MAV_RESULT_ACCEPTED
        modes.append(gcs.recv("AVAILABLE_MODES"))
    assert [(m.mode_index, m.number_modes, m.custom_mode, m.mode_name) for m in modes] == [
        (1, 3, 4, "HOLD"), (2, 3, 10, "AUTO"), (3, 3, 15, "GUIDED")]
    assert modes[1].standard_mode == development.MAV_STANDARD_MODE_MISSION
    assert gcs.command(M.MAV_CMD_REQUEST_MESSAGE, 435, 4).result == M.MAV_RESULT_DENIED
    assert gcs.command(M.MAV_CMD_REQUEST_MESSAGE, 436).result == M.MAV_RESULT_ACCEPTED
    current = gcs.recv("CURRENT_MODE")
    assert (current.custom_mode, current.standard_mode) == (
        HOLD, development.MAV_STANDARD_MODE_NON_STANDARD)


@pytest.mark.parametrize(("fields", "expected"), [
    ({}, (0, 0, M.MISSION_STATE_NO_MISSION, 2)),
    ({"mission_items": 4}, (0, 4, M.MISSION_STATE_NOT_STARTED, 2)),
    ({"mission_items": 4, "mission_run": 1, "custom_mode": AUTO},
     (1, 4, M.MISSION_STATE_ACTIVE, 1)),
    ({"mission_items": 4, "mission_run": 1, "mission_segment": 1, "custom_mode": AUTO},
     (3, 4, M.MISSION_STATE_ACTIVE, 1)),
    ({"mission_items": 4, "mission_run": 1, "mission_segment": 2}, (3, 4, M.MISSION_STATE_COMPLETE,
                                                                   2)),
    ({"mission_items": 4, "mission_run": 1, "mission_segment": 1}, (3, 4, M.MISSION_STATE_PAUSED,
                                                                   2)),
])
def test_mission_current_follows_the_segment_auto_is_on(fields, expected) -> None:
    msg = sm.mission_current(Telemetry(**fields))
    assert (msg.seq, msg.total, msg.mission_state, msg.mission_mode) == expected


def test_given_segments_finish_then_each_nav_item_is_reported_reached_once(vehicle) -> None:
    service = MissionService(vehicle, outbox=None, time_fn=lambda: 0.0)  # type: ignore[arg-type]

    def reached(run: int, segment: int) -> list[int]:
        t = Telemetry(mission_items=6, mission_run=run, mission_segment=segment)
        return [m.seq for m in service.progress(t)]

    assert reached(0, 0) == []
    assert reached(1, 0) == []
    assert reached(1, 2) == [1, 3]
    assert reached(1, 2) == []
    assert reached(1, 3) == [5]
    assert reached(2, 1) == [1]  # a new run starts from the first segment


def test_given_no_bus_voltage_yet_then_no_battery_status_is_sent() -> None:
    from onboard.mavlink import telemetry as tm
    assert tm.build(tm.MSG_BATTERY_STATUS, Telemetry()) == []
    status = tm.build(tm.MSG_BATTERY_STATUS, Telemetry(battery_voltage_v=24.8))[0]
    assert status.voltages[0] == 24800
