"""SocketCAN error frames (Linux ``include/uapi/linux/can/error.h``), decoded, never as data.

A controller reports bus trouble as an error frame: ``CAN_ERR_FLAG`` in the id (python-can:
``Message.is_error_frame``), the error classes in the id bits, details in 8 data bytes::

    id bits    0x001 TX_TIMEOUT  0x002 LOST_ARBITRATION  0x004 CONTROLLER (data[1])
               0x008 PROTOCOL (data[2], data[3])  0x010 TRANSCEIVER (data[4])  0x020 NO_ACK
               0x040 BUS_OFF  0x080 BUS_ERROR  0x100 RESTARTED  0x200 COUNTERS (data[6], data[7])
    data[1]    0x01 RX_OVERFLOW  0x02 TX_OVERFLOW  0x04 RX_WARNING  0x08 TX_WARNING
               0x10 RX_PASSIVE  0x20 TX_PASSIVE  0x40 ACTIVE (back to error-active)
    data[6/7]  transmit / receive error counters

:func:`bus_state_of` turns one report into the controller state it announces (or None).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum, IntFlag


class ErrorClass(IntFlag):
    """The error classes of an error frame's id."""

    NONE = 0
    TX_TIMEOUT = 0x001
    LOST_ARBITRATION = 0x002
    CONTROLLER = 0x004
    PROTOCOL = 0x008
    TRANSCEIVER = 0x010
    NO_ACK = 0x020
    BUS_OFF = 0x040
    BUS_ERROR = 0x080
    RESTARTED = 0x100
    COUNTERS = 0x200


class ControllerStatus(IntFlag):
    """``data[1]`` of a CONTROLLER error frame."""

    NONE = 0
    RX_OVERFLOW = 0x01
    TX_OVERFLOW = 0x02
    RX_WARNING = 0x04
    TX_WARNING = 0x08
    RX_PASSIVE = 0x10
    TX_PASSIVE = 0x20
    ACTIVE = 0x40


class BusState(Enum):
    """The CAN controller's fault-confinement state, worst last."""

    ACTIVE = "active"  # error-active: communicates normally
    WARNING = "warning"  # an error counter reached 96
    PASSIVE = "passive"  # an error counter reached 128: still communicates, slower to flag
    BUS_OFF = "bus_off"  # transmit counter past 255: the controller is off the bus


@dataclass(frozen=True, slots=True)
class ErrorReport:
    """One decoded error frame; counters None unless the frame carries them."""

    classes: ErrorClass
    controller: ControllerStatus
    tx_error_count: int | None
    rx_error_count: int | None

    def describe(self) -> str:
        """Short text, e.g. ``BUS_OFF`` or ``CONTROLLER(TX_PASSIVE)|NO_ACK``."""
        names = []
        for flag in ErrorClass:
            if flag and self.classes & flag:
                text = flag.name or hex(flag)
                if flag is ErrorClass.CONTROLLER and self.controller:
                    status = [s.name or "" for s in ControllerStatus if s and self.controller & s]
                    text += f"({'+'.join(status)})"
                names.append(text)
        return "|".join(names) or "UNSPECIFIED"


def decode_error_frame(arbitration_id: int, data: bytes | bytearray) -> ErrorReport:
    """The report of an error frame (``arbitration_id`` without the CAN_ERR_FLAG); missing
    data bytes read as 0. Never raises."""
    body = bytes(data[:8]).ljust(8, b"\0")
    classes = ErrorClass(arbitration_id & 0x3FF)
    controller = ControllerStatus(body[1] & 0x7F) if classes & ErrorClass.CONTROLLER \
        else ControllerStatus.NONE
    counted = bool(classes & ErrorClass.COUNTERS)
    return ErrorReport(classes, controller, body[6] if counted else None,
                       body[7] if counted else None)


def bus_state_of(report: ErrorReport) -> BusState | None:
    """The state an error frame announces (None: it announces none, e.g. a lone NO_ACK)."""
    if report.classes & ErrorClass.BUS_OFF:
        return BusState.BUS_OFF
    status = report.controller
    if status & (ControllerStatus.RX_PASSIVE | ControllerStatus.TX_PASSIVE):
        return BusState.PASSIVE
    if status & (ControllerStatus.RX_WARNING | ControllerStatus.TX_WARNING):
        return BusState.WARNING
    if report.classes & ErrorClass.RESTARTED or status & ControllerStatus.ACTIVE:
        return BusState.ACTIVE
    return None
