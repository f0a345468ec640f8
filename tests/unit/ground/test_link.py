"""The ground station's MAVLink client against a scripted fake vehicle on loopback UDP."""

from __future__ import annotations

import hashlib
import time
from collections.abc import Callable
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ground.errors import NoReplyError, NoVehicleError, RefusedError
from ground.mavlink import commands
from ground.mavlink.link import Link, LinkOptions
from ground.mavlink.mission_client import MissionClient, MissionItem
from ground.mavlink.params_client import ParamClient

Factory = Callable[..., Any]


def connect(vehicle: Any, **options: Any) -> Link:
    options.setdefault("timeout_s", 2.0)
    return Link.connect(LinkOptions(master=f"udpin:127.0.0.1:{vehicle.gcs[1]}", **options))


def wait_until(condition: Callable[[], bool], link: Link, timeout_s: float = 2.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        link.pump(0.05)
    return condition()


# --- discovery and heartbeats ------------------------------------------------------------------
def test_given_gcs_and_gimbal_heartbeats_then_the_autopilot_is_the_vehicle(
    fake_vehicle: Factory,
) -> None:
    vehicle = fake_vehicle()
    vehicle.extra_heartbeats = [(200, 190, mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID),
                                (1, 154, mavlink2.MAV_TYPE_GIMBAL, mavlink2.MAV_AUTOPILOT_INVALID)]
    vehicle.start()
    with connect(vehicle) as link:
        v = link.vehicle
        assert (v.sysid, v.compid, v.type_name, v.autopilot_name) == (
            1, 1, "GROUND_ROVER", "GENERIC")
        assert not v.signed
        assert link.other_vehicles() == []


def test_given_two_vehicles_when_a_sysid_is_given_then_that_one_is_chosen(
    fake_vehicle: Factory,
) -> None:
    vehicle = fake_vehicle()
    vehicle.extra_heartbeats = [
        (2, 1, mavlink2.MAV_TYPE_GROUND_ROVER, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA)]
    vehicle.start()
    with connect(vehicle, sysid=2) as link:
        assert link.vehicle.sysid == 2
        assert wait_until(lambda: link.other_vehicles() == [1], link)


def test_given_silence_then_discovery_fails_within_the_timeout(fake_vehicle: Factory) -> None:
    vehicle = fake_vehicle()  # never started: nobody sends
    start = time.monotonic()
    with pytest.raises(NoVehicleError) as err:
        connect(vehicle, timeout_s=0.5)
    elapsed = time.monotonic() - start
    assert 0.45 < elapsed < 1.5
    message = err.value.message
    assert "\n" not in message
    assert f"no vehicle heartbeat on udpin:127.0.0.1:{vehicle.gcs[1]} within 0.5 s" in message
    assert "nothing received" in message


def test_given_a_link_then_it_sends_gcs_heartbeats_at_1_hz(fake_vehicle: Factory) -> None:
    vehicle = fake_vehicle().start()
    with connect(vehicle) as link:
        assert wait_until(lambda: len(vehicle.of_type("HEARTBEAT")) >= 2, link, 2.5)
    beats = vehicle.of_type("HEARTBEAT")
    assert all(b.type == mavlink2.MAV_TYPE_GCS and b.get_srcSystem() == 255
               and b.get_srcComponent() == 190 for b in beats)
    assert all(frame[0] == 0xFD for frame in vehicle.raw_frames)  # MAVLink 2 from the start


# --- commands --------------------------------------------------------------------------------
def test_given_decoy_acks_then_the_matching_ack_is_taken(fake_vehicle: Factory) -> None:
    vehicle = fake_vehicle()
    vehicle.decoy_acks = True
    vehicle.start()
    with connect(vehicle) as link:
        reply = link.command_long(mavlink2.MAV_CMD_DO_CHANGE_SPEED, (1.0, 2.0, -1.0))
    assert reply.accepted and reply.attempts == 1


def test_given_a_lost_command_then_it_is_resent_with_the_next_confirmation(
    fake_vehicle: Factory,
) -> None:
    vehicle = fake_vehicle()
    vehicle.drop_commands = 1
    vehicle.start()
    with connect(vehicle) as link:
        reply = link.command_long(mavlink2.MAV_CMD_DO_CHANGE_SPEED, (1.0, 2.0, -1.0))
    assert reply.accepted and reply.attempts == 2
    assert [c.confirmation for c in vehicle.of_type("COMMAND_LONG")] == [0, 1]


def test_given_no_ack_then_no_reply_error_after_the_timeout(fake_vehicle: Factory) -> None:
    vehicle = fake_vehicle()
    vehicle.answer_commands = False
    vehicle.start()
    with connect(vehicle, timeout_s=1.5) as link:
        start = time.monotonic()
        with pytest.raises(NoReplyError, match="no COMMAND_ACK for COMPONENT_ARM_DISARM"):
            commands.arm(link)
        assert time.monotonic() - start < 2.0
    assert len(vehicle.of_type("COMMAND_LONG")) == 2


def test_given_a_refused_arm_then_the_error_carries_the_prearm_text(
    fake_vehicle: Factory,
) -> None:
    vehicle = fake_vehicle()
    vehicle.arm_refusal = "PreArm: estimator not ready"
    vehicle.start()
    with connect(vehicle) as link, pytest.raises(RefusedError) as err:
        commands.arm(link)
    assert err.value.message == "arm refused: PreArm: estimator not ready"


def test_given_a_mode_name_then_it_is_resolved_for_the_vehicle_type(
    fake_vehicle: Factory,
) -> None:
    vehicle = fake_vehicle().start()
    with connect(vehicle) as link:
        _reply, number, label = commands.set_mode(link, commands.ModeRequest.parse("guided"))
    assert (number, label) == (15, "GUIDED")
    (cmd,) = vehicle.of_type("COMMAND_LONG")
    assert (cmd.command, cmd.param1, cmd.param2) == (mavlink2.MAV_CMD_DO_SET_MODE, 1.0, 15.0)


# --- parameters ------------------------------------------------------------------------------
def test_given_a_dropped_param_value_then_it_is_re_requested_by_index(
    fake_vehicle: Factory,
) -> None:
    vehicle = fake_vehicle()
    vehicle.drop_listing = {2}
    vehicle.start()
    with connect(vehicle) as link:
        values = ParamClient(link, gap_s=0.2).fetch_all()
    assert list(values) == list(vehicle.params)
    assert abs(values["FAI_K2"].value - 2.187) < 1e-6
    assert values["CTL_LONGNAME_16C"].value == 1.5  # 16 characters, no NUL on the wire
    assert [r.param_index for r in vehicle.of_type("PARAM_REQUEST_READ")] == [2]


def test_given_a_set_then_the_echo_is_checked(fake_vehicle: Factory) -> None:
    vehicle = fake_vehicle().start()
    with connect(vehicle) as link:
        client = ParamClient(link)
        assert abs(client.set("FAI_K1", 0.8).value - 0.8) < 1e-6
        with pytest.raises(RefusedError) as err:
            client.set("FAI_K1", -5.0)
        assert abs(client.get("FAI_K1").value - 0.8) < 1e-6
    assert err.value.message == ("FAI_K1 not set to -5 (it stays 0.8): PARAM_SET refused: "
                                 "FAI_K1: -5 outside [0, 10]")
    assert all(s.param_type == mavlink2.MAV_PARAM_TYPE_REAL32 for s in vehicle.of_type("PARAM_SET"))


def test_given_an_unknown_name_then_lookup_says_so_without_waiting_the_timeout(
    fake_vehicle: Factory,
) -> None:
    vehicle = fake_vehicle().start()
    with connect(vehicle, timeout_s=10.0) as link:
        start = time.monotonic()
        with pytest.raises(RefusedError, match="unknown parameter NOPE"):
            ParamClient(link).lookup("NOPE")
        assert time.monotonic() - start < 4.0


# --- missions --------------------------------------------------------------------------------
def test_given_a_lost_count_then_the_mission_still_uploads_and_downloads(
    fake_vehicle: Factory,
) -> None:
    vehicle = fake_vehicle()
    vehicle.ignore_counts = 1
    vehicle.start()
    items = [MissionItem(mavlink2.MAV_CMD_DO_CHANGE_SPEED, param1=1.0, param2=3.0, param3=-1.0),
             MissionItem(mavlink2.MAV_CMD_NAV_DELAY, param1=7.0, param2=-1.0, param3=-1.0,
                         param4=-1.0)]
    with connect(vehicle, timeout_s=3.0) as link:
        client = MissionClient(link, item_timeout_s=0.3)
        client.upload(items)
        assert client.download() == items
    assert len(vehicle.of_type("MISSION_COUNT")) == 2
    assert vehicle.of_type("MISSION_ACK")[-1].type == mavlink2.MAV_MISSION_ACCEPTED


# --- signing ---------------------------------------------------------------------------------
def test_given_a_key_then_what_we_send_is_signed_with_it(fake_vehicle: Factory) -> None:
    key = hashlib.sha256(b"spherepilot").digest()
    vehicle = fake_vehicle(key=key).start()
    with connect(vehicle, signing_key=key) as link:
        assert link.vehicle.signed
        reply = link.command_long(mavlink2.MAV_CMD_DO_CHANGE_SPEED, (1.0, 2.0, -1.0))
        assert reply.accepted
    frames = vehicle.raw_frames
    assert frames and all(f[2] & 0x01 for f in frames)  # the signed flag
    assert all(m.get_signed() for m in vehicle.received)  # checked with the key


def test_given_the_wrong_key_then_discovery_says_so(fake_vehicle: Factory) -> None:
    vehicle = fake_vehicle(key=hashlib.sha256(b"right").digest()).start()
    with pytest.raises(NoVehicleError, match="failed the signature check"):
        connect(vehicle, signing_key=hashlib.sha256(b"wrong").digest(), timeout_s=0.6)
