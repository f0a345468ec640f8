"""A sensor that keeps delivering but keeps failing its gate is never locked out for long.

Chi-square gating protects the state from outliers, but once the state itself is wrong (an
impact the model did not predict) every honest sample fails the gate and the filter would
ignore its sensors for ever. As ArduPilot EKF3 (innovation-check timeouts that reset the states
from the sensor) and PX4 EKF2 (per-sensor fusion timeouts and resets) do: a sensor rejected
without interruption for ``reset_s`` resets the states it measures.
"""

from __future__ import annotations


class RejectionTimer:
    """How long one stream's samples have been rejected without interruption."""

    __slots__ = ("reset_s", "since_s", "resets", "last_seen_s")

    def __init__(self, reset_s: float) -> None:
        self.reset_s = reset_s
        self.since_s: float | None = None
        self.resets = 0
        self.last_seen_s: float | None = None
        """Measurement time of the last sample gated (accepted or not)."""

    def seen(self, t_m: float) -> None:
        """A sample taken at ``t_m`` reached the gate (a late one, older than the state
        history, did not: lateness is the reader's fault, ``*_ok`` reports it)."""
        if self.last_seen_s is None or t_m > self.last_seen_s:
            self.last_seen_s = t_m

    def rejected(self, t_m: float) -> bool:
        """Account a rejection; True when the run of rejections calls for a reset now."""
        since = self.since_s
        if since is None:
            self.since_s = t_m
            return False
        return t_m - since >= self.reset_s

    def accepted(self) -> None:
        """Fused, or used for a reset: the run of rejections is over."""
        self.since_s = None

    def unaccepted_s(self, last_accepted_s: float | None) -> float:
        """How long the stream has delivered without an accepted sample (0 if not)."""
        seen = self.last_seen_s
        if seen is None or last_accepted_s is None:
            return 0.0
        return max(0.0, seen - last_accepted_s)
