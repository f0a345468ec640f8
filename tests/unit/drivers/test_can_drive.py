"""CAN drive client against a fake ODrive on an in-process virtual CAN hub."""

from __future__ import annotations

import math
import struct
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import can
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from onboard.drivers.can_drive import CanDriveClient, open_can_bus
from onboard.drivers.drive_types import DriveClientConfig, DriveFault
from onboard.protocols import odrive_can as oc
from onboard.support.errors import CommandError, ConfigError, DeviceError

Wait = Callable[..., None]


def frame(msg: oc.Message, node_id: int) -> can.Message:
    arb, data = oc.encode(msg, node_id)
    return can.Message(arbitration_id=arb, data=data, is_extended_id=False)


def raw(arb: int, data: bytes, **kwargs: Any) -> can.Message:
    return can.Message(arbitration_id=arb, data=data, is_extended_id=False, **kwargs)


@pytest.fixture
def drive_bus(open_bus: Callable[[], can.BusABC]) -> can.BusABC:
    """The test's side of the bus: plays the drives, receives the commands."""
    return open_bus()


@pytest.fixture
def client(open_bus: Callable[[], can.BusABC], clock: Any) -> Iterator[CanDriveClient]:
    c = CanDriveClient(open_bus(), DriveClientConfig(nodes=(0, 1), torque_limit_nm=8.0,
                                                     encoder_timeout_s=0.006),
                       time_fn=clock).start()
    yield c
    c.close()


def recv_command(bus: can.BusABC) -> can.Message:
    msg = bus.recv(2.0)
    assert msg is not None, "no frame on the bus"
    return msg


def test_heartbeat_is_parsed(client: CanDriveClient, drive_bus: can.BusABC, clock: Any,
                             wait: Wait) -> None:
    # given a drive that reports closed loop with a trajectory done
    drive_bus.send(frame(oc.Heartbeat(0, oc.AxisState.CLOSED_LOOP_CONTROL,
                                      oc.ProcedureResult.SUCCESS, True), 1))
    # when it arrives
    wait(lambda: client.snapshot(1).heartbeat_frames == 1)
    # then the snapshot carries it, stamped with the injected clock
    s = client.snapshot(1)
    assert s.found and s.axis_state is oc.AxisState.CLOSED_LOOP_CONTROL
    assert s.axis_state_name == "CLOSED_LOOP_CONTROL"
    assert s.axis_error == 0 and s.trajectory_done
    assert s.procedure_result is oc.ProcedureResult.SUCCESS
    assert s.heartbeat_rx_time_s == clock.t_s
    assert not client.snapshot(0).found


def test_encoder_estimates_in_turns_and_radians(client: CanDriveClient, drive_bus: can.BusABC,
                                                clock: Any) -> None:
    drive_bus.send(frame(oc.GetEncoderEstimates(1.25, -0.5), 0))
    s = client.wait_for_encoder(0, timeout_s=2.0, after_frames=0)
    assert s is not None
    assert (s.pos_turns, s.vel_turns_s) == (1.25, -0.5)
    assert s.pos_rad == pytest.approx(2.5 * math.pi)
    assert s.vel_rad_s == pytest.approx(-math.pi)
    assert s.encoder_rx_time_s == clock.t_s and s.encoder_frames == 1
    assert s.encoder_bus_time_s is not None and s.encoder_bus_time_s > 0


def test_wait_for_encoder_times_out_and_never_misses(client: CanDriveClient,
                                                     drive_bus: can.BusABC) -> None:
    t0 = time.monotonic()
    assert client.wait_for_encoder(0, timeout_s=0.05) is None
    assert time.monotonic() - t0 >= 0.045
    # a frame that arrives before the wait starts is not missed when the count is passed
    before = client.snapshot(0).encoder_frames
    drive_bus.send(frame(oc.GetEncoderEstimates(0.5, 0.0), 0))
    time.sleep(0.1)
    s = client.wait_for_encoder(0, timeout_s=0.5, after_frames=before)
    assert s is not None and s.pos_turns == 0.5


