"""The drive client on a bus that reports its own timing and trouble: python-can's ``virtual``
bus (send-time timestamps) and error frames as SocketCAN delivers them."""

from __future__ import annotations

import itertools
import time
from collections.abc import Iterator

import can
import pytest

from onboard.drivers.can_bus_health import interface_name
from onboard.drivers.can_drive import CanDriveClient
from onboard.drivers.drive_types import DriveClientConfig, DriveFault
from onboard.protocols import odrive_can as oc
from onboard.protocols.can_error_frame import BusState

_CHANNELS = itertools.count()
ENCODER_ID = 0x009  # node 0 Get_Encoder_Estimates; as an error id: TX_TIMEOUT | PROTOCOL


def encoder(pos_turns: float, timestamp: float = 0.0) -> can.Message:
    arb, data = oc.encode(oc.GetEncoderEstimates(pos_turns, 0.0), 0)
    return can.Message(arbitration_id=arb, data=data, is_extended_id=False, timestamp=timestamp)


def error_frame(arb: int, data: bytes = bytes(8)) -> can.Message:
    return can.Message(arbitration_id=arb, data=data, is_error_frame=True, is_extended_id=False)


@pytest.fixture
def buses() -> Iterator[tuple[can.BusABC, can.BusABC]]:
    """Two ends of one python-can virtual bus (this process only)."""
    channel = f"drive-health-{next(_CHANNELS)}"
    a = can.Bus(interface="virtual", channel=channel)
    b = can.Bus(interface="virtual", channel=channel)
    yield a, b
    a.shutdown()
    b.shutdown()


def test_given_an_error_frame_with_a_drive_id_then_it_is_never_read_as_data(
        buses: tuple[can.BusABC, can.BusABC]) -> None:
    client = CanDriveClient(buses[0], DriveClientConfig(nodes=(0,)))
    client.on_message_received(encoder(1.0))
    arb, data = oc.encode(oc.GetEncoderEstimates(99.0, 5.0), 0)
    client.on_message_received(error_frame(ENCODER_ID, data))
    snap = client.snapshot(0)
    assert snap.pos_turns == 1.0 and snap.encoder_frames == 1
    assert client.bus_stats().error_frames == 1
    assert client.bus_health().state is BusState.ACTIVE


def test_given_bus_off_then_every_drive_reports_it_until_the_restart(
        buses: tuple[can.BusABC, can.BusABC]) -> None:
    client = CanDriveClient(buses[0], DriveClientConfig(nodes=(0, 1)))
    client.on_message_received(error_frame(0x040))
    assert client.bus_health().bus_off and client.bus_health().bus_off_events == 1
    assert all(s.faults & DriveFault.BUS_OFF for s in client.snapshots().values())
    client.on_message_received(error_frame(0x100))  # CAN_ERR_RESTARTED
    assert not client.snapshot(0).faults & DriveFault.BUS_OFF
    client.on_message_received(error_frame(0x040))
    client.on_message_received(encoder(2.0))  # no RESTARTED frame, but frames flow again
    assert client.bus_health().state is BusState.ACTIVE
    assert client.bus_health().bus_off_events == 2


def test_given_error_frames_on_the_bus_then_the_reader_counts_them(
        buses: tuple[can.BusABC, can.BusABC]) -> None:
    drive_side, host_side = buses
    with CanDriveClient(host_side, DriveClientConfig(nodes=(0,))) as client:
        drive_side.send(error_frame(0x004, bytes([0, 0x20, 0, 0, 0, 0, 0, 0])))
        drive_side.send(encoder(3.0))
        assert client.wait_for_encoder(0, timeout_s=3.0, after_frames=0) is not None
        health = client.bus_health()
    assert health.error_frames == 1 and health.state is BusState.PASSIVE
    assert health.last_error == "CONTROLLER(TX_PASSIVE)"


class _StatefulBus(can.BusABC):
    """A bus that reports ``state`` as ixxat or etas do."""

    def __init__(self) -> None:
        self.reported = can.BusState.ACTIVE
        super().__init__(channel="stateful")

    @property
    def state(self) -> can.BusState:
        return self.reported

    @state.setter
    def state(self, new_state: can.BusState) -> None:
        self.reported = new_state

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        pass

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return None, False


def test_given_an_interface_that_reports_state_then_a_poll_reads_bus_off() -> None:
    bus = _StatefulBus()
    client = CanDriveClient(bus, DriveClientConfig(nodes=(0,)))
    bus.reported = can.BusState.ERROR
    client.poll_bus_state()
    assert client.bus_health().bus_off
    bus.reported = can.BusState.ACTIVE
    client.poll_bus_state()
    assert client.bus_health().state is BusState.ACTIVE


def test_given_a_bus_without_state_then_polling_keeps_what_error_frames_said(
        buses: tuple[can.BusABC, can.BusABC]) -> None:
    client = CanDriveClient(buses[0], DriveClientConfig(nodes=(0,)))
    client.on_message_received(error_frame(0x040))
    client.poll_bus_state()  # BusABC.state would say ACTIVE: not asked
    assert client.bus_health().bus_off


def test_given_bus_timestamps_then_the_encoder_is_stamped_when_it_reached_the_bus(
        buses: tuple[can.BusABC, can.BusABC]) -> None:
    drive_side, host_side = buses
    client = CanDriveClient(host_side, DriveClientConfig(nodes=(0,)))
    drive_side.send(encoder(4.0))  # the virtual bus stamps it now (time.time())
    time.sleep(0.05)  # the frame waits in the queue, as in a socket buffer
    received_at = time.monotonic()
    assert client.read_ready()
    snap = client.snapshot(0)
    assert snap.pos_turns == 4.0 and snap.encoder_rx_time_s is not None
    assert snap.encoder_rx_time_s >= received_at
    assert snap.encoder_stamp_s is not None
    assert snap.encoder_stamp_s <= snap.encoder_rx_time_s - 0.05
    assert client.bus_stats().bus_stamped_frames == 1


def test_given_no_usable_bus_timestamp_then_the_reception_stamps_it(
        buses: tuple[can.BusABC, can.BusABC]) -> None:
    wall = [1000.0]
    client = CanDriveClient(buses[0], DriveClientConfig(nodes=(0,)), time_fn=lambda: 50.0,
                            bus_time_fn=lambda: wall[0])
    client.on_message_received(encoder(1.0, timestamp=999.996))
    assert client.snapshot(0).encoder_stamp_s == pytest.approx(49.996)
    client.on_message_received(encoder(1.0, timestamp=12.5))  # a device's own clock
    assert client.snapshot(0).encoder_stamp_s == 50.0
    client.on_message_received(encoder(1.0, timestamp=1000.2))  # in the future
    assert client.snapshot(0).encoder_stamp_s == 50.0
    lockstep = CanDriveClient(buses[0], DriveClientConfig(nodes=(0,)), time_fn=lambda: 7.0,
                              bus_time_fn=None)
    lockstep.on_message_received(encoder(1.0, timestamp=999.0))
    assert lockstep.snapshot(0).encoder_stamp_s == 7.0


def test_the_interface_is_named_from_the_bus(buses: tuple[can.BusABC, can.BusABC]) -> None:
    assert interface_name(buses[0]) == "virtual"
    assert interface_name(_StatefulBus()) is None
