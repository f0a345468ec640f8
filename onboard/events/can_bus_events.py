"""STATUSTEXTs for the CAN bus's state as its interface reports it (``CanBusHealth``).

One text per change of state, each under the 50 characters of a STATUSTEXT: bus-off is
CRITICAL (the drives are unreachable; the drive-loss failsafe brakes), error-passive a WARNING,
error-warning and the return to error-active NOTICEs.
"""

from __future__ import annotations

from onboard.drivers.can_bus_health import CanBusHealth
from onboard.protocols.can_error_frame import BusState

CRITICAL, WARNING, NOTICE = 2, 4, 5


class CanBusEvents:
    """Remembers the last state reported; :meth:`update` says what changed."""

    def __init__(self) -> None:
        self._state = BusState.ACTIVE

    def update(self, health: CanBusHealth) -> list[tuple[int, str]]:
        """``(severity, text)`` for a change since the last call (empty: no change)."""
        if health.state is self._state:
            return []
        before, self._state = self._state, health.state
        counters = ""
        if health.tx_error_count is not None:
            counters = f" (tx {health.tx_error_count} rx {health.rx_error_count})"
        if health.state is BusState.BUS_OFF:
            return [(CRITICAL, f"CAN bus-off: drives unreachable{counters}")]
        if health.state is BusState.PASSIVE:
            return [(WARNING, f"CAN error-passive{counters}")]
        if health.state is BusState.WARNING:
            return [(NOTICE, f"CAN error warning{counters}")]
        after = "after bus-off" if before is BusState.BUS_OFF else "again"
        return [(NOTICE, f"CAN bus error-active {after}")]
