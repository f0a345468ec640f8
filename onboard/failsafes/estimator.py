"""The estimator failsafe: an estimate that cannot be trusted while armed stops the robot on its
raw sensors, never a silent flight on a frozen estimate.

Triggers (any, while armed; parameters ``EKF_FS_*``):

- lockout: a sensor still delivering has had no sample accepted for longer than its bound
  (``EstimatorHealth.lockout``);
- a sustained inconsistency: ``EstimatorHealth.inconsistent`` for ``EKF_FS_INC_S``;
- the raw IMU pitch against the estimated ``phi`` beyond ``EKF_FS_PHI`` for ``EKF_FS_WIN``
  (the IMU pitch is a direct measurement of ``phi``: a filter that ignores it is lost), judged
  on samples at most ``COMPARE_MAX_AGE_S`` old;
- the estimate diverged (non-finite or too uncertain).

Reaction. ArduPilot's EKF failsafe lands a copter; a pendulum robot cannot cut its motor at
speed (zero torque lets the pendulum swing free, and the shell rolls on). So a fresh PID cascade
(:mod:`onboard.control.pid`, default gains) runs on the raw sensors: ``phi = s_i pitch``,
``phid = s_i rate`` from the IMU, the shell speed ``xd = R (s_e z' - phid)`` from the drive
encoder's rate ``z' = s_e (theta' + phid)``; it follows a speed reference ramped to zero at
``HOLD_DECEL`` (no position loop: the aim is to stop, not to return). Once the raw speed has
stayed below ``STOPPED_M_S`` for ``STOPPED_HOLD_S`` the vehicle disarms. Without an IMU sample
taken in the last ``RAW_IMU_MAX_AGE_S`` (nothing left to balance the pendulum on) it disarms at
once: nothing better exists.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from onboard.control.base import Controller
from onboard.control.registry import make_controller
from onboard.estimation import Estimate
from onboard.model import BYQ_GS, RobotParams
from onboard.modes.reference import SpeedReference
from onboard.msgs import PlanarState, Reference
from onboard.params import Param, ParamStore

STOPPED_M_S = 0.2
STOPPED_HOLD_S = 1.0
RAW_IMU_MAX_AGE_S = 0.25
COMPARE_MAX_AGE_S = 0.02
"""Only an IMU sample taken this recently is compared with the estimate now (a late reader's
old pitch during a 2 rad/s swing is tens of degrees off a good estimate)."""

EKF_FAILSAFE_PARAMS = (
    Param("EKF_FS_ENABLE", 1.0, 0.0, 1.0, "", "Estimator failsafe: 0 off, 1 brake to a stop on "
          "the raw sensors when the estimate cannot be trusted", integer=True),
    Param("EKF_FS_PHI", 10.0, 1.0, 90.0, "deg", "Raw IMU pitch against the estimated pendulum "
          "angle beyond which (for EKF_FS_WIN) the estimate is not trusted"),
    Param("EKF_FS_WIN", 0.1, 0.01, 2.0, "s", "How long the IMU may disagree with the estimate"),
    Param("EKF_FS_INC_S", 1.0, 0.1, 30.0, "s", "How long the estimator may be inconsistent "
          "while armed"),
)  # fmt: skip


class RawSensors(NamedTuple):
    """The latest raw samples, mounting signs applied (NaN where none yet). A NamedTuple:
    built every armed tick (a frozen dataclass costs twice as much)."""

    imu_t_s: float
    phi_rad: float
    phid_rad_s: float
    encoder_rate_rad_s: float
    """Drive 0's relative rate ``z' = s_e (theta' + phid)`` as read (rad/s)."""


@dataclass(frozen=True, slots=True)
class EkfFailsafeConfig:
    enabled: bool = True
    phi_disagree_rad: float = math.radians(10.0)
    phi_window_s: float = 0.1
    inconsistent_s: float = 1.0
    decel_m_s2: float = 2.0


def ekf_failsafe_config(store: ParamStore) -> EkfFailsafeConfig:
    """The settings now in force in ``store``."""
    return EkfFailsafeConfig(
        enabled=store.get("EKF_FS_ENABLE") >= 1.0,
        phi_disagree_rad=math.radians(store.get("EKF_FS_PHI")),
        phi_window_s=store.get("EKF_FS_WIN"),
        inconsistent_s=store.get("EKF_FS_INC_S"),
        decel_m_s2=store.get("HOLD_DECEL"),
    )


class EstimatorFailsafe:
    """Watches the estimate while armed; once triggered, brakes on the raw sensors."""

    def __init__(
        self, config: EkfFailsafeConfig, *, encoder_sign: float = 1.0,
        robot: RobotParams = BYQ_GS,
    ) -> None:  # fmt: skip
        self.config = config
        self._encoder_sign = encoder_sign
        self._radius_m = robot.radius_m
        self.reason: str | None = None
        """Why the failsafe is engaged (None: it is not)."""
        self.engaged_at_s: float | None = None
        self.triggers = 0
        self._disagree_since: float | None = None
        self._inconsistent_since: float | None = None
        self._brake: Controller | None = None
        self._reference = SpeedReference(accel_max_m_s2=config.decel_m_s2, ramp=True)
        self._x_m = 0.0
        self._t_s: float | None = None
        self._slow_since: float | None = None

    @property
    def engaged(self) -> bool:
        return self.reason is not None

    def reset(self) -> None:
        """Disarmed: disengage and forget the windows."""
        self.reason = self.engaged_at_s = None
        self._disagree_since = self._inconsistent_since = self._slow_since = None
        self._brake = None

    def check(self, t_s: float, estimate: Estimate, raw: RawSensors) -> str | None:
        """Account one armed tick; the reason if the failsafe engages now (at most 24
        characters: it goes into a STATUSTEXT), else None."""
        if self.engaged or not self.config.enabled:
            return None
        reason = self._distrust(t_s, estimate, raw)
        if reason is not None:
            self._engage(t_s, raw, reason)
        return reason

    def _distrust(self, t_s: float, estimate: Estimate, raw: RawSensors) -> str | None:
        c, h = self.config, estimate.health
        if h.diverged:
            return "diverged"
        if h.lockout:
            return f"{h.lockout} lockout"
        if h.inconsistent:
            since = self._inconsistent_since = self._inconsistent_since or t_s
            if t_s - since >= c.inconsistent_s:
                return f"inconsistent {t_s - since:.1f} s"
        else:
            self._inconsistent_since = None
        fresh = t_s - raw.imu_t_s <= COMPARE_MAX_AGE_S
        gap = abs(raw.phi_rad - estimate.phi_rad)
        if fresh and not gap <= c.phi_disagree_rad:  # NaN estimate: disagrees
            since = self._disagree_since = self._disagree_since or t_s
            if t_s - since >= c.phi_window_s:
                return f"IMU {math.degrees(gap):.0f} deg off"
        else:
            self._disagree_since = None
        return None

    def _engage(self, t_s: float, raw: RawSensors, reason: str) -> None:
        self.reason, self.engaged_at_s = reason, t_s
        self.triggers += 1
        self._brake = make_controller("pid")
        self._x_m, self._t_s, self._slow_since = 0.0, t_s, None
        ramp = self._reference
        ramp.accel_max_m_s2 = self.config.decel_m_s2  # HOLD_DECEL now
        ramp.set_speed(0.0)
        speed = self.raw_speed_m_s(raw)
        ramp.start(t_s, 0.0, speed if math.isfinite(speed) else 0.0)

    def raw_speed_m_s(self, raw: RawSensors) -> float:
        """``xd = R (s_e z' - phid)``: the shell's speed if it rolls (NaN without samples)."""
        return self._radius_m * (self._encoder_sign * raw.encoder_rate_rad_s - raw.phid_rad_s)

    def step(self, t_s: float, dt_s: float, raw: RawSensors) -> tuple[float, dict[str, float]]:
        """The braking torque now (N m) and diagnostics; call while engaged."""
        brake = self._brake
        speed = self.raw_speed_m_s(raw)
        if brake is None or t_s - raw.imu_t_s > RAW_IMU_MAX_AGE_S or not math.isfinite(speed):
            return 0.0, {"ekf_fs": 1.0, "raw_ok": 0.0}
        last = self._t_s if self._t_s is not None else t_s
        self._x_m += speed * max(0.0, t_s - last)
        self._t_s = t_s
        state = PlanarState(self._x_m, speed, raw.phi_rad, raw.phid_rad_s)
        ramp = self._reference.update(t_s)
        # speed only: the position is the integrated raw speed, worth no position loop
        reference = Reference(self._x_m, ramp.xd_m_s, ramp.xdd_m_s2)
        torque, diag = brake.step(state, reference, dt_s)
        if abs(speed) < STOPPED_M_S:
            self._slow_since = self._slow_since if self._slow_since is not None else t_s
        else:
            self._slow_since = None
        return torque, {**diag, "ekf_fs": 1.0, "raw_v": speed}

    def raw_usable(self, t_s: float, raw: RawSensors) -> bool:
        """A fresh IMU sample and a finite raw speed: the brake has something to act on."""
        return t_s - raw.imu_t_s <= RAW_IMU_MAX_AGE_S and math.isfinite(self.raw_speed_m_s(raw))

    def stopped(self, t_s: float) -> bool:
        """The raw speed has stayed below ``STOPPED_M_S`` for ``STOPPED_HOLD_S``."""
        return self._slow_since is not None and t_s - self._slow_since >= STOPPED_HOLD_S
