"""Arming checks, the vehicle's failsafes and setpoint limits: pure decisions
(``prearm_failures``, ``Failsafes.evaluate``, ``check_speed_setpoint``).

Link timeouts use wall-clock time (a link is real even when the vehicle runs in lockstep; the
GCS-loss failsafe is :mod:`onboard.failsafes.gcs_loss`); physics limits use the vehicle's state.
The loop's own stall is :mod:`onboard.failsafes.loop_watchdog`'s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from onboard.failsafes.gcs_loss import GCS_LOSS_PARAMS, GcsLossFailsafe
from onboard.params import Param, ParamStore


@dataclass(frozen=True, slots=True)
class SafetyConfig:
    """Limits and failsafe settings (parameters ``SPD_MAX``, ``LEAN_MAX``, ``FS_*``, ``ARM_*``)."""

    speed_max_m_s: float = 8.0
    lean_max_rad: float = math.radians(75.0)
    gcs_failsafe_enabled: bool = True
    gcs_timeout_s: float = 5.0
    rtk_fix_min: int = 4
    loop_stall_s: float = 0.2
    drive_timeout_s: float = 0.3
    encoder_timeout_s: float = 0.1
    drive_recover_s: float = 0.5
    brake_max_s: float = 3.0
    brake_stop_m_s: float = 0.1


SAFETY_PARAMS = (
    Param("SPD_MAX", 8.0, 0.1, 12.0, "m/s", "Speed limit: setpoints above it are refused and a "
          "faster robot is put in HOLD"),
    Param("LEAN_MAX", 75.0, 10.0, 120.0, "deg", "Pendulum angle beyond which the robot is put "
          "in HOLD"),
    *GCS_LOSS_PARAMS,
    Param("ARM_RTK_MIN", 4.0, 0.0, 5.0, "", "Lowest GGA fix quality that allows arming "
          "(4 RTK fixed, 5 float, 1 single, 0 none)", integer=True),
    # Device timeouts (vehicle time). The ODrive's own watchdog idles the motor 100 ms after
    # the last command; the host gives the drive's encoder stream the same 100 ms (50 frames
    # at 500 Hz) before calling it lost: 10 % random frame loss never loses 50 in a row.
    Param("FS_ENC_LATE", 0.01, 0.002, 0.1, "s", "An encoder estimate arriving this long after "
          "the previous one is late: counted and warned about, nothing else"),
    Param("FS_ENC_TIMEOUT", 0.1, 0.005, 0.5, "s", "No encoder estimate from a drive for this "
          "long: the drive is lost (brake in HOLD, then disarm)", reboot_required=True),
    Param("FS_HB_TIMEOUT", 0.35, 0.15, 2.0, "s", "No heartbeat from a drive for this long "
          "(ODrive: one per 100 ms): the drive is lost", reboot_required=True),
    Param("FS_DRV_RECOVER", 0.5, 0.0, 10.0, "s", "A lost drive counts as back only after "
          "this long healthy without a break (hysteresis)"),
    Param("FS_DRV_BRAKE", 3.0, 0.0, 20.0, "s", "A lost drive: brake in HOLD with the "
          "estimate for at most this long (or until below FS_BRAKE_STOP), then disarm"),
    Param("FS_BRAKE_STOP", 0.1, 0.0, 2.0, "m/s", "Braking after a lost drive ends in a "
          "disarm once the estimated speed is below this"),
    Param("FS_IMU_TIMEOUT", 0.05, 0.005, 1.0, "s", "No IMU sample for this long: the IMU is "
          "unhealthy (SYS_STATUS; the estimator has its own)", reboot_required=True),
    Param("FS_RTK_TIMEOUT", 0.5, 0.1, 5.0, "s", "No GGA for this long: the RTK receiver is "
          "unhealthy (SYS_STATUS; the estimator has its own)", reboot_required=True),
)


def safety_config(store: ParamStore) -> SafetyConfig:
    """The safety settings now in force in ``store``."""
    return SafetyConfig(
        speed_max_m_s=store.get("SPD_MAX"),
        lean_max_rad=math.radians(store.get("LEAN_MAX")),
        gcs_failsafe_enabled=store.get("FS_GCS_ENABLE") >= 1.0,
        gcs_timeout_s=store.get("FS_GCS_TIMEOUT"),
        rtk_fix_min=int(store.get("ARM_RTK_MIN")),
        encoder_timeout_s=store.get("FS_ENC_TIMEOUT"),
        drive_recover_s=store.get("FS_DRV_RECOVER"),
        brake_max_s=store.get("FS_DRV_BRAKE"),
        brake_stop_m_s=store.get("FS_BRAKE_STOP"),
    )


@dataclass(frozen=True, slots=True)
class VehicleHealth:
    """What the checks look at, gathered once per tick by the vehicle."""

    drives_found: tuple[bool, ...]
    drives_healthy: tuple[bool, ...]
    drive_errors: tuple[int, ...]
    estimator_ready: bool
    estimator_diverged: bool
    estimator_inconsistent: bool
    rtk_fix_quality: int
    loop_healthy: bool
    drives_silent: tuple[bool, ...] = ()
    """Per drive: unhealthy ONLY by a timeout (the drive may still take commands)."""
    can_bus_off: bool = False
    """The CAN controller is bus-off (DriveFault.BUS_OFF): no drive can be heard or judged."""


class Action(Enum):
    """What a failsafe asks the vehicle to do."""

    HOLD = "HOLD"
    BRAKE = "BRAKE"  # HOLD now, disarm once stopped (onboard.failsafes.drive_loss)
    DISARM = "DISARM"


@dataclass(frozen=True, slots=True)
class FailsafeEvent:
    action: Action
    reason: str


def prearm_failures(health: VehicleHealth, config: SafetyConfig) -> list[str]:
    """Every reason the vehicle may not arm now, as ArduPilot-style ``PreArm: ...`` texts."""
    failures = []
    if health.can_bus_off:  # every drive looks silent through a dead bus: say the cause once
        failures.append("PreArm: CAN bus off (check wiring, termination and bitrate)")
    for node, (found, healthy, errors) in enumerate(
        zip(health.drives_found, health.drives_healthy, health.drive_errors, strict=True)
    ):
        if health.can_bus_off:
            break
        if not found:
            failures.append(f"PreArm: drive {node} not responding")
        elif not healthy:
            failures.append(f"PreArm: drive {node} encoder or heartbeat timeout")
        elif errors:
            failures.append(f"PreArm: drive {node} reports error 0x{errors:08x}")
    if health.estimator_diverged:
        failures.append("PreArm: estimator diverged")
    elif health.estimator_inconsistent:
        failures.append("PreArm: sensors disagree with the model (check mounting signs)")
    elif not health.estimator_ready:
        failures.append("PreArm: estimator not ready")
    if health.rtk_fix_quality < config.rtk_fix_min:
        failures.append(
            f"PreArm: RTK fix quality {health.rtk_fix_quality} below {config.rtk_fix_min}"
        )
    if not health.loop_healthy:
        failures.append("PreArm: control loop overrunning")
    return failures


class Failsafes:
    """Decides, once per tick while armed, whether to HOLD or DISARM (latched per cause)."""

    def __init__(self, config: SafetyConfig) -> None:
        self.config = config
        self._gcs_loss = GcsLossFailsafe()

    def evaluate(
        self,
        health: VehicleHealth,
        speed_m_s: float,
        lean_rad: float,
        gcs_silence_s: float | None,
        in_hold: bool,
    ) -> FailsafeEvent | None:
        """The most severe failsafe due now, or None. ``gcs_silence_s`` is the wall time since
        the last GCS heartbeat (None: never heard one, which does not trigger)."""
        c = self.config
        brake = None
        if not (all(health.drives_found) and all(health.drives_healthy)):  # else: every tick
            silent = health.drives_silent or (False,) * len(health.drives_found)
            for node, (found, healthy, quiet) in enumerate(
                zip(health.drives_found, health.drives_healthy, silent, strict=True)
            ):
                if not (found and healthy):
                    if found and quiet:  # only silent: brake with what is still known
                        brake = brake or FailsafeEvent(Action.BRAKE, f"drive {node} lost")
                    else:
                        return FailsafeEvent(Action.DISARM, f"drive {node} fault")
        if health.estimator_diverged:
            return FailsafeEvent(Action.DISARM, "estimator diverged")
        if not (math.isfinite(speed_m_s) and math.isfinite(lean_rad)):
            return FailsafeEvent(Action.DISARM, "state not finite")
        if brake is not None:
            return brake
        if not in_hold and abs(speed_m_s) > c.speed_max_m_s:
            return FailsafeEvent(Action.HOLD, f"speed {abs(speed_m_s):.1f} m/s over SPD_MAX")
        if not in_hold and abs(lean_rad) > c.lean_max_rad:
            return FailsafeEvent(
                Action.HOLD, f"lean {math.degrees(abs(lean_rad)):.0f} deg over LEAN_MAX"
            )
        if c.gcs_failsafe_enabled and self._gcs_loss.due(gcs_silence_s, c.gcs_timeout_s, in_hold):
            return FailsafeEvent(Action.HOLD, GcsLossFailsafe.REASON)
        return None


def check_speed_setpoint(speed_m_s: float, config: SafetyConfig) -> str | None:
    """Why a speed setpoint is refused, or None if it is acceptable."""
    if not math.isfinite(speed_m_s):
        return "speed setpoint is not a finite number"
    if abs(speed_m_s) > config.speed_max_m_s:
        return f"speed {speed_m_s:g} m/s beyond SPD_MAX {config.speed_max_m_s:g} m/s"
    return None
