"""What the vehicle tells the modes and the ground station about RTK: position resets (the
estimate jumped onto the fix after a declared jump or a reacquisition) and the fix lost and
regained while the estimator runs.

A reset moves the position estimate; the active mode's reference moves with it (as ArduPilot's
position controller follows an EKF position reset), so the jump is not a tracking error.
"""

from __future__ import annotations

from onboard.estimation import EstimatorHealth

SEVERITY_WARNING, SEVERITY_NOTICE, SEVERITY_INFO = 4, 5, 6  # MAV_SEVERITY


class RtkEvents:
    """Compares each tick's estimator output with the previous tick's."""

    def __init__(self) -> None:
        self._shift_m = 0.0
        self._jump_resets = 0
        self._rtk_ok: bool | None = None

    def update(self, shift_m: float, health: EstimatorHealth
               ) -> tuple[float, list[tuple[int, str]]]:
        """``shift_m``: the estimator's ``position_shift_m``. Returns the position jump since
        the last call (m, 0.0 if none) and the STATUSTEXTs (severity, text) to send."""
        dx_m = shift_m - self._shift_m
        if (dx_m == 0.0 and health.rtk_jump_resets == self._jump_resets
                and (not health.initialised or health.rtk_ok == self._rtk_ok)):
            return 0.0, []  # nothing changed: every tick but a few
        texts: list[tuple[int, str]] = []
        self._shift_m = shift_m
        if dx_m != 0.0:
            kind = "jump" if health.rtk_jump_resets != self._jump_resets else "reacquired"
            texts.append((SEVERITY_WARNING, f"RTK: position reset by {dx_m:+.2f} m ({kind})"))
        self._jump_resets = health.rtk_jump_resets
        if health.initialised:
            if self._rtk_ok is not None and health.rtk_ok != self._rtk_ok:
                texts.append((SEVERITY_INFO, "RTK: fix regained") if health.rtk_ok else
                             (SEVERITY_WARNING, _why_no_rtk(health)))
            self._rtk_ok = health.rtk_ok
        return dx_m, texts


def _why_no_rtk(health: EstimatorHealth) -> str:
    if health.rtk_rejecting_s > 0.0:  # fixes arrive but fail the gate: a jump, or multipath
        return "RTK: fixes rejected, dead reckoning"
    return "RTK: fix lost, dead reckoning"
