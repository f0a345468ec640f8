"""HOLD: brings the robot to rest at a limited deceleration and holds the position; the pendulum
reference is then the balance angle at zero speed (hanging)."""

from __future__ import annotations

from onboard.modes.base import Mode
from onboard.modes.reference import SpeedReference
from onboard.msgs import PlanarState, Reference


class HoldMode(Mode):
    name = "HOLD"
    number = 4

    def __init__(self, decel_m_s2: float = 2.0) -> None:
        self._reference = SpeedReference(accel_max_m_s2=decel_m_s2, ramp=True)

    def enter(self, now_s: float, state: PlanarState) -> None:
        self._reference.set_speed(0.0)
        self._reference.start(now_s, state.x_m, state.xd_m_s)

    def update(self, now_s: float, state: PlanarState) -> Reference:
        return self._reference.update(now_s)

    def shift(self, dx_m: float) -> None:
        self._reference.shift(dx_m)
