"""The speed-to-trajectory generator every mode drives: ``x_d``, ``xd_d``, ``xdd_d`` over time.

Two shapes (parameter ``GUID_REF``): "step" is the paper's ``x_d = x0 + v (t - t0)`` (the speed
reference jumps to the setpoint), "ramp" limits the reference acceleration to ``accel_max``.
"""

from __future__ import annotations

from onboard.msgs import Reference


class SpeedReference:
    """Integrates a speed setpoint into a position reference (forward axis, SI units)."""

    def __init__(self, *, accel_max_m_s2: float = 3.0, ramp: bool = False) -> None:
        self.accel_max_m_s2 = accel_max_m_s2
        self.ramp = ramp
        self._x_m = 0.0
        self._v_m_s = 0.0
        self._target_m_s = 0.0
        self._t_s: float | None = None

    def start(self, now_s: float, x_m: float, v_m_s: float) -> None:
        """Begin at the robot's position; a ramp starts from its speed, a step from the target."""
        self._t_s = now_s
        self._x_m = x_m
        self._v_m_s = v_m_s if self.ramp else self._target_m_s

    def set_speed(self, speed_m_s: float) -> None:
        """New speed setpoint (validated by the caller)."""
        self._target_m_s = speed_m_s
        if not self.ramp:
            self._v_m_s = speed_m_s

    @property
    def target_m_s(self) -> float:
        return self._target_m_s

    def shift(self, dx_m: float) -> None:
        """The position estimate jumped by ``dx_m``: move the reference with it."""
        self._x_m += dx_m

    def update(self, now_s: float) -> Reference:
        """The reference at ``now_s`` (call once per tick, time non-decreasing)."""
        if self._t_s is None:
            self._t_s = now_s
        dt = max(0.0, now_s - self._t_s)
        self._t_s = now_s
        accel = 0.0
        if self.ramp and self._v_m_s != self._target_m_s:
            dv = self._target_m_s - self._v_m_s
            step = self.accel_max_m_s2 * dt
            if abs(dv) <= step:
                accel = dv / dt if dt > 0.0 else 0.0
                self._v_m_s = self._target_m_s
            else:
                accel = self.accel_max_m_s2 if dv > 0.0 else -self.accel_max_m_s2
                self._v_m_s += accel * dt
        self._x_m += self._v_m_s * dt
        return Reference(self._x_m, self._v_m_s, accel)
