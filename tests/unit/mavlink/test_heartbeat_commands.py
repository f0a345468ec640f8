"""Given an endpoint and a pymavlink GCS on loopback: heartbeat, commands, SET_MODE, setpoints."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink2

M = mavlink2


def test_heartbeat_fields_follow_the_vehicle(link_factory, vehicle) -> None:
    endpoint, gcs = link_factory(rates_hz={M.MAVLINK_MSG_ID_HEARTBEAT: 10.0})
    hb = gcs.recv("HEARTBEAT")
    assert hb.type == M.MAV_TYPE_GROUND_ROVER
    assert hb.autopilot == M.MAV_AUTOPILOT_GENERIC
    assert hb.custom_mode == 4
    assert hb.base_mode == M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert hb.system_status == M.MAV_STATE_STANDBY
    assert hb.mavlink_version == 3
    assert hb.get_header().srcSystem == 1 and hb.get_header().srcComponent == 1
    assert hb._msgbuf[0] == 0xFD  # MAVLink 2
    vehicle.armed, vehicle.mode = True, 15
    hb = gcs.recv("HEARTBEAT", 1.0, lambda m: m.custom_mode == 15)
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.base_mode & M.MAV_MODE_FLAG_GUIDED_ENABLED


def test_heartbeat_is_about_1_hz(link) -> None:
    _endpoint, gcs = link
    beats = gcs.collect("HEARTBEAT", 2.2)
    assert 2 <= len(beats) <= 3


def test_gcs_heartbeat_feeds_the_failsafe(link, vehicle, until) -> None:
    endpoint, gcs = link
    gcs.heartbeat()
    gcs.heartbeat()
    assert until(lambda: vehicle.gcs_heartbeats == 2)
    assert endpoint.stats()["peers"] == 1


def test_arm_accepted(link, vehicle) -> None:
    _endpoint, gcs = link
    ack = gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert ack.target_system == 255 and ack.target_component == 190
    assert vehicle.called("arm") == [(True, False)]


def test_arm_denied_with_a_prearm_text(link, vehicle) -> None:
    _endpoint, gcs = link
    vehicle.ready = False
    ack = gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == M.MAV_RESULT_DENIED
    text = gcs.recv("STATUSTEXT", 2.0)
    assert text.text == "PreArm: estimator not ready"
    assert text.severity == M.MAV_SEVERITY_WARNING
    ack = gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196)  # force
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert vehicle.called("arm")[-1] == (True, True)


def test_unknown_command_is_unsupported(link) -> None:
    _endpoint, gcs = link
    ack = gcs.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10)
    assert ack.result == M.MAV_RESULT_UNSUPPORTED


def test_non_finite_parameter_is_denied(link, vehicle) -> None:
    _endpoint, gcs = link
    ack = gcs.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, math.nan)
    assert ack.result == M.MAV_RESULT_DENIED
    ack = gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, math.inf)
    assert ack.result == M.MAV_RESULT_DENIED
    assert vehicle.called("change_speed") == [] and vehicle.called("arm") == []


def test_set_mode_change_speed_and_mission_start(link, vehicle) -> None:
    _endpoint, gcs = link
    custom = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert gcs.command(M.MAV_CMD_DO_SET_MODE, custom, 15).result == M.MAV_RESULT_ACCEPTED
    assert vehicle.mode == 15
    assert gcs.command(M.MAV_CMD_DO_SET_MODE, 0, 10).result == M.MAV_RESULT_DENIED
    assert gcs.command(M.MAV_CMD_DO_SET_MODE, custom, 99).result == M.MAV_RESULT_DENIED
    assert gcs.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 3.5).result == M.MAV_RESULT_ACCEPTED
    assert vehicle.speed == 3.5
    assert gcs.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, -1).result == M.MAV_RESULT_ACCEPTED
    assert vehicle.called("change_speed") == [3.5]  # -1 = no change
    assert gcs.command(M.MAV_CMD_MISSION_START).result == M.MAV_RESULT_ACCEPTED
    assert vehicle.called("start_mission") == [None]


def test_command_int_is_handled_like_command_long(link, vehicle) -> None:
    _endpoint, gcs = link
    gcs.mav.command_int_send(1, 1, 0, M.MAV_CMD_DO_CHANGE_SPEED, 0, 0, 1, 2.0, -1, 0, 0, 0, 0)
    ack = gcs.recv("COMMAND_ACK", 3.0, lambda m: m.command == M.MAV_CMD_DO_CHANGE_SPEED)
    assert ack.result == M.MAV_RESULT_ACCEPTED and vehicle.speed == 2.0
    gcs.mav.command_int_send(1, 1, 0, 31000, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    ack = gcs.recv("COMMAND_ACK", 3.0, lambda m: m.command == 31000)
    assert ack.result == M.MAV_RESULT_UNSUPPORTED


def test_legacy_set_mode_message(link, vehicle) -> None:
    _endpoint, gcs = link
    gcs.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 10)
    ack = gcs.recv("COMMAND_ACK", 3.0, lambda m: m.command == M.MAVLINK_MSG_ID_SET_MODE)
    assert ack.result == M.MAV_RESULT_ACCEPTED and vehicle.mode == 10


def test_commands_for_another_system_are_ignored(link, vehicle) -> None:
    endpoint, gcs = link
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=7, timeout=0.5) is None
    assert vehicle.called("arm") == []
    assert endpoint.stats()["not_for_us"] >= 1
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=0).result == 0  # broadcast


def test_velocity_setpoint_in_guided(link, vehicle, until) -> None:
    _endpoint, gcs = link
    vehicle.mode = 15
    velocity_only = 0b0000_1101_1100_0111  # ignore x y z, accel, yaw; use vx vy vz
    gcs.mav.set_position_target_local_ned_send(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, velocity_only, 0, 0, 0, 1.5, 0, 0, 0, 0, 0, 0, 0
    )
    assert until(lambda: vehicle.called("velocity_setpoint") == [1.5])
    position = 0b0000_1101_1100_0000  # position + velocity: refused before the vehicle
    gcs.mav.set_position_target_local_ned_send(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, position, 3, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0
    )
    text = gcs.recv("STATUSTEXT", 2.0)
    assert "position targets unsupported" in text.text
    assert vehicle.called("velocity_setpoint") == [1.5]


def test_several_endpoints_at_once(gcs_pair, vehicle) -> None:
    endpoint, (gcs_a, gcs_b) = gcs_pair
    assert gcs_a.recv("HEARTBEAT") is not None and gcs_b.recv("HEARTBEAT") is not None
    gcs_b.drain()
    gcs_a.drain()
    ack = gcs_b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert gcs_a.recv("COMMAND_ACK", 0.3) is None  # replies go back where the request came from
    assert gcs_a.recv("ATTITUDE") is not None  # streams go everywhere


def test_commands_for_another_component_are_ignored(link, vehicle) -> None:
    _endpoint, gcs = link
    gcs.mav.command_long_send(1, 5, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert gcs.recv("COMMAND_ACK", 0.4) is None and vehicle.called("arm") == []
