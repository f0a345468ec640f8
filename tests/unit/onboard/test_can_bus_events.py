"""STATUSTEXTs for the CAN bus state: one per change, each under 50 characters."""

from __future__ import annotations

from onboard.drivers.can_bus_health import CanBusHealth
from onboard.events.can_bus_events import CRITICAL, NOTICE, WARNING, CanBusEvents
from onboard.protocols.can_error_frame import BusState


def health(state: BusState, tx: int | None = None) -> CanBusHealth:
    return CanBusHealth("socketcan channel 'can0'", state, 1, 0, None, tx,
                        None if tx is None else 0)


def test_each_change_is_reported_once_in_a_statustext() -> None:
    events = CanBusEvents()
    assert events.update(health(BusState.ACTIVE)) == []
    seen = [events.update(health(s, 255)) for s in (BusState.WARNING, BusState.PASSIVE,
                                                    BusState.PASSIVE, BusState.BUS_OFF)]
    assert [len(s) for s in seen] == [1, 1, 0, 1]
    assert seen[0][0][0] == NOTICE and seen[1][0][0] == WARNING
    assert seen[3] == [(CRITICAL, "CAN bus-off: drives unreachable (tx 255 rx 0)")]
    assert events.update(health(BusState.ACTIVE)) == [(NOTICE,
                                                       "CAN bus error-active after bus-off")]
    assert all(len(text) <= 50 for s in seen for _, text in s)
