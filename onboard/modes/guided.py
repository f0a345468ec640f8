"""GUIDED: follows speed setpoints from the ground station.

``DO_CHANGE_SPEED`` sets a speed that stays until changed; velocity setpoints
(``SET_POSITION_TARGET_LOCAL_NED``) must keep coming: after ``setpoint_timeout_s`` without one
the target falls back to zero (ArduPilot Rover's guided timeout). The reference shape is the
paper's step (``x_d = x0 + v t``) or an acceleration-limited ramp.
"""

from __future__ import annotations

from onboard.modes.base import Mode
from onboard.modes.reference import SpeedReference
from onboard.msgs import PlanarState, Reference


class GuidedMode(Mode):
    name = "GUIDED"
    number = 15

    def __init__(
        self, *, ramp: bool = True, accel_max_m_s2: float = 3.0, setpoint_timeout_s: float = 3.0
    ) -> None:
        self._reference = SpeedReference(accel_max_m_s2=accel_max_m_s2, ramp=ramp)
        self._timeout_s = setpoint_timeout_s
        self._stream_deadline_s: float | None = None

    def enter(self, now_s: float, state: PlanarState) -> None:
        self._reference.set_speed(0.0)
        self._stream_deadline_s = None
        self._reference.start(now_s, state.x_m, state.xd_m_s)

    def set_speed(self, speed_m_s: float) -> None:
        """A persistent speed setpoint (DO_CHANGE_SPEED)."""
        self._stream_deadline_s = None
        self._reference.set_speed(speed_m_s)

    def set_velocity(self, now_s: float, speed_m_s: float) -> None:
        """A streamed velocity setpoint; it expires unless renewed."""
        self._stream_deadline_s = now_s + self._timeout_s
        self._reference.set_speed(speed_m_s)

    @property
    def target_m_s(self) -> float:
        return self._reference.target_m_s

    def update(self, now_s: float, state: PlanarState) -> Reference:
        if self._stream_deadline_s is not None and now_s > self._stream_deadline_s:
            self._stream_deadline_s = None
            self._reference.set_speed(0.0)
        return self._reference.update(now_s)

    def shift(self, dx_m: float) -> None:
        self._reference.shift(dx_m)
