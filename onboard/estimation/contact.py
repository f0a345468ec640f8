"""Is the rolling model broken right now? Impacts and flight seen in the IMU's specific force.

The process model and the encoder model assume rolling contact (``x = R theta``, the pendulum
driven through the shell). Rolling on the floor, the specific force at the axle is
``|f| = sqrt(g^2 + xdd^2)``, within ~0.7 m/s^2 of ``g`` at the torque limit (simulated BYQ-GS,
0-4 m/s). An impact (a ramp's lip, a landing) gives tens of m/s^2; flight gives ``|f| ~ 0``
(free fall). Either breaks the rolling constraint, so while ``||f| - g|`` exceeds a threshold,
and for a hold time after, the estimator declares the contact *disturbed*: it inflates the
process noise of the states the rolling model no longer predicts and stops trusting the encoder
rate (PX4 EKF2's ground-effect / vibration-dependent inflation in spirit).
"""

from __future__ import annotations

import math

from onboard.model import GRAVITY_M_S2


class ContactMonitor:
    """Declares ``disturbed`` from ``||f| - g| > threshold_m_s2``, held ``hold_s`` after."""

    __slots__ = ("threshold_m_s2", "hold_s", "_until_s", "events", "_active")

    def __init__(self, threshold_m_s2: float, hold_s: float) -> None:
        self.threshold_m_s2 = threshold_m_s2
        self.hold_s = hold_s
        self._until_s = -math.inf
        self._active = False
        self.events = 0
        """Disturbed episodes begun (a counter: a change is an event)."""

    def reset(self) -> None:
        self._until_s = -math.inf
        self._active = False

    def observe(self, t_s: float, specific_force_m_s2: float) -> None:
        """Account one IMU specific-force magnitude measured at ``t_s`` (non-finite: ignored)."""
        if not math.isfinite(specific_force_m_s2) or not math.isfinite(t_s):
            return
        if abs(specific_force_m_s2 - GRAVITY_M_S2) > self.threshold_m_s2:
            self._until_s = max(self._until_s, t_s + self.hold_s)

    def disturbed(self, t_s: float) -> bool:
        """True while within ``hold_s`` of the last impact or flight sample."""
        active = t_s <= self._until_s
        if active and not self._active:
            self.events += 1
        self._active = active
        return active
