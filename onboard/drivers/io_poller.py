"""One selector over every device's file descriptor, read from the control loop's own thread.

On the wall clock the loop spends the rest of each period in :meth:`IoPoller.wait_until`
instead of ``time.sleep``: a CAN frame or serial bytes are read and stamped the moment they
arrive, by the thread that will consume them, so no reader thread has to win the interpreter
lock from the loop (a thread woken by the kernel waited up to ``sys.getswitchinterval()``, 5 ms,
plus the loop's tick for it: longer than the old 3-period drive timeout). :meth:`IoPoller.drain`
at the start of a tick takes whatever came during the last part of the wait.

Works with anything that has a ``fileno()`` that select() accepts: python-can's ``socketcan``
bus (a raw CAN socket), the simulator's ``spherepilot_vcan`` bus (a TCP socket), pyserial ports
on real serial devices and pseudo-terminals. A source without one is reported by :meth:`add`
(False) and keeps its own reader thread. A source whose read fails ``FAILURES_BEFORE_REST``
times in a row is rested for ``ERROR_BACKOFF_S`` (a dead device reports readable at once, again
and again: it must not spin the loop), then tried again. One failed read between good ones is
not rested: a loaded machine's pty can report readable and then have nothing to read, and a
0.1 s rest of the IMU was 0.25 s of vehicle time in lockstep at 2.5x real time, enough for the
estimator failsafe's "no raw IMU".
"""

from __future__ import annotations

import selectors
import time
from collections.abc import Callable
from typing import Protocol

ERROR_BACKOFF_S = 0.02
FAILURES_BEFORE_REST = 3


class Pollable(Protocol):
    """A device the poller reads: its descriptor and a non-blocking read of what is there."""

    def fileno(self) -> int: ...

    def read_ready(self) -> bool:
        """Read and handle what has arrived, without blocking; False if the read failed."""
        ...


class IoPoller:
    """The devices of one loop, read in that loop's thread (not thread-safe by design)."""

    def __init__(self, time_fn: Callable[[], float] = time.monotonic) -> None:
        self._time = time_fn
        self._selector = selectors.DefaultSelector()
        self._sources: list[Pollable] = []
        self._resting: dict[int, tuple[Pollable, float]] = {}
        self._failing: dict[int, int] = {}  # id(source) -> failed reads in a row
        self.reads = 0
        self.failures = 0

    def add(self, source: Pollable) -> bool:
        """Watch ``source``; False (not watched) if it has no usable descriptor."""
        try:
            fd = source.fileno()
            self._selector.register(fd, selectors.EVENT_READ, source)
        except (AttributeError, NotImplementedError, OSError, ValueError, TypeError):
            return False
        self._sources.append(source)
        return True

    @property
    def sources(self) -> int:
        return len(self._sources)

    def poll(self, timeout_s: float) -> int:
        """Wait at most ``timeout_s`` for any device, read the ready ones; how many were."""
        self._wake_rested()
        try:
            ready = self._selector.select(max(0.0, timeout_s))
        except (OSError, ValueError):  # a descriptor closed under us: rest them all briefly
            ready = []
            for source in list(self._sources):
                self._rest(source)
        for key, _events in ready:
            self._read(key.data)
        return len(ready)

    def drain(self) -> None:
        """Read every device once without waiting (the start of a tick)."""
        self.poll(0.0)

    def wait_until(self, deadline_s: float) -> None:
        """Read devices as their data comes until ``deadline_s`` (the poller's clock)."""
        while (left := deadline_s - self._time()) > 0.0:
            self.poll(left)

    def close(self) -> None:
        self._selector.close()

    def _read(self, source: Pollable) -> None:
        self.reads += 1
        try:
            ok = source.read_ready()
        except Exception:  # noqa: BLE001 - a driver must not kill the loop; rest it instead
            ok = False
        if ok:
            self._failing.pop(id(source), None)
            return
        self.failures += 1
        in_a_row = self._failing.get(id(source), 0) + 1
        if in_a_row < FAILURES_BEFORE_REST:
            self._failing[id(source)] = in_a_row
            return
        self._failing.pop(id(source), None)
        self._rest(source)

    def _rest(self, source: Pollable) -> None:
        try:
            fd = source.fileno()
            self._selector.unregister(fd)
        except (KeyError, OSError, ValueError):
            return
        self._resting[fd] = (source, self._time() + ERROR_BACKOFF_S)

    def _wake_rested(self) -> None:
        if not self._resting:
            return
        now = self._time()
        for fd, (source, until) in list(self._resting.items()):
            if now >= until:
                del self._resting[fd]
                try:
                    self._selector.register(source.fileno(), selectors.EVENT_READ, source)
                except (KeyError, OSError, ValueError):
                    self._resting[fd] = (source, now + ERROR_BACKOFF_S)
