"""Estimator parameters (SI units): process noise, sensor noise, gates, timeouts, resets.

Noise densities are power spectral densities of continuous white noise (``q_*``); a sensor's
``*_sigma_*`` is the 1-sigma of one sample. Defaults are tuned on the simulated BYQ-GS (hsmc,
``x_d = 3 t``, flat floor) with the sensor models of the brief: encoder 16384 counts/turn, IMU
pitch 0.25 deg and gyro 0.01 deg/s/sqrt(Hz) + small bias, RTK 8 mm at 20 Hz, 25 ms latency.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from onboard.model import BYQ_GS, RobotParams
from onboard.params import Param, ParamStore


@dataclass(frozen=True, slots=True)
class EstimatorParams:
    """Everything :class:`~onboard.estimation.kalman.PlanarEstimator` is configured by."""

    robot: RobotParams = field(default=BYQ_GS)
    """Nominal model parameters (process model ``qdd = f + g tau``, radius ``R``)."""
    gravity_factor: float = 1.0
    """Nominal model gravity factor (1 correct, 2 as printed in eq. 1)."""

    # --- process noise (continuous PSDs) -----------------------------------------------------
    q_accel_m2_s3: float = 1.0e-3
    """White acceleration noise on the ``xd`` row (model error), (m/s^2)^2/Hz."""
    q_ang_accel_rad2_s3: float = 1.0e-2
    """White angular-acceleration noise on the ``phid`` row, (rad/s^2)^2/Hz."""
    q_torque_nm2_s: float = 1.0e-3
    """White torque error (motor lag, ripple) entering both rows through ``g``, (N m)^2/Hz."""
    torque_error_fraction: float = 0.1
    """Relative error ``k`` of the model's torque response (masses and inertias +-10 %): the
    torque noise PSD grows by ``(k tau)^2 T``, an error of ``k tau`` held for ``T``. Without
    it a hard acceleration's model error went into the IMU pitch error ``c`` (3 deg)."""
    torque_error_time_s: float = 1.0
    """``T`` above: how long such an error persists (s)."""
    q_disturbance_m2_s5: float = 0.05
    """Random walk of the disturbance acceleration ``d``, (m/s^2)^2/s."""
    q_encoder_offset_rad2_s: float = 1.0e-8
    """Random walk of the encoder offset ``b`` alone (encoder/gear creep), rad^2/s."""
    odometry_slip_fraction: float = 0.002
    """Rolling-odometry drift ``k`` (slip, effective radius): position drifts against the
    encoder as a random walk of PSD ``(k |xd|)^2`` m^2/s, i.e. by ``k`` times the distance rolled
    in 1 s after 1 s (1.3 cm after 5 s at 3 m/s)."""

    # --- sensors -----------------------------------------------------------------------------
    encoder_sign: float = 1.0
    """Mounting sign ``s`` of the drive encoder: ``z = s (theta + phi) + b``."""
    encoder_angle_sigma_rad: float = 1.5e-4
    """Encoder angle noise (16384 counts/turn: quantum/sqrt(12) = 1.1e-4 rad, plus margin)."""
    encoder_rate_sigma_rad_s: float = 0.05
    """Encoder velocity-estimate noise."""
    encoder_time_jitter_s: float = 0.0
    """1-sigma of an encoder sample's time stamp: the angle's noise grows by ``rate x jitter``
    (0 when the time is exact, as in lockstep; on the wall clock a frame's reception time
    jitters by a fraction of a millisecond: 0.1 ms at 18 rad/s is 12 times the angle's noise)."""
    imu_pitch_sigma_rad: float = math.radians(0.25)
    """IMU pitch white noise (vibration, a noisier AHRS than the data sheet's); the slow error
    is ``c``. Its value hardly matters on the desk (0.05-0.25 deg: t_r within 0.1 s)."""
    imu_pitch_bias_sigma_rad: float = math.radians(0.25)
    """Steady 1-sigma of the IMU's wandering pitch error ``c`` (MTi-300: 0.2-0.25 deg dynamic
    roll/pitch accuracy)."""
    imu_pitch_bias_tau_s: float = 60.0
    """Correlation time of ``c`` (Gauss-Markov: ``c' = -c/tau + w``). Longer than the emulated
    MTi's 20 s: averaging the torque balance longer beat 20 s on the desk (docs/estimation)."""
    imu_rate_sigma_rad_s: float = math.radians(0.2)
    """Gyro rate noise incl. unestimated bias (0.01 deg/s/sqrt(Hz) over 200 Hz + bias)."""
    rtk_speed_sigma_m_s: float = 0.03
    """RTK forward-speed noise."""
    rtk_sigma_floor_m: float = 0.005
    """Smallest RTK position sigma believed (receivers are optimistic)."""
    rtk_good_sigma_m: float = 0.05
    """A fix at most this uncertain may reset position (reacquisition, jump)."""
    rtk_max_sigma_m: float = 10.0
    """A fix reporting a larger sigma is refused as invalid."""

    # --- timing ------------------------------------------------------------------------------
    fresh_window_s: float = 0.010
    """Measurements at most this old are referred to now by first-order extrapolation; older
    ones (RTK latency) are referred to the buffered past estimate."""
    max_future_s: float = 0.005
    """A measurement stamped later than the filter time by more than this is ignored."""
    history_samples: int = 256
    """Length of the state history ring buffer (0.5 s at 500 Hz)."""
    max_predict_step_s: float = 0.005
    """Longer prediction intervals are split into substeps of at most this."""
    max_predict_gap_s: float = 1.0
    """A longer gap between predictions (loop stall) is propagated over this much only (and
    counted in ``invalid_inputs``); the time still jumps to the new one."""
    jacobian_period: int = 8
    """Process Jacobian ``df/dq`` refreshed every this many predictions (torque terms each)."""

    # --- gating and statistics ---------------------------------------------------------------
    encoder_gate_prob: float = 0.9999
    """Chi-square gate probability for encoder innovations (dof 1 or 2)."""
    imu_gate_prob: float = 0.999
    """Chi-square gate probability for IMU innovations."""
    rtk_gate_prob: float = 0.999
    """Chi-square gate probability for RTK position (dof 1) and speed (dof 1) separately."""
    nis_recent_samples: float = 2500.0
    """Time constant (samples) of the exponentially weighted recent NIS per sensor: 5 s at
    500 Hz, so that divergence means a SUSTAINED inconsistency (as EKF3's innovation checks),
    not the 0.25 s of model error while the robot flies over a ramp (full-stack runs on the
    paper course disarmed at D1 with 0.4 s)."""
    nis_cap_factor: float = 10.0
    """A NIS sample enters the recent average capped at this times the gate."""
    diverged_nis_per_dof: float = 20.0
    """Recent NIS / dof of the IMU or encoder above this flags divergence."""
    diverged_sigma_phi_rad: float = 0.5
    """A ``phi`` sigma above this flags divergence."""
    diverged_sigma_xd_m_s: float = 5.0
    """An ``xd`` sigma above this flags divergence."""

    # --- broken rolling contact (impacts, flight: :mod:`.contact`) ----------------------------
    disturbed_specific_force_m_s2: float = 2.5
    """``||f| - g|`` of the IMU's specific force above this declares the contact disturbed
    (rolling stays within 0.7 m/s^2 of g; impacts give tens, flight ~ -g)."""
    disturbed_hold_s: float = 0.2
    """The contact stays disturbed this long after the last such sample (bounces, settling)."""
    q_accel_disturbed_m2_s3: float = 5.0
    """``xd``-row acceleration PSD while disturbed (impacts change the speed), (m/s^2)^2/Hz."""
    q_ang_accel_disturbed_rad2_s3: float = 200.0
    """``phid``-row PSD while disturbed (the impact swings the pendulum), (rad/s^2)^2/Hz."""
    q_encoder_offset_disturbed_rad2_s: float = 10.0
    """Encoder-offset random walk while disturbed (the shell spins free in flight, slips on
    landing: ``x = R theta`` no longer holds), rad^2/s."""
    q_slip_disturbed_m2_s: float = 0.05
    """Position random walk against the odometry while disturbed, m^2/s."""
    disturbed_imu_gate_scale: float = 25.0
    """The IMU's chi-square bound is this many times wider while disturbed (an impact steps
    ``phid`` by metres per second in milliseconds; the IMU is the one sensor that sees it)."""
    accel_fresh_s: float = 0.02
    """While disturbed, the IMU's forward acceleration drives ``xd`` if at most this old."""

    # --- resets ------------------------------------------------------------------------------
    rtk_outage_reset_s: float = 2.0
    """After no good fix for longer than this, the next good fix resets position."""
    rtk_jump_reset_s: float = 0.9
    """Consecutive RTK position rejections for longer than this: declare a jump, reset to RTK
    (a fix is never unaccepted for over 1 s: EKF3 resets to GPS after its innovation timeout)."""
    imu_reset_s: float = 0.05
    """IMU samples rejected without interruption this long reset ``phi`` and ``phid`` from the
    IMU (:mod:`.lockout`): the pitch is a direct measurement of ``phi``."""
    imu_reset_max_age_s: float = 0.05
    """An IMU sample older than this (a late reader) resets nothing: referred to now by its
    rate only, a stale pitch would move ``phi`` to the past."""
    encoder_reset_s: float = 0.1
    """Encoder samples rejected without interruption this long re-anchor the encoder offset
    (slip or flight broke ``x = R theta``)."""

    # --- health ------------------------------------------------------------------------------
    imu_lockout_s: float = 0.25
    encoder_lockout_s: float = 0.25
    rtk_lockout_s: float = 1.0
    """``lockout`` is raised when a sensor still delivering has had no sample accepted for
    longer than this (the resets above make it a sign of a fault, not of an impact)."""
    encoder_timeout_s: float = 0.05
    imu_timeout_s: float = 0.05
    rtk_timeout_s: float = 0.5
    """A sensor is ok while its last accepted sample is at most this old."""
    ready_sigma_x_m: float = 0.05
    ready_sigma_xd_m_s: float = 0.1
    ready_sigma_phi_rad: float = math.radians(2.0)
    ready_sigma_d_m_s2: float = 0.5
    """``ready`` once every listed sigma is below its threshold (and the encoder calibrated)."""

    # --- initialisation ----------------------------------------------------------------------
    init_sigma_xd_m_s: float = 0.5
    """Initial speed sigma when the first fix carries no speed."""
    init_sigma_phid_rad_s: float = 0.5
    """Initial pendulum-rate sigma when the first IMU sample carries no rate."""
    init_sigma_d_m_s2: float = 1.0
    """Initial (and reset) disturbance sigma."""

    # --- implementation ----------------------------------------------------------------------
    ekf_impl: int = 1
    """The numerical core (:mod:`.filter_core`): 0 filterpy's ``KalmanFilter`` and the Python
    process model (the reference definition), 1 their compiled transcription (numba; within
    1e-9 of the reference, falls back to 0 where numba is missing)."""

    def __post_init__(self) -> None:
        positive = (
            "encoder_angle_sigma_rad", "encoder_rate_sigma_rad_s", "imu_pitch_sigma_rad",
            "imu_rate_sigma_rad_s", "imu_pitch_bias_tau_s", "rtk_speed_sigma_m_s",
            "rtk_sigma_floor_m", "rtk_good_sigma_m", "rtk_max_sigma_m", "fresh_window_s",
            "max_predict_gap_s", "max_predict_step_s", "nis_recent_samples",
            "nis_cap_factor", "diverged_nis_per_dof", "init_sigma_xd_m_s",
            "init_sigma_phid_rad_s", "init_sigma_d_m_s2", "rtk_timeout_s", "imu_timeout_s",
            "encoder_timeout_s", "disturbed_specific_force_m_s2", "imu_reset_s",
            "encoder_reset_s", "imu_reset_max_age_s", "accel_fresh_s",
            "disturbed_imu_gate_scale", "imu_lockout_s", "encoder_lockout_s", "rtk_lockout_s",
        )  # fmt: skip
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a finite positive number, got {value!r}")
        non_negative = (
            "q_accel_m2_s3", "q_ang_accel_rad2_s3", "q_torque_nm2_s", "q_disturbance_m2_s5",
            "q_encoder_offset_rad2_s", "odometry_slip_fraction", "imu_pitch_bias_sigma_rad",
            "torque_error_fraction", "torque_error_time_s", "encoder_time_jitter_s",
            "disturbed_hold_s", "q_accel_disturbed_m2_s3", "q_ang_accel_disturbed_rad2_s3",
            "q_encoder_offset_disturbed_rad2_s", "q_slip_disturbed_m2_s",
        )  # fmt: skip
        for name in non_negative:
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
        for name in ("encoder_gate_prob", "imu_gate_prob", "rtk_gate_prob"):
            value = getattr(self, name)
            if not 0.0 < value < 1.0:
                raise ValueError(f"{name} must be in (0, 1), got {value!r}")
        if self.encoder_sign not in (1.0, -1.0):
            raise ValueError(f"encoder_sign must be +1 or -1, got {self.encoder_sign!r}")
        if self.ekf_impl not in (0, 1):
            raise ValueError(f"ekf_impl must be 0 (filterpy) or 1 (compiled): {self.ekf_impl!r}")
        if self.history_samples < 2 or self.jacobian_period < 1:
            raise ValueError("history_samples must be >= 2 and jacobian_period >= 1")


