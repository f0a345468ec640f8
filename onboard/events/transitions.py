"""Why the vehicle leaves a mode or disarms: one STATUSTEXT per change, with a fixed prefix a
ground station picks out without guessing:

- ``Mode AUTO->HOLD: <cause>`` for every mode change (automatic or commanded),
- ``Disarmed: <cause>`` for every disarm.

The cause is ``commanded``, ``mission complete``, ``failsafe: <reason>``,
``EKF failsafe: <reason>``, ``controller failed (<error>)`` or ``service stopping``. An automatic
change is CRITICAL (failsafes) or INFO (a finished mission); a commanded one INFO.
"""

from __future__ import annotations

from dataclasses import dataclass

from onboard.mavlink.statustext import SEVERITY_INFO

SEVERITY_CRITICAL = 2
MODE_PREFIX = "Mode "
DISARM_PREFIX = "Disarmed: "


@dataclass(frozen=True, slots=True)
class Cause:
    """Why a mode change or disarm happens: the text after the prefix and its MAV_SEVERITY."""

    text: str
    severity: int


COMMANDED = Cause("commanded", SEVERITY_INFO)
MISSION_COMPLETE = Cause("mission complete", SEVERITY_INFO)
SERVICE_STOPPING = Cause("service stopping", SEVERITY_INFO)


def failsafe(reason: str) -> Cause:
    """A vehicle failsafe (``onboard.failsafes.checks``, drive loss, a watchdog's disarm
    request)."""
    return Cause(f"failsafe: {reason}", SEVERITY_CRITICAL)


def ekf_failsafe(reason: str) -> Cause:
    """The estimator failsafe (``onboard.failsafes.estimator``)."""
    return Cause(f"EKF failsafe: {reason}", SEVERITY_CRITICAL)


def controller_failed(error: str) -> Cause:
    """The controller raised: the motor stops."""
    return Cause(f"controller failed ({error})", SEVERITY_CRITICAL)


def mode_change_text(old_mode: str, new_mode: str, cause: Cause) -> str:
    """``Mode AUTO->HOLD: mission complete``."""
    return f"{MODE_PREFIX}{old_mode}->{new_mode}: {cause.text}"


def disarm_text(cause: Cause) -> str:
    """``Disarmed: failsafe: GCS heartbeat lost``."""
    return f"{DISARM_PREFIX}{cause.text}"
