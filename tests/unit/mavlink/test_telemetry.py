"""Given the endpoint: default streams, their content, SET_MESSAGE_INTERVAL, AUTOPILOT_VERSION,
TIMESYNC, STATUSTEXT pacing, and the connection sequence MAVProxy and QGroundControl use."""

from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import replace

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from onboard.mavlink import telemetry as tm
from onboard.mavlink.vehicle_api import Telemetry

M = mavlink2
STREAMS = ["ATTITUDE", "LOCAL_POSITION_NED", "GPS_RAW_INT", "GLOBAL_POSITION_INT", "SYS_STATUS"]


def test_default_streams_and_their_rates(link, vehicle) -> None:
    _endpoint, gcs = link
    vehicle.snapshot = replace(vehicle.snapshot, origin_lat_deg=48.0, origin_lon_deg=11.0)
    gcs.drain()
    got = gcs.collect(STREAMS + ["HEARTBEAT", "BATTERY_STATUS", "NAMED_VALUE_FLOAT"], 1.15)
    count = Counter(m.get_type() for m in got)
    assert count["ATTITUDE"] >= 45 and count["LOCAL_POSITION_NED"] >= 45  # 50 Hz
    assert 4 <= count["GPS_RAW_INT"] <= 7 and 4 <= count["GLOBAL_POSITION_INT"] <= 7
    assert 1 <= count["SYS_STATUS"] <= 2 and 1 <= count["HEARTBEAT"] <= 2
    assert count["BATTERY_STATUS"] >= 1 and count["NAMED_VALUE_FLOAT"] >= 10


def test_stream_contents_map_the_snapshot(link, vehicle) -> None:
    _endpoint, gcs = link
    vehicle.snapshot = replace(vehicle.snapshot, origin_lat_deg=48.0, origin_lon_deg=11.0,
                               origin_alt_m=500.0, x_m=111.32)
    att = gcs.recv("ATTITUDE")
    assert att.pitch == pytest.approx(0.1) and att.pitchspeed == pytest.approx(-0.2)
    assert att.roll == 0.0 and att.time_boot_ms == 12500
    lpn = gcs.recv("LOCAL_POSITION_NED", 2.0, lambda m: m.x > 100)
    assert lpn.x == pytest.approx(111.32) and lpn.vx == pytest.approx(0.5)
    gps = gcs.recv("GPS_RAW_INT")
    assert (gps.fix_type, gps.lat, gps.lon, gps.satellites_visible) == (6, 481000000, 115000000, 14)
    assert gps.eph == 70 and gps.vel == 65535
    gpi = gcs.recv("GLOBAL_POSITION_INT", 2.0, lambda m: m.lat > 480000000)
    assert gpi.lat == pytest.approx(480010000, abs=2) and gpi.lon == 110000000
    assert gpi.alt == 500000 and gpi.vx == 50
    status = gcs.recv("SYS_STATUS", 2.5)
    imu = M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    assert status.onboard_control_sensors_present & imu == imu
    assert status.onboard_control_sensors_health & imu == imu
    gps_bit = M.MAV_SYS_STATUS_SENSOR_GPS
    assert status.onboard_control_sensors_present & gps_bit
    assert not status.onboard_control_sensors_health & gps_bit  # present, not healthy
    assert not status.onboard_control_sensors_present & M.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
    assert status.voltage_battery == 24800 and status.current_battery == 150
    assert status.load == 420
    names = {m.name for m in gcs.collect("NAMED_VALUE_FLOAT", 0.3)}
    assert {"tau_nm", "x_ref_m", "v_ref_m_s", "s_fai", "a_very_lon"} <= names
    assert all(len(n) <= 10 for n in names)


def test_no_global_position_without_origin_or_fix(link, vehicle) -> None:
    _endpoint, gcs = link
    vehicle.snapshot = replace(vehicle.snapshot, gps_fix_type=0)
    gcs.recv("ATTITUDE")
    time.sleep(0.3)  # a GLOBAL_POSITION_INT built from the old snapshot may still be in flight
    gcs.drain()
    assert gcs.recv("GLOBAL_POSITION_INT", 0.5) is None


def test_set_message_interval_changes_and_disables_a_stream(link) -> None:
    _endpoint, gcs = link
    cmd = M.MAV_CMD_SET_MESSAGE_INTERVAL
    ack = gcs.command(cmd, M.MAVLINK_MSG_ID_ATTITUDE, 200_000)  # 5 Hz
    assert ack.result == M.MAV_RESULT_ACCEPTED
    gcs.drain()
    assert 3 <= len(gcs.collect("ATTITUDE", 1.0)) <= 7
    assert gcs.command(cmd, M.MAVLINK_MSG_ID_ATTITUDE, -1).result == M.MAV_RESULT_ACCEPTED
    gcs.drain()
    assert gcs.collect("ATTITUDE", 0.4) == []
    assert gcs.command(cmd, M.MAVLINK_MSG_ID_ATTITUDE, 0).result == M.MAV_RESULT_ACCEPTED
    assert len(gcs.collect("ATTITUDE", 0.5)) >= 15  # back to the default 50 Hz


