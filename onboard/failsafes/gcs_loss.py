"""The GCS-loss failsafe: HOLD once the ground station's heartbeat has been silent for
``FS_GCS_TIMEOUT`` seconds of wall time (ArduPilot's FS_GCS_ENABLE), while armed and not already
in HOLD. It fires once per silence: a GCS heard again re-arms it. A GCS never heard does not
trigger it (a robot may run without one). :class:`~onboard.failsafes.checks.Failsafes` asks it
after the drive, estimator and limit checks.
"""

from __future__ import annotations

from onboard.params import Param

GCS_LOSS_PARAMS = (
    Param("FS_GCS_ENABLE", 1.0, 0.0, 1.0, "", "GCS failsafe: 0 off, 1 HOLD when the GCS "
          "heartbeat is lost", integer=True),
    Param("FS_GCS_TIMEOUT", 5.0, 1.0, 120.0, "s", "GCS heartbeat silence that triggers the "
          "GCS failsafe"),
)


class GcsLossFailsafe:
    """Latched per silence: due once when the silence exceeds the timeout."""

    REASON = "GCS heartbeat lost"

    def __init__(self) -> None:
        self._latched = False

    def due(self, silence_s: float | None, timeout_s: float, in_hold: bool) -> bool:
        """True when the failsafe fires now. ``silence_s`` is the wall time since the last GCS
        heartbeat (None: never heard one)."""
        if silence_s is None:
            return False
        if silence_s <= timeout_s:
            self._latched = False
            return False
        if self._latched or in_hold:
            return False
        self._latched = True
        return True
