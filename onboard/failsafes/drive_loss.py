"""The reaction to a lost drive: brake with what is still known, then disarm.

A drive is lost when its encoder estimates or heartbeats stop for their time-based timeout
(``FS_ENC_TIMEOUT``, ``FS_HB_TIMEOUT``) while nothing says it failed. Zero torque at speed lets
the pendulum swing free, so the vehicle first brakes in HOLD: the estimator goes on with the
model, the IMU and RTK, the torque commands keep going out (a drive that only went quiet still
takes them, and they keep its own 100 ms watchdog from idling it under us). The disarm comes once
the estimated speed is below ``FS_BRAKE_STOP`` or after ``FS_DRV_BRAKE`` seconds. A drive healthy
again for ``FS_DRV_RECOVER`` seconds without a break ends the reaction armed, in HOLD (hysteresis:
one good frame between silences is not a recovery). Pure: no clock, no device.
"""

from __future__ import annotations

import math
from enum import Enum

from onboard.failsafes.checks import SafetyConfig


class Verdict(Enum):
    NONE = "none"
    BRAKE = "brake"  # the loss begins: switch to HOLD
    DISARM = "disarm"  # braked (or out of time): disarm now
    REGAINED = "regained"  # the drive is back: stay armed in HOLD


_NONE = Verdict.NONE  # a 3.11 Enum member read from its class costs ~0.15 us (every tick)


class DriveLossReaction:
    """Per-tick state of the reaction (``update`` once per tick while armed)."""

    def __init__(self) -> None:
        self.reason: str | None = None
        self.since_s = 0.0
        self._healthy_since: float | None = None
        self.losses = 0

    @property
    def active(self) -> bool:
        return self.reason is not None

    def reset(self) -> None:
        """Disarmed: nothing to react to any more."""
        self.reason, self._healthy_since = None, None

    def update(self, t_s: float, lost: str | None, speed_m_s: float,
               config: SafetyConfig) -> Verdict:
        """``lost``: why a drive is lost now (None: every drive healthy)."""
        if self.reason is None and lost is None:  # every tick of a normal run
            return _NONE
        slow = math.isfinite(speed_m_s) and abs(speed_m_s) < config.brake_stop_m_s
        if self.reason is None:
            self.reason, self.since_s, self._healthy_since = lost, t_s, None
            self.losses += 1
            # standing still, or no speed estimate to brake with: nothing better than a disarm
            return Verdict.DISARM if slow or not math.isfinite(speed_m_s) else Verdict.BRAKE
        if lost is None:
            if self._healthy_since is None:
                self._healthy_since = t_s
            if t_s - self._healthy_since >= config.drive_recover_s:
                self.reset()
                return Verdict.REGAINED
        else:
            self._healthy_since = None
        if lost is not None and (slow or t_s - self.since_s >= config.brake_max_s):
            return Verdict.DISARM
        if lost is None and t_s - self.since_s >= config.brake_max_s + config.drive_recover_s:
            return Verdict.DISARM  # flapping for longer than a brake and a recovery: give up
        return Verdict.NONE


class LateFrameWarner:
    """A STATUSTEXT when late encoder frames were counted, at most once per ``every_s``."""

    def __init__(self, every_s: float = 10.0) -> None:
        self.every_s = every_s
        self._reported = 0
        self._at = -math.inf

    def update(self, t_s: float, late_frames: int, late_s: float) -> str | None:
        if late_frames <= self._reported or t_s - self._at < self.every_s:
            return None
        text = (f"CAN: {late_frames - self._reported} encoder frames late "
                f">{late_s * 1e3:.0f}ms ({late_frames} total)")  # <= 50 characters
        self._reported, self._at = late_frames, t_s
        return text
