"""SocketCAN error frames: classes, controller status, counters, the state they announce."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from onboard.protocols.can_error_frame import (
    BusState,
    ControllerStatus,
    ErrorClass,
    bus_state_of,
    decode_error_frame,
)


def test_given_a_bus_off_frame_then_it_announces_bus_off() -> None:
    report = decode_error_frame(0x040, bytes(8))
    assert report.classes == ErrorClass.BUS_OFF
    assert bus_state_of(report) is BusState.BUS_OFF
    assert report.describe() == "BUS_OFF"


def test_given_a_controller_frame_then_its_status_and_counters_are_read() -> None:
    report = decode_error_frame(0x004 | 0x200, bytes([0, 0x20, 0, 0, 0, 0, 130, 7]))
    assert report.controller == ControllerStatus.TX_PASSIVE
    assert (report.tx_error_count, report.rx_error_count) == (130, 7)
    assert bus_state_of(report) is BusState.PASSIVE
    assert report.describe() == "CONTROLLER(TX_PASSIVE)|COUNTERS"


def test_warning_restart_and_lone_errors() -> None:
    assert bus_state_of(decode_error_frame(0x004, bytes([0, 0x04]))) is BusState.WARNING
    assert bus_state_of(decode_error_frame(0x100, b"")) is BusState.ACTIVE
    assert bus_state_of(decode_error_frame(0x004, bytes([0, 0x40]))) is BusState.ACTIVE
    lone = decode_error_frame(0x020, b"")  # NO_ACK: nobody else on the bus
    assert bus_state_of(lone) is None and lone.tx_error_count is None


@given(st.integers(0, 0x1FFFFFFF), st.binary(max_size=64))
def test_any_id_and_data_decode_without_raising(arbitration_id: int, data: bytes) -> None:
    report = decode_error_frame(arbitration_id, data)
    assert isinstance(report.describe(), str)
    assert bus_state_of(report) in (None, *BusState)