def test_wait_for_encoder_wakes_on_next_frame(client: CanDriveClient,
                                              drive_bus: can.BusABC) -> None:
    timer = threading.Timer(0.05, lambda: drive_bus.send(frame(oc.GetEncoderEstimates(
        2.0, 1.0), 1)))
    timer.start()
    try:
        s = client.wait_for_encoder(1, timeout_s=2.0)
    finally:
        timer.join()
    assert s is not None and s.pos_turns == 2.0


def test_close_wakes_a_waiter(open_bus: Callable[[], can.BusABC]) -> None:
    c = CanDriveClient(open_bus()).start()
    out: list[object] = []
    t = threading.Thread(target=lambda: out.append(c.wait_for_encoder(0, timeout_s=5.0)))
    t.start()
    time.sleep(0.05)
    c.close()
    t.join(2.0)
    assert out == [None] and not t.is_alive()


def test_rates_from_receive_times(client: CanDriveClient, drive_bus: can.BusABC,
                                  clock: Any, wait: Wait) -> None:
    # given 11 encoder frames 2 ms apart and 3 heartbeats 100 ms apart (by the test clock)
    for i in range(11):
        drive_bus.send(frame(oc.GetEncoderEstimates(i * 0.01, 5.0), 0))
        wait(lambda i=i: client.snapshot(0).encoder_frames == i + 1)
        clock.advance(0.002)
    clock.advance(-0.002)
    assert client.snapshot(0).encoder_hz == pytest.approx(500.0)
    for i in range(3):
        drive_bus.send(frame(oc.Heartbeat(0, oc.AxisState.IDLE, 0, False), 0))
        wait(lambda i=i: client.snapshot(0).heartbeat_frames == i + 1)
        clock.advance(0.1)
    assert client.snapshot(0).heartbeat_hz == pytest.approx(10.0)
    # and a stream that stopped decays to 0 after the window
    clock.advance(1.5)
    assert client.snapshot(0).encoder_hz == 0.0


def test_timeouts_make_a_drive_unhealthy(client: CanDriveClient, drive_bus: can.BusABC,
                                         clock: Any, wait: Wait) -> None:
    # never heard from: both timeouts
    assert client.snapshot(0).faults == DriveFault.HEARTBEAT_TIMEOUT | DriveFault.ENCODER_TIMEOUT
    drive_bus.send(frame(oc.Heartbeat(0, oc.AxisState.IDLE, 0, False), 0))
    drive_bus.send(frame(oc.GetEncoderEstimates(0.0, 0.0), 0))
    wait(lambda: client.snapshot(0).encoder_frames == 1)
    assert client.snapshot(0).healthy
    clock.advance(0.0065)  # > 3 control periods without an encoder estimate
    assert client.snapshot(0).faults == DriveFault.ENCODER_TIMEOUT
    clock.advance(0.3)
    assert client.snapshot(0).faults == DriveFault.HEARTBEAT_TIMEOUT | DriveFault.ENCODER_TIMEOUT
    assert not client.snapshot(0).healthy


def test_axis_error_is_a_fault_with_names(client: CanDriveClient, drive_bus: can.BusABC,
                                          wait: Wait) -> None:
    bits = oc.AxisError.DC_BUS_UNDER_VOLTAGE | oc.AxisError.ESTOP_REQUESTED
    drive_bus.send(frame(oc.Heartbeat(int(bits), oc.AxisState.IDLE, 0, False), 0))
    wait(lambda: client.snapshot(0).heartbeat_frames == 1)
    s = client.snapshot(0)
    assert s.axis_error == bits and DriveFault.AXIS_ERROR in s.faults
    assert s.axis_error_names == ["DC_BUS_UNDER_VOLTAGE", "ESTOP_REQUESTED"]


def test_torque_frames_are_bit_exact_and_clamped(client: CanDriveClient,
                                                 drive_bus: can.BusABC) -> None:
    for node, asked, sent in ((0, 2.5, 2.5), (1, -1e-3, -1e-3), (0, 100.0, 8.0),
                              (1, -9.0, -8.0)):
        assert client.set_input_torque(node, asked)
        msg = recv_command(drive_bus)
        want_id, want_data = oc.encode(oc.SetInputTorque(sent), node)
        assert (msg.arbitration_id, bytes(msg.data), msg.dlc) == (want_id, want_data, 8)
        assert not msg.is_extended_id and not msg.is_remote_frame
    s0, s1 = client.snapshot(0), client.snapshot(1)
    assert (s0.torque_commands, s0.clamped_commands, s0.last_torque_nm) == (2, 1, 8.0)
    assert (s1.torque_commands, s1.clamped_commands, s1.last_torque_nm) == (2, 1, -8.0)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "1.0x"])
