"""When an RTK fix resets the position instead of being fused (ArduPilot EKF3 habits).

- Reacquisition: a good fix (sigma <= ``rtk_good_sigma_m``) more than ``outage_s`` after the
  previous good fix resets position, whatever its innovation (dead reckoning may have drifted
  beyond the gate; EKF3 ``ResetPosition`` after a GPS timeout).
- Declared jump: while fixes keep arriving, a jump is gated out; fixes rejected without
  interruption for ``jump_s`` (a good fix at the end) declare it and reset to RTK.
Outages are timed by fixes SEEN (rejected ones too), so a jump is never taken for an outage.
"""

from __future__ import annotations


class RtkSupervisor:
    """Outage and persistent-rejection timing; counts the resets it orders."""

    __slots__ = ("outage_s", "jump_s", "last_good_s", "rejecting_since_s",
                 "reacquire_resets", "jump_resets")  # fmt: skip

    def __init__(self, outage_s: float, jump_s: float) -> None:
        self.outage_s = outage_s
        self.jump_s = jump_s
        self.last_good_s: float | None = None
        self.rejecting_since_s: float | None = None
        self.reacquire_resets = 0
        self.jump_resets = 0

    def start(self, first_fix_s: float) -> None:
        """The state was initialised from a fix taken at ``first_fix_s``."""
        self.last_good_s = first_fix_s
        self.rejecting_since_s = None

    def reacquired(self, t_m: float, good: bool) -> bool:
        """Account a valid fix taken at ``t_m``; True if it ends an outage (reset with it)."""
        last = self.last_good_s
        if not good:
            return False
        if last is None or t_m > last:
            self.last_good_s = t_m
        return last is not None and t_m - last > self.outage_s

    def jumped(self, t_m: float, good: bool) -> bool:
        """Account a rejected fix; True if the rejections now declare a jump (reset with it)."""
        since = self.rejecting_since_s
        if since is None:
            self.rejecting_since_s = t_m
            return False
        return good and t_m - since >= self.jump_s

    def fused(self) -> None:
        """A fix was fused or reset the position: the rejection run is over."""
        self.rejecting_since_s = None

    def rejecting_s(self, now_s: float) -> float:
        """How long fixes have been rejected without interruption (0 if they are not)."""
        since = self.rejecting_since_s
        return 0.0 if since is None else max(0.0, now_s - since)
