"""The estimator failsafe through the whole stack: the estimator's IMU input corrupted while
driving at 3 m/s (MAV_CMD_INJECT_FAILURE, PX4's failure injection: the estimator sees the IMU
pitch 20 deg off; the raw IMU is intact).

Expected: within ``EKF_FS_WIN`` (0.1 s) plus a few ticks the vehicle says so (STATUSTEXT,
SYS_STATUS AHRS health cleared, HOLD), brakes on the raw sensors with the torque inside its
limit and the pendulum under control (the simulator's truth), stops, then disarms.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

SPEED_M_S = 3.0
INJECT_AFTER_S = 6.0  # after the speed command: cruising
TORQUE_LIMIT_NM = 8.0
REACTION_MAX_S = 0.5
AHRS_BIT = mavlink2.MAV_SYS_STATUS_AHRS
SET_MESSAGE_INTERVAL, SYS_STATUS_ID = 511, 1


def test_given_a_corrupted_estimator_imu_at_speed_then_it_brakes_on_raw_sensors_and_disarms(
    rig: Any
) -> None:
    r = rig()
    r.drive(SPEED_M_S)
    assert r.command(SET_MESSAGE_INTERVAL, SYS_STATUS_ID, 1e5) == 0  # SYS_STATUS at 10 Hz
    start_s = r.seen.t_s
    r.watch(start_s + INJECT_AFTER_S)
    r.set_param("SYS_FAILURE_EN", 1.0)
    injected = r.command(mavlink2.MAV_CMD_INJECT_FAILURE, mavlink2.FAILURE_UNIT_SENSOR_GYRO,
                         mavlink2.FAILURE_TYPE_WRONG, 0.0)
    inject_s = r.seen.t_s
    assert injected == 0, (injected, r.seen.texts[-3:])
    r.watch(inject_s + 20.0, stop=lambda s: s.text("EKF failsafe: stopped") is not None)
    out = r.finish()

    print(out.seen.texts)
    engaged = out.seen.text("deg off: braking")  # "EKF failsafe: IMU 20 deg off: braking"
    stopped = out.seen.text("EKF failsafe: stopped: disarming")
    assert engaged is not None and stopped is not None, out.seen.texts
    reaction_s = engaged[0] - inject_s
    disarm_s = out.disarmed_after(inject_s)
    assert disarm_s is not None
    t = out.log["t_s"]
    braking = (t >= inject_s) & (t <= disarm_s)
    phi_true = np.degrees(np.abs(out.truth_at("phi_rad", t[braking])))
    speed_at_disarm = float(out.truth_at("xd_m_s", np.array([disarm_s]))[0])
    ahrs = {bool(h & AHRS_BIT) for ts, _p, h in out.seen.sensors
            if engaged[0] + 0.2 <= ts < disarm_s}  # fmt: skip
    print(f"injected at {inject_s:.2f} s; failsafe after {reaction_s * 1e3:.0f} ms "
          f"({engaged[1]!r}); disarmed at {disarm_s:.2f} s ({disarm_s - inject_s:.1f} s later) "
          f"at {speed_at_disarm:.2f} m/s; true pendulum max {phi_true.max():.0f} deg; torque "
          f"max {np.abs(out.log['torque_nm'][braking]).max():.2f} N.m; AHRS health {ahrs}")
    assert 0.0 <= reaction_s <= REACTION_MAX_S
    assert np.abs(out.log["torque_nm"]).max() <= TORQUE_LIMIT_NM
    assert phi_true.max() < 60.0  # the pendulum stayed under control
    assert abs(speed_at_disarm) < 0.3  # stopped before the disarm
    assert ahrs == {False}  # the ground station sees the estimator unhealthy
    assert out.log["mode"][np.searchsorted(t, engaged[0] + 0.1)] == 4  # HOLD