# --- parameters served over MAVLink (EKF_*): field -> (name, min, max, units) -----------------
# Defaults come from EstimatorParams() itself, so the numbers live in one place.
_PARAM_ROWS: tuple[tuple[str, str, float, float, str], ...] = (
    ("q_accel_m2_s3", "EKF_Q_ACC", 1e-8, 10.0, "m^2/s^3"),
    ("q_ang_accel_rad2_s3", "EKF_Q_ANG_ACC", 1e-8, 10.0, "rad^2/s^3"),
    ("q_torque_nm2_s", "EKF_Q_TORQUE", 1e-8, 10.0, "N^2.m^2.s"),
    ("q_disturbance_m2_s5", "EKF_Q_DIST", 1e-8, 10.0, "m^2/s^5"),
    ("odometry_slip_fraction", "EKF_SLIP", 0.0, 0.2, ""),
    ("encoder_angle_sigma_rad", "EKF_ENC_ANG_N", 1e-6, 0.1, "rad"),
    ("encoder_rate_sigma_rad_s", "EKF_ENC_RATE_N", 1e-4, 5.0, "rad/s"),
    ("imu_pitch_sigma_rad", "EKF_IMU_PIT_N", 1e-5, 0.2, "rad"),
    ("imu_rate_sigma_rad_s", "EKF_IMU_RATE_N", 1e-5, 1.0, "rad/s"),
    ("imu_pitch_bias_sigma_rad", "EKF_IMU_BIAS_N", 0.0, 0.2, "rad"),
    ("imu_pitch_bias_tau_s", "EKF_IMU_BIAS_T", 0.1, 3600.0, "s"),
    ("rtk_speed_sigma_m_s", "EKF_RTK_VEL_N", 1e-3, 5.0, "m/s"),
    ("rtk_sigma_floor_m", "EKF_RTK_POS_MIN", 1e-4, 1.0, "m"),
    ("encoder_gate_prob", "EKF_ENC_GATE", 0.9, 0.999999, ""),
    ("imu_gate_prob", "EKF_IMU_GATE", 0.9, 0.999999, ""),
    ("rtk_gate_prob", "EKF_RTK_GATE", 0.9, 0.999999, ""),
    ("rtk_outage_reset_s", "EKF_RTK_OUT_S", 0.1, 60.0, "s"),
    ("rtk_jump_reset_s", "EKF_RTK_JUMP_S", 0.5, 120.0, "s"),
    ("imu_reset_s", "EKF_IMU_RST_S", 0.01, 5.0, "s"),
    ("encoder_reset_s", "EKF_ENC_RST_S", 0.01, 5.0, "s"),
    ("disturbed_specific_force_m_s2", "EKF_DIST_ACC", 0.5, 50.0, "m/s/s"),
    ("disturbed_hold_s", "EKF_DIST_HOLD", 0.0, 2.0, "s"),
    ("ekf_impl", "EKF_IMPL", 0.0, 1.0, ""),
)


def estimator_params() -> list[Param]:
    """The ``EKF_*`` parameters (noises, gates, reset times, the implementation)."""
    defaults = EstimatorParams()
    return [
        Param(name, float(getattr(defaults, field_name)), low, high, units,
              f"EstimatorParams.{field_name}", integer=field_name == "ekf_impl")
        for field_name, name, low, high, units in _PARAM_ROWS
    ]


def estimator_params_from_store(
    store: ParamStore, *, encoder_sign: float = 1.0, encoder_time_jitter_s: float = 0.0
) -> EstimatorParams:
    """EstimatorParams with the ``EKF_*`` values of ``store``, the encoder mounting sign and
    the jitter of the encoder samples' time stamps."""
    values: dict[str, Any] = {field_name: store.get(name) for field_name, name, *_ in _PARAM_ROWS}
    return EstimatorParams(encoder_sign=encoder_sign, encoder_time_jitter_s=encoder_time_jitter_s,
                           **values)  # fmt: skip
