"""The vehicle's reactions to its failsafes, once per tick while armed: the estimator failsafe
(HOLD, braking on the raw sensors), the vehicle's checks (:mod:`onboard.failsafes.checks`, the
GCS-loss failsafe among them), a lost drive (brake in HOLD, then disarm) and drive 0 leaving
closed loop; each turned into HOLD or a disarm with its STATUSTEXT and cause
(:mod:`onboard.events.transitions`).

The vehicle owns the modes and the arm state: it hands in ``hold(t_s, cause)`` and
``disarm(cause)``, called with its lock held.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import replace

from onboard.drivers import CanDriveClient
from onboard.drivers.drive_types import DriveSnapshot
from onboard.estimation import Estimate
from onboard.events import transitions
from onboard.failsafes.checks import Action, FailsafeEvent, Failsafes, VehicleHealth, safety_config
from onboard.failsafes.drive_axis_watch import DriveAxisWatch
from onboard.failsafes.drive_loss import DriveLossReaction, LateFrameWarner, Verdict
from onboard.failsafes.estimator import EstimatorFailsafe, RawSensors, ekf_failsafe_config
from onboard.params import ParamStore

log = logging.getLogger("spherepilot.vehicle")  # the vehicle's log, as before the move
_NO_VERDICT = Verdict.NONE  # a 3.11 Enum member read from its class costs ~0.15 us


class FailsafeReactions:
    """The failsafes of one vehicle and what they make it do."""

    def __init__(
        self,
        params: ParamStore,
        encoder_sign: float,
        drives: CanDriveClient,
        axis: DriveAxisWatch,
        *,
        statustext: Callable[[int, str], None],
        hold: Callable[[float, transitions.Cause], None],
        disarm: Callable[[transitions.Cause], None],
        wall_fn: Callable[[], float] = time.monotonic,
    ) -> None:
        self.failsafes = Failsafes(safety_config(params))
        self.ekf_failsafe = EstimatorFailsafe(ekf_failsafe_config(params),
                                              encoder_sign=encoder_sign)
        self._drives = drives
        self._axis = axis
        self._statustext = statustext
        self._hold = hold
        self._disarm = disarm
        self._wall_fn = wall_fn
        self._drive_loss = DriveLossReaction()
        self._late = LateFrameWarner()
        self._gcs_heard_at: float | None = None
        self._warned_inconsistent = False

    def configure(self, params: ParamStore) -> None:
        """The settings now in force in ``params`` (after a parameter change)."""
        self.failsafes.config = safety_config(params)
        self.ekf_failsafe.config = ekf_failsafe_config(params)

    def gcs_heartbeat(self, wall_time_s: float) -> None:
        """A GCS heartbeat arrived (the GCS-loss failsafe's clock)."""
        self._gcs_heard_at = wall_time_s

    def reset(self) -> None:
        """Disarmed: the estimator failsafe and the drive-loss reaction start again."""
        self.ekf_failsafe.reset()
        self._drive_loss.reset()

    def watch_estimator(self, t_s: float, estimate: Estimate, raw: RawSensors) -> None:
        """Engage the estimator failsafe when the estimate cannot be trusted (HOLD, braking on
        the raw sensors: :mod:`onboard.failsafes.estimator`)."""
        reason = self.ekf_failsafe.check(t_s, estimate, raw)
        if reason is None:
            return
        self._statustext(2, f"EKF failsafe: {reason}: braking")
        log.warning("estimator failsafe at %.3f s: %s", t_s, reason)
        self._hold(t_s, transitions.ekf_failsafe(reason))

    def brake_on_raw_sensors(
        self, t_s: float, dt_s: float, raw: RawSensors
    ) -> tuple[float, dict[str, float]]:
        """The estimator failsafe's torque; disarm once stopped, or at once without raw data."""
        fs = self.ekf_failsafe
        if not fs.raw_usable(t_s, raw):
            self._statustext(2, "EKF failsafe: no raw IMU: disarming")
            self._disarm(transitions.ekf_failsafe("no raw IMU"))
            return 0.0, {}
        torque, diagnostics = fs.step(t_s, dt_s, raw)
        if fs.stopped(t_s):
            self._statustext(2, "EKF failsafe: stopped: disarming")
            self._disarm(transitions.ekf_failsafe("stopped"))
            return 0.0, {}
        return torque, diagnostics

    def run(
        self,
        t_s: float,
        health: VehicleHealth,
        speed: float,
        lean: float,
        raw: RawSensors,
        snaps: list[DriveSnapshot],
        drive: DriveSnapshot | None,
        *,
        in_hold: bool,
    ) -> None:
        """The vehicle's failsafes; while the estimator failsafe brakes, they judge the raw
        speed and lean (the estimate is what failed). ``snaps`` are this tick's drive
        snapshots, ``drive`` drive 0's (None when it is not configured)."""
        if self.ekf_failsafe.engaged:
            health = replace(health, estimator_diverged=False)
            speed, lean = self.ekf_failsafe.raw_speed_m_s(raw), raw.phi_rad
        silence = None
        if self._gcs_heard_at is not None:
            silence = self._wall_fn() - self._gcs_heard_at
        if health.estimator_inconsistent and not self._warned_inconsistent:
            self._statustext(4, "EKF: sensors disagree with the model (flight, soft ground?)")
        self._warned_inconsistent = health.estimator_inconsistent
        event = self.failsafes.evaluate(health, speed, lean, silence, in_hold)
        late = self._late.update(t_s, sum([s.late_frames for s in snaps]),
                                 self._drives.config.encoder_late_s)
        if late is not None:
            self._statustext(4, late)
        if self._react_to_drive_loss(t_s, event, speed, in_hold):
            return
        left = self._axis.why_not_driving(drive) if drive is not None else None
        if left is not None:
            event = FailsafeEvent(Action.DISARM, left)
        if event is None:
            return
        if event.action is Action.DISARM:
            self._statustext(2, f"Failsafe: {event.reason}: disarming")
            self._disarm(transitions.failsafe(event.reason))
        else:
            self._statustext(3, f"Failsafe: {event.reason}: HOLD")
            self._hold(t_s, transitions.failsafe(event.reason))

    def _react_to_drive_loss(
        self, t_s: float, event: FailsafeEvent | None, speed: float, in_hold: bool
    ) -> bool:
        """A lost drive: brake in HOLD, then disarm (``onboard.failsafes.drive_loss``); True if
        this tick's event was handled here."""
        lost = event.reason if event is not None and event.action is Action.BRAKE else None
        verdict = self._drive_loss.update(t_s, lost, speed, self.failsafes.config)
        if verdict is _NO_VERDICT:  # every tick of a normal run
            return lost is not None
        if verdict is Verdict.BRAKE:
            self._statustext(2, f"Failsafe: {lost}: braking in HOLD")
            if not in_hold:
                self._hold(t_s, transitions.failsafe(str(lost)))
        elif verdict is Verdict.DISARM:
            braked_s = t_s - self._drive_loss.since_s
            after = f", braked {braked_s:.2f} s" if braked_s > 0.0 else ""
            self._statustext(2, f"Failsafe: {self._drive_loss.reason}{after}: disarming")
            self._disarm(transitions.failsafe(f"{self._drive_loss.reason}{after}"))
        elif verdict is Verdict.REGAINED:
            self._statustext(4, "Drives back: staying in HOLD")
        return lost is not None