def test_non_finite_torque_is_refused(client: CanDriveClient, drive_bus: can.BusABC,
                                      bad: Any) -> None:
    with pytest.raises(CommandError, match="refused"):
        client.set_input_torque(0, bad)
    assert drive_bus.recv(0.1) is None
    assert client.snapshot(0).torque_commands == 0


def test_unconfigured_node_is_refused(client: CanDriveClient) -> None:
    with pytest.raises(CommandError, match="node 7 is not configured"):
        client.set_input_torque(7, 1.0)
    with pytest.raises(CommandError):
        client.snapshot(7)


def test_other_commands_are_bit_exact(client: CanDriveClient, drive_bus: can.BusABC) -> None:
    cases: list[tuple[Callable[[], bool], oc.Message, int]] = [
        (lambda: client.set_axis_state(0, oc.AxisState.CLOSED_LOOP_CONTROL),
         oc.SetAxisState(oc.AxisState.CLOSED_LOOP_CONTROL), 0),
        (lambda: client.set_controller_mode(1),
         oc.SetControllerMode(oc.ControlMode.TORQUE_CONTROL, oc.InputMode.PASSTHROUGH), 1),
        (lambda: client.clear_errors(0), oc.ClearErrors(False), 0),
        (lambda: client.estop(1), oc.Estop(), 1),
    ]
    for send, msg, node in cases:
        assert send()
        got = recv_command(drive_bus)
        assert (got.arbitration_id, bytes(got.data)) == oc.encode(msg, node)
        assert got.dlc == oc.dbc_length(msg.CMD_ID)


def test_bus_voltage_request_and_reply(client: CanDriveClient, drive_bus: can.BusABC,
                                       clock: Any, wait: Wait) -> None:
    assert client.request_bus_voltage(1)
    req = recv_command(drive_bus)
    assert req.is_remote_frame and req.dlc == 8
    assert (req.arbitration_id, req.dlc) == oc.encode_request(
        oc.CmdId.GET_BUS_VOLTAGE_CURRENT, 1)
    drive_bus.send(frame(oc.GetBusVoltageCurrent(24.5, 1.25), 1))
    wait(lambda: client.snapshot(1).bus_frames == 1)
    s = client.snapshot(1)
    assert (s.bus_voltage_v, s.bus_current_a, s.bus_rx_time_s) == (24.5, 1.25, clock.t_s)
    assert s.found


def test_malformed_and_unknown_frames_are_counted_not_raised(
        client: CanDriveClient, drive_bus: can.BusABC, wait: Wait) -> None:
    enc0 = oc.make_id(0, oc.CmdId.GET_ENCODER_ESTIMATES)
    nan_pos = struct.pack("<ff", math.nan, 0.0)
    bad = [
        raw(enc0, b"\x00\x00\x80\x3f"),  # encoder estimates too short
        raw(enc0, nan_pos),  # non-finite position
        raw(oc.make_id(1, oc.CmdId.HEARTBEAT), b"\x00\x01"),  # truncated heartbeat
        raw(oc.make_id(0, 0x1F), b"\x01\x02"),  # unknown command id
        can.Message(arbitration_id=0x1234567, data=b"\x01", is_extended_id=True),
        can.Message(arbitration_id=enc0, is_remote_frame=True, dlc=8,
                    is_extended_id=False),  # another host's request
        frame(oc.Heartbeat(0, oc.AxisState.IDLE, 0, False), 5),  # an unconfigured node
        frame(oc.SetInputTorque(1.0), 0),  # another host commanding node 0
        raw(oc.make_id(0, oc.CmdId.HEARTBEAT), b"\x00" * 4 + b"\x63\x00\x00\x00"),  # state 99
    ]
    for msg in bad:
        drive_bus.send(msg)
    drive_bus.send(frame(oc.GetEncoderEstimates(3.0, 0.0), 0))  # still decoded afterwards
    wait(lambda: client.snapshot(0).encoder_frames == 1)
    st = client.bus_stats()
    assert st.frames == len(bad) + 1
    assert st.malformed_frames == 3 and st.unknown_frames == 2 and st.ignored_frames == 3
    assert st.other_nodes == {5}
    assert client.snapshot(0).malformed_frames == 2 and client.snapshot(1).malformed_frames == 1
    s0 = client.snapshot(0)
    assert s0.pos_turns == 3.0 and s0.axis_state == 99 and s0.axis_state_name == "99"


