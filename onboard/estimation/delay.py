"""Ring buffer of past state estimates, for measurements that describe the past (RTK latency).

Each prediction pushes the posterior at the previous filter time. ``at(t)`` interpolates the
buffered estimate linearly between the two entries around ``t``. ``shift(delta)`` adds a
correction to every entry: the filter calls it after a delayed correction or a reset, so the
history stays consistent with what the filter now believes (a later fix is then not compared
against an estimate that misses an earlier fix's correction, nor against a pre-reset position).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


class StateHistory:
    """Fixed-capacity ring of ``(t_s, state)`` with non-decreasing times."""

    __slots__ = ("_t", "_x", "_n", "_head", "_cap")

    def __init__(self, capacity: int, dim: int) -> None:
        self._cap = capacity
        self._t = [math.nan] * capacity
        self._x = np.zeros((capacity, dim))
        self._n = 0
        self._head = 0  # next write index

    def clear(self) -> None:
        """Forget every entry."""
        self._n = 0
        self._head = 0

    def __len__(self) -> int:
        return self._n

    def push(self, t_s: float, state: Sequence[float]) -> None:
        """Append the estimate valid at ``t_s`` (overwrites the oldest when full)."""
        i = self._head
        self._t[i] = t_s
        self._x[i] = state
        self._head = (i + 1) % self._cap
        if self._n < self._cap:
            self._n += 1

    def oldest_s(self) -> float:
        """Time of the oldest entry (NaN when empty)."""
        if self._n == 0:
            return math.nan
        return self._t[(self._head - self._n) % self._cap]

    def at(self, t_s: float, now_s: float, now_state: Sequence[float]) -> list[float] | None:
        """The estimate at ``t_s``: linear interpolation between buffered entries (the newest
        bracket ends at ``(now_s, now_state)``); None when ``t_s`` is older than the buffer."""
        cap, times = self._cap, self._t
        right_t, right_i = now_s, -1
        i = self._head
        for _ in range(self._n):
            i = (i - 1) % cap
            left_t = times[i]
            if left_t <= t_s:
                left = self._x[i]
                right = now_state if right_i < 0 else self._x[right_i].tolist()
                span = right_t - left_t
                w = (t_s - left_t) / span if span > 0.0 else 0.0
                return [a + w * (b - a) for a, b in zip(left.tolist(), right, strict=True)]
            right_t, right_i = left_t, i
        return None

    def shift(self, delta: Sequence[float]) -> None:
        """Add ``delta`` to every buffered state."""
        if self._n:
            self._x += np.asarray(delta)
