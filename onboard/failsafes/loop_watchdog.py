"""The loop watchdog: a thread independent of the control loop that stops the motor when the loop
itself stalls while armed (wall time: a hung loop has no vehicle time)."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable


class LoopWatchdog:
    """A thread independent of the loop: if ``kick`` is not called for ``stall_s`` of wall
    time while armed, ``on_stall`` runs once (it must stop the motor on its own)."""

    def __init__(
        self,
        stall_s: float,
        on_stall: Callable[[float], None],
        time_fn: Callable[[], float] = time.monotonic,
    ) -> None:
        self._stall_s = stall_s
        self._on_stall = on_stall
        self._time_fn = time_fn
        self._last_kick = time_fn()
        self._armed = False
        self._fired = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="loop-watchdog", daemon=True)

    def start(self) -> LoopWatchdog:
        self._thread.start()
        return self

    def kick(self, armed: bool) -> None:
        """Called by the loop every tick."""
        self._last_kick = self._time_fn()
        self._armed = armed
        if not armed:
            self._fired = False

    @property
    def fired(self) -> bool:
        return self._fired

    def check(self) -> bool:
        """One watchdog decision (the thread calls it; tests may too)."""
        silence = self._time_fn() - self._last_kick
        if self._armed and not self._fired and silence > self._stall_s:
            self._fired = True
            self._on_stall(silence)
            return True
        return False

    def _run(self) -> None:
        period = min(0.02, self._stall_s / 5.0)
        while not self._stop.wait(period):
            self.check()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)
