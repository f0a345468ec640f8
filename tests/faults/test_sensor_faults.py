"""Sensor faults while driving at 1 m/s in GUIDED: IMU dropout, RTK outage, RTK position jump.

The safety design has no IMU or RTK failsafe while armed (``onboard.failsafes.checks``: drives,
estimator divergence, speed, lean, GCS): the estimator dead-reckons on the encoder (rolling)
and what is left, flags the sensor (``imu_ok``/``rtk_ok``, SYS_STATUS health) and only a
DIVERGED filter disarms. Errors are the estimate against the simulator's ground truth.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np

SPEED_M_S = 1.0
FAULT_S = 3.5
SPEED_TOL_M_S = 0.1
IMU_OUT_SPEED_TOL_M_S = 0.15
RESET_SPEED_TOL_M_S = 0.2
TORQUE_LIMIT_NM = 8.0
GYRO_BIT, GPS_BIT = 0x1, 0x20  # MAV_SYS_STATUS_SENSOR_3D_GYRO, _GPS
SET_MESSAGE_INTERVAL, SYS_STATUS_ID = 511, 1


def position_error_m(out: Any, start_s: float, end_s: float) -> float:
    """Largest |estimated - true| forward position in ``[start_s, end_s)``."""
    t = out.log["t_s"]
    m = (t >= start_s) & (t < end_s)
    return float(np.abs(out.log["x_m"][m] - out.truth_at("x_m", t[m])).max())


def health_bits(out: Any, bit: int, start_s: float, end_s: float) -> set[bool]:
    """The ``bit`` of SYS_STATUS health as received in ``[start_s, end_s)`` vehicle time."""
    return {bool(h & bit) for t, p, h in out.seen.sensors if start_s <= t < end_s and p & bit}


def drive_through(rig: Any, end_s: float, *sim_args: str) -> Any:
    r = rig(*sim_args)
    r.drive(SPEED_M_S)
    assert r.command(SET_MESSAGE_INTERVAL, SYS_STATUS_ID, 1e5) == 0  # SYS_STATUS at 10 Hz
    r.watch(end_s)
    out = r.finish()
    assert out.armed_changes() == [(out.armed_at(), True)], out.seen.texts  # never disarmed
    assert out.seen.modes() <= {15, 4} and out.log["mode"][-1] == 15  # still GUIDED
    return out


def test_given_an_imu_dropout_then_a_5_s_rtk_outage_then_it_dead_reckons_through_both(
    rig: Any
) -> None:
    imu = (FAULT_S, FAULT_S + 2.0)
    rtk = (imu[1] + 1.0, imu[1] + 6.0)
    out = drive_through(rig, rtk[1] + 2.0, "--imu-dropout", f"{imu[0]}:{imu[1]}",
                        "--rtk-outage", f"{rtk[0]}:{rtk[1]}")
    imu_m = position_error_m(out, imu[0], rtk[0])
    rtk_m = position_error_m(out, rtk[0], rtk[1])
    after_m = position_error_m(out, rtk[1] + 1.0, rtk[1] + 2.0)
    start_s = max(imu[0], out.settled_at(5.0))
    imu_speed = out.truth_window("xd_m_s", start_s, rtk[0])
    speed = out.truth_window("xd_m_s", max(rtk[0], start_s), rtk[1] + 2.0)
    pitch = out.log_window("imu_pitch_rad", imu[1] - 1.0, imu[1] - 0.01)
    gyro = health_bits(out, GYRO_BIT, imu[0] + 0.2, imu[1])
    gps = health_bits(out, GPS_BIT, rtk[0] + 0.5, rtk[1])
    print(f"IMU silent {imu[0]}-{imu[1]} s: x error {imu_m * 1e3:.1f} mm, gyro health {gyro}; "
          f"no RTK fix {rtk[0]}-{rtk[1]} s: x error {rtk_m * 1e3:.1f} mm dead reckoning, "
          f"{after_m * 1e3:.1f} mm 1-2 s after reacquisition, GPS health {gps}; speed "
          f"{imu_speed.min():.3f}..{imu_speed.max():.3f} m/s IMU out, {speed.min():.3f}.."
          f"{speed.max():.3f} m/s RTK out")
    assert out.summary["imu"]["dropped_dropout"] > 700 and np.ptp(pitch) == 0.0  # silent
    assert out.summary["rtk"]["no_fix"] > 50
    assert imu_m < 0.02 and rtk_m < 0.05 and after_m < 0.05
    # without the IMU the pendulum angle is the model's, F-AIHSMC drifts up to ~0.11 m/s
    assert np.abs(imu_speed - SPEED_M_S).max() < IMU_OUT_SPEED_TOL_M_S
    assert np.abs(speed - SPEED_M_S).max() < SPEED_TOL_M_S
    # flagged, and healthy again once samples flow (on a loaded machine the onboard's serial
    # reader threads can fall behind the lockstep loop for a while: docs/reliability.md)
    assert False in gyro and True in health_bits(out, GYRO_BIT, imu[1] + 0.1, rtk[1] + 2.0)
    assert False in gps and True in health_bits(out, GPS_BIT, rtk[1] + 0.5, rtk[1] + 2.0)
    texts = [text for _, text in out.seen.texts]
    assert "RTK: fix lost, dead reckoning" in texts and "RTK: fix regained" in texts, texts


def test_given_a_2_m_rtk_jump_then_it_is_rejected_then_reset_without_a_torque_spike(
    rig: Any
) -> None:
    jump_reset_s = 0.9  # EKF_RTK_JUMP_S: rejected for this long, the jump is declared
    out = drive_through(rig, FAULT_S + jump_reset_s + 2.0, "--rtk-jump", f"{FAULT_S}:2.0")
    t = out.log["t_s"]
    err = out.log["x_m"] - out.truth_at("x_m", t)
    reset_s = float(t[np.argmax(np.abs(err) > 1.0)])
    rejected_m = position_error_m(out, FAULT_S, reset_s)
    tau = out.log["torque_nm"]
    near = (t >= reset_s - 0.1) & (t < reset_s + 2.0)
    step_nm = float(np.abs(np.diff(tau[near])).max())
    steady = (t >= FAULT_S) & (t < reset_s)  # driving on, the jump gated out
    steady_step_nm = float(np.abs(np.diff(tau[steady])).max())
    speed = out.truth_window("xd_m_s", reset_s, reset_s + 3.0)
    print(f"RTK +2 m at {FAULT_S} s: rejected ({rejected_m * 1e3:.1f} mm error) until the "
          f"reset at {reset_s:.3f} s, then {err[-1]:.3f} m (the RTK frame); torque "
          f"max {np.abs(tau[near]).max():.3f} N.m, largest step {step_nm:.3f} N.m "
          f"(steady driving {steady_step_nm:.3f}); speed {speed.min():.2f}..{speed.max():.2f}")
    assert rejected_m < 0.02
    assert FAULT_S + jump_reset_s - 0.1 <= reset_s <= FAULT_S + jump_reset_s + 0.3
    assert abs(err[-1] - 2.0) < 0.05  # reset onto the (shifted) RTK position
    assert np.abs(tau).max() <= TORQUE_LIMIT_NM
    assert step_nm <= max(0.1, 3.0 * steady_step_nm)
    # GUIDED's reference moved with the estimate: the reset is no tracking error (it was a
    # 2 m lead that slowed the robot to 0.18 m/s), and the ground station is told
    assert speed.min() > SPEED_M_S - RESET_SPEED_TOL_M_S
    texts = [text for _, text in out.seen.texts]
    assert "RTK: fixes rejected, dead reckoning" in texts, texts
    # the fix's 2 m plus what the robot rolled during the filter's delay: 1.99-2.01 m
    resets = [t for t in texts if re.fullmatch(r"RTK: position reset by \+\d\.\d\d m \(jump\)", t)]
    assert len(resets) == 1 and abs(float(resets[0].split("+")[1][:4]) - 2.0) <= 0.03, texts
