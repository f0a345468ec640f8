"""The loop's clocks behind one small interface: the wall clock (on the robot) and the
simulator's lockstep clock (one control period per torque command).

``next_tick()`` blocks until the next tick is due and returns its vehicle time in seconds
(``index * period``); ``None`` means the clock could not produce a tick in time (lockstep: the
simulator stopped answering), which the vehicle treats as a drive timeout.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import time
from collections.abc import Callable
from typing import Protocol

SPIN_S = 0.0002  # the last part of each wait is spent spinning: sleep() overshoots by ~0.1 ms
_MCL_CURRENT, _MCL_FUTURE = 1, 2


class Clock(Protocol):
    period_s: float
    overruns: int

    def next_tick(self) -> float | None:
        """Wait for the next tick; its vehicle time (s), or None if none came in time."""
        ...


class WallClock:
    """Deadline-based fixed rate on ``time.monotonic`` (no drift). A tick that starts more than
    one period late is an overrun: it is counted and the schedule restarts from now instead of
    firing a burst of catch-up ticks.

    ``wait_until(deadline_s)`` spends the wait (``IoPoller.wait_until``: reading the devices in
    this thread); None sleeps. The last ``SPIN_S`` before the deadline is spun either way."""

    def __init__(self, rate_hz: float, time_fn: Callable[[], float] = time.monotonic,
                 wait_until: Callable[[float], None] | None = None) -> None:
        self.period_s = 1.0 / rate_hz
        self.overruns = 0
        self._wait_until = wait_until
        self._time_fn = time_fn
        self._index = 0
        self._start = time_fn()
        self._deadline = self._start

    def next_tick(self) -> float | None:
        now = self._time_fn()
        if now - self._deadline > self.period_s:
            self.overruns += 1
            skipped = int((now - self._deadline) / self.period_s)
            self._index += skipped
            self._deadline += skipped * self.period_s
        remaining = self._deadline - now
        if remaining > SPIN_S:
            if self._wait_until is not None:
                self._wait_until(self._deadline - SPIN_S)
            else:
                time.sleep(remaining - SPIN_S)
        while self._time_fn() < self._deadline:
            pass
        t_s = self._index * self.period_s
        self._index += 1
        self._deadline += self.period_s
        return t_s


class LockstepClock:
    """The simulator advances one period per torque command and answers with the encoder
    frame of the new period; ``wait_fn(timeout_s) -> bool`` waits for that frame.

    ``lost_after_s`` None: the first unanswered wait loses the clock. Otherwise an unanswered
    wait is a period whose frames were lost on the bus (the simulator stepped all the same, as
    real time passes): the tick happens with stale data (counted in ``missed``; the drive's
    encoder timeout judges it) and the clock is lost only after ``lost_after_s`` of wall time
    without any answer. Without this, one lost frame pair deadlocked a lockstep run."""

    def __init__(
        self,
        rate_hz: float,
        wait_fn: Callable[[float], bool],
        timeout_s: float = 1.0,
        *,
        lost_after_s: float | None = None,
        time_fn: Callable[[], float] = time.monotonic,
    ) -> None:
        self.period_s = 1.0 / rate_hz
        self.overruns = 0
        self.missed = 0
        self._wait_fn = wait_fn
        self._timeout_s = timeout_s
        self._lost_after_s = lost_after_s
        self._time_fn = time_fn
        self._silent_since: float | None = None
        self._index = 0

    def next_tick(self) -> float | None:
        if self._index > 0 and not self._wait_fn(self._timeout_s):
            if not self._tick_anyway():
                return None
        else:
            self._silent_since = None
        t_s = self._index * self.period_s
        self._index += 1
        return t_s

    def _tick_anyway(self) -> bool:
        """An unanswered period: True to tick with stale data, False when the clock is lost."""
        if self._lost_after_s is None:
            return False
        now = self._time_fn()
        if self._silent_since is None:
            self._silent_since = now - self._timeout_s
        if now - self._silent_since >= self._lost_after_s:
            return False
        self.missed += 1
        return True


def try_realtime_scheduling(priority: int = 50) -> str:
    """Ask for SCHED_FIFO and locked memory; returns what was granted (for the log)."""
    granted = []
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        granted.append(f"SCHED_FIFO {priority}")
    except (AttributeError, PermissionError, OSError):
        granted.append("normal scheduling (SCHED_FIFO not permitted)")
    libc_name = ctypes.util.find_library("c")
    locked = False
    if libc_name:
        libc = ctypes.CDLL(libc_name, use_errno=True)
        locked = libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) == 0
    granted.append("memory locked" if locked else "memory not locked (mlockall not permitted)")
    return "; ".join(granted)
