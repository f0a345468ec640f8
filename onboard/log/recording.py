"""Which control ticks the onboard log keeps: by default every armed tick, plus the
``WINDOW_S`` before each arm (held in memory and written at the arm) and after each disarm,
as ArduPilot logs while armed; ``LOG_DISARMED 1`` keeps every tick (idle too).

At 500 Hz an idle service would otherwise write the same ~14 MB a minute as a flying one.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence

from onboard.params import Param, ParamStore

WINDOW_S = 2.0  # kept before each arm and after each disarm
LOG_PARAMS = (
    Param("LOG_DISARMED", 0, 0, 1, "", "onboard log while disarmed: 0 only the 2 s around "
          "each arm and disarm, 1 every tick", integer=True),
)

Row = Sequence[float]


class ArmedRecording:
    """Passes rows to ``append`` while armed (or always, ``LOG_DISARMED`` 1); keeps the last
    ``window_rows`` disarmed rows for the next arm and writes ``window_rows`` after a disarm."""

    def __init__(self, append: Callable[[Row], None], params: ParamStore,
                 window_rows: int) -> None:
        self._append, self._params = append, params
        self._before: deque[Row] = deque(maxlen=max(0, window_rows))
        self._window_rows = window_rows
        self._after_disarm = 0  # rows still to write after the last disarm

    def row(self, row: Row, armed: bool) -> None:
        """One tick's row (the caller's list is kept as is: build a new one per tick)."""
        if armed:
            while self._before:
                self._append(self._before.popleft())
            self._after_disarm = self._window_rows
            self._append(row)
        elif self._after_disarm > 0 or self._params.get("LOG_DISARMED") >= 1.0:
            self._after_disarm = max(0, self._after_disarm - 1)
            self._before.clear()
            self._append(row)
        else:
            self._before.append(row)