def test_send_failure_is_counted_and_flagged(recording_bus: Any, clock: Any) -> None:
    c = CanDriveClient(recording_bus, time_fn=clock)
    recording_bus.send_error = can.CanOperationError("No buffer space available")
    assert c.set_input_torque(0, 1.0) is False
    s = c.snapshot(0)
    assert s.send_errors == 1 and DriveFault.SEND_FAILED in s.faults
    assert "No buffer space" in (c.bus_stats().last_error or "")
    recording_bus.send_error = None
    assert c.set_input_torque(0, 1.0)
    assert DriveFault.SEND_FAILED not in c.snapshot(0).faults


def test_receive_errors_do_not_kill_the_reader(recording_bus: Any, wait: Wait) -> None:
    recording_bus.recv_error = can.CanOperationError("hub lost")
    with CanDriveClient(recording_bus) as c:
        wait(lambda: c.bus_stats().receive_errors >= 2)
        assert c._thread is not None and c._thread.is_alive()
        assert "hub lost" in (c.bus_stats().last_error or "")


@settings(max_examples=200, deadline=None)
@given(st.floats(allow_nan=False, allow_infinity=False, width=64))
def test_any_finite_torque_goes_out_clamped_as_float32(torque: float) -> None:
    bus = _Sink()
    config = DriveClientConfig(nodes=(0,), torque_limit_nm=6.5)
    c = CanDriveClient(bus, config)  # type: ignore[arg-type]
    assert c.set_input_torque(0, torque)
    (msg,) = bus.sent
    decoded = oc.decode(msg.arbitration_id, msg.data)
    assert isinstance(decoded, oc.SetInputTorque)
    want = struct.unpack("<f", struct.pack("<f", min(max(torque, -6.5), 6.5)))[0]
    assert decoded.torque_nm == want and abs(decoded.torque_nm) <= 6.5


class _Sink:
    """The smallest bus a client can send on (never started)."""

    channel_info = "sink"

    def __init__(self) -> None:
        self.sent: list[can.Message] = []

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent.append(msg)


def test_fake_drive_end_to_end(open_bus: Callable[[], can.BusABC],
                               fake_drive: Callable[..., Any], wait: Wait) -> None:
    drive = fake_drive(node_id=0, encoder_period_s=0.002)
    with CanDriveClient(open_bus(), DriveClientConfig(nodes=(0,))) as c:
        wait(lambda: c.snapshot(0).heartbeat_frames >= 1 and c.snapshot(0).encoder_frames >= 20)
        c.request_bus_voltage(0)
        wait(lambda: c.snapshot(0).bus_voltage_v is not None)
        s = c.snapshot(0)
        assert s.bus_voltage_v == pytest.approx(24.8) and s.axis_state_name == "IDLE"
        assert 50.0 < s.encoder_hz < 600.0
        c.set_input_torque(0, 1.0)
        wait(lambda: any(m.arbitration_id == oc.make_id(0, oc.CmdId.SET_INPUT_TORQUE)
                         for m in drive.received))


def test_open_can_bus_failure_is_one_line() -> None:
    with pytest.raises(DeviceError) as info:
        open_can_bus("no_such_interface", "x")
    text = str(info.value)
    assert "CAN bus no_such_interface channel x cannot be opened" in text
    assert "\n" not in text


def test_config_validation_and_rate_helper() -> None:
    cfg = DriveClientConfig.for_rate((0, 1), rate_hz=250.0)
    assert cfg.encoder_timeout_s == pytest.approx(0.012) and cfg.nodes == (0, 1)
    for bad in ({"nodes": (0, 0)}, {"nodes": (64,)}, {"torque_limit_nm": math.nan},
                {"heartbeat_timeout_s": 0.0}):
        with pytest.raises(ConfigError):
            DriveClientConfig(**bad)  # type: ignore[arg-type]