@pytest.mark.parametrize(
    ("msg_id", "interval_us"),
    [(M.MAVLINK_MSG_ID_ATTITUDE, -5), (M.MAVLINK_MSG_ID_ATTITUDE, 10),
     (M.MAVLINK_MSG_ID_ATTITUDE, 1e12), (M.MAVLINK_MSG_ID_HEARTBEAT, -1), (9999, 100_000)],
)
def test_invalid_intervals_are_denied(link, msg_id, interval_us) -> None:
    _endpoint, gcs = link
    ack = gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us)
    assert ack.result == M.MAV_RESULT_DENIED


def test_autopilot_version_on_request(link) -> None:
    _endpoint, gcs = link
    for command, params in ((M.MAV_CMD_REQUEST_MESSAGE, (148,)),
                            (M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, (1,))):
        ack = gcs.command(command, *params)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        version = gcs.recv("AUTOPILOT_VERSION")
        caps = version.capabilities
        for bit in (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2, M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT,
                    M.MAV_PROTOCOL_CAPABILITY_MISSION_INT, M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
                    M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED):
            assert caps & bit
        assert version.uid != 0


def test_request_message_for_a_stream_and_for_nothing(link) -> None:
    _endpoint, gcs = link
    gcs.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 147, 0, 0, 0, 0, 0, 0)
    assert gcs.recv("COMMAND_ACK").result == M.MAV_RESULT_ACCEPTED
    assert gcs.recv("BATTERY_STATUS") is not None
    assert gcs.command(M.MAV_CMD_REQUEST_MESSAGE, 397).result == M.MAV_RESULT_DENIED  # never sent


def test_timesync_answers_requests_only(link) -> None:
    _endpoint, gcs = link
    gcs.mav.timesync_send(0, 123456789)
    reply = gcs.recv("TIMESYNC")
    assert reply.ts1 == 123456789 and reply.tc1 > 0
    gcs.mav.timesync_send(5, 42)  # a response: not answered
    assert gcs.recv("TIMESYNC", 0.4) is None


def test_statustext_flood_is_rate_limited(link) -> None:
    endpoint, gcs = link
    gcs.drain()
    for i in range(200):
        endpoint.push_statustext(M.MAV_SEVERITY_INFO, f"flood {i}")
    texts = gcs.collect("STATUSTEXT", 1.0)
    assert 5 <= len(texts) <= 25
    assert texts[0].text == "flood 0"
    assert len(gcs.collect("ATTITUDE", 0.2)) >= 5  # the streams still flow
    assert endpoint.stats()["statustext_dropped"] > 0


def test_long_statustext_goes_out_in_chunks(link) -> None:
    endpoint, gcs = link
    text = "x" * 60 + " end"
    endpoint.push_statustext(M.MAV_SEVERITY_WARNING, text)
    first = gcs.recv("STATUSTEXT")
    second = gcs.recv("STATUSTEXT")
    assert first.id == second.id != 0 and (first.chunk_seq, second.chunk_seq) == (0, 1)
    assert first.text + second.text == text


def test_connection_sequence_of_mavproxy_and_qgc(link, store) -> None:
    _endpoint, gcs = link
    gcs.heartbeat()
    assert gcs.command(M.MAV_CMD_REQUEST_MESSAGE, 148).result == M.MAV_RESULT_ACCEPTED
    assert gcs.recv("AUTOPILOT_VERSION") is not None
    gcs.mav.param_request_list_send(1, 0)
    values = gcs.collect_n("PARAM_VALUE", len(store))
    assert len({v.param_index for v in values}) == len(store)
    gcs.mav.mission_request_list_send(1, 0, 0)
    count = gcs.recv("MISSION_COUNT")
    assert count.count == 0 and count.target_system == 255
    for kind in ("ATTITUDE", "LOCAL_POSITION_NED", "GPS_RAW_INT", "SYS_STATUS", "HEARTBEAT"):
        assert gcs.recv(kind, 1.5) is not None, kind


def test_builders_survive_odd_snapshots() -> None:
    odd = Telemetry(time_s=-1.0, x_m=math.inf, phi_rad=math.nan, battery_voltage_v=1e9,
                    loop_load_pct=5000.0, gps_fix_type=3, lat_deg=math.nan, lon_deg=1.0,
                    diagnostics=(("", 1.0), ("ok", math.nan)))
    mav = M.MAVLink(None, 1, 1)
    for msg_id in tm.BUILDERS:
        for msg in tm.build(msg_id, odd):
            msg.pack(mav)
    status = tm.sys_status(odd)
    assert status.load == 1000 and status.voltage_battery == 65534
