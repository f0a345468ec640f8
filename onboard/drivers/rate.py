"""Message-rate estimate over a sliding window of receive times."""

from __future__ import annotations

from collections import deque

DEFAULT_WINDOW_S = 1.0
_MAX_EVENTS = 20_000  # bounds memory whatever the clock does


class RateEstimator:
    """Events per second over the last ``window_s`` seconds of receive times.

    ``rate_hz(now_s)`` is ``(n - 1) / (t_last - t_first)`` over the events within the window
    ending at ``now_s`` (exact for a regular stream, no bias from where the window starts), and
    0.0 with fewer than two events in the window, so a stream that stops decays to 0 within
    ``window_s``. Not thread-safe: the owning driver holds its lock.
    """

    __slots__ = ("_times", "window_s")

    def __init__(self, window_s: float = DEFAULT_WINDOW_S) -> None:
        if not window_s > 0.0:
            raise ValueError(f"rate window must be positive, not {window_s!r} s")
        self.window_s = window_s
        self._times: deque[float] = deque(maxlen=_MAX_EVENTS)

    def add(self, t_s: float) -> None:
        """Record one event received at ``t_s``."""
        times = self._times
        times.append(t_s)
        horizon = t_s - self.window_s
        while times[0] < horizon:
            times.popleft()

    def rate_hz(self, now_s: float) -> float:
        """Events per second in the window ending at ``now_s``."""
        times = self._times
        horizon = now_s - self.window_s
        while times and times[0] < horizon:
            times.popleft()
        if len(times) < 2:
            return 0.0
        span = times[-1] - times[0]
        return (len(times) - 1) / span if span > 0.0 else 0.0
