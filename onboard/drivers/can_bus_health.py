"""The CAN bus's own health as the interface reports it: error frames and ``bus.state``.

SocketCAN reports controller trouble as error frames (:mod:`onboard.protocols.can_error_frame`);
some other python-can interfaces (ixxat, etas, ...) report it through ``bus.state`` instead, where
``can.BusState.ERROR`` means the controller cannot take part (bus-off) and ``PASSIVE`` that it
only listens. :class:`BusHealthTracker` keeps the worst news until the interface says better:
a RESTARTED or error-active frame, a better ``bus.state``, or (for interfaces that announce no
recovery) a valid frame received after a bus-off. Not thread-safe: the drive client calls it
under its lock.
"""

from __future__ import annotations

from dataclasses import dataclass

import can
import can.interfaces

from onboard.protocols.can_error_frame import (
    BusState,
    ErrorReport,
    bus_state_of,
    decode_error_frame,
)

_FROM_PYTHON_CAN = {can.BusState.ACTIVE: BusState.ACTIVE, can.BusState.PASSIVE: BusState.PASSIVE,
                    can.BusState.ERROR: BusState.BUS_OFF}


@dataclass(frozen=True, slots=True)
class CanBusHealth:
    """The bus as the drive client last heard of it.

    ``interface``: python-can's ``channel_info`` (e.g. ``socketcan channel 'can0'``).
    ``bus_off_events``: transitions into bus-off. ``last_error``: the last error frame's classes
    (e.g. ``BUS_OFF``), None if none came. Error counters: None unless an error frame carried them.
    """

    interface: str
    state: BusState
    error_frames: int
    bus_off_events: int
    last_error: str | None
    tx_error_count: int | None
    rx_error_count: int | None

    @property
    def bus_off(self) -> bool:
        """The controller is off the bus: nothing is sent or received."""
        return self.state is BusState.BUS_OFF


def interface_name(bus: can.BusABC) -> str | None:
    """The python-can interface name ``bus`` was opened with (``socketcan``, ``virtual``,
    ``spherepilot_vcan``...), found from its class; None for a class no backend names."""
    cls = type(bus)
    for name, (module, class_name) in can.interfaces.BACKENDS.items():
        if cls.__name__ == class_name and cls.__module__.startswith(module):
            return name
    return None


def reports_state(bus: can.BusABC) -> bool:
    """True if ``bus`` implements ``state`` (BusABC's default always says ACTIVE)."""
    return type(bus).state is not can.BusABC.state


class BusHealthTracker:
    """Folds error frames and ``bus.state`` readings into one :class:`CanBusHealth`."""

    def __init__(self, interface: str) -> None:
        self.interface = interface
        self.state = BusState.ACTIVE
        self.error_frames = 0
        self.bus_off_events = 0
        self.last: ErrorReport | None = None

    def on_error_frame(self, arbitration_id: int, data: bytes | bytearray) -> None:
        """Account for one error frame (its data are never read as a drive's)."""
        report = decode_error_frame(arbitration_id, data)
        self.error_frames += 1
        self.last = report
        state = bus_state_of(report)
        if state is not None:
            self._set(state)

    def on_valid_frame(self) -> None:
        """A data frame came through: a bus-off without a RESTARTED frame is over."""
        if self.state is BusState.BUS_OFF:
            self.state = BusState.ACTIVE

    def on_python_can_state(self, state: can.BusState) -> None:
        """A reading of ``bus.state`` (only for interfaces that implement it)."""
        self._set(_FROM_PYTHON_CAN.get(state, BusState.ACTIVE))

    def _set(self, state: BusState) -> None:
        if state is BusState.BUS_OFF and self.state is not BusState.BUS_OFF:
            self.bus_off_events += 1
        self.state = state

    def health(self) -> CanBusHealth:
        """The immutable summary."""
        last = self.last
        return CanBusHealth(self.interface, self.state, self.error_frames, self.bus_off_events,
                            None if last is None else last.describe(),
                            None if last is None else last.tx_error_count,
                            None if last is None else last.rx_error_count)
