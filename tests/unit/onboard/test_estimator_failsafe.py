"""The estimator failsafe's decisions: what engages it, how it brakes, when it lets go."""

from __future__ import annotations

import math

import pytest

from onboard.estimation import Estimate, EstimatorHealth
from onboard.failsafes.estimator import (
    RAW_IMU_MAX_AGE_S,
    STOPPED_HOLD_S,
    EkfFailsafeConfig,
    EstimatorFailsafe,
    RawSensors,
)
from onboard.model import BYQ_GS

HEALTHY = EstimatorHealth(True, True, True, True, True, True, False, False, False, 0.0, 0.0, 0.0,
                          0.0, 0, 0)  # fmt: skip
R_M = BYQ_GS.radius_m


def estimate(phi_rad: float = 0.1, **health: object) -> Estimate:
    h = HEALTHY._replace(**health)
    return Estimate(0.0, 0.0, 2.0, phi_rad, 0.0, 0.0, (0.01,) * 5, 0.0, 0.0, h)


def raw(t_s: float, phi_rad: float = 0.1, speed_m_s: float = 2.0) -> RawSensors:
    return RawSensors(t_s, phi_rad, 0.0, speed_m_s / R_M)  # encoder sign +1, phid 0


def test_a_healthy_estimate_that_agrees_with_the_imu_never_engages() -> None:
    fs = EstimatorFailsafe(EkfFailsafeConfig())
    for k in range(1000):
        assert fs.check(k * 0.002, estimate(0.1), raw(k * 0.002, 0.1 + math.radians(5))) is None
    assert not fs.engaged


def test_the_imu_against_the_estimate_engages_after_the_window() -> None:
    fs = EstimatorFailsafe(EkfFailsafeConfig(phi_window_s=0.1))
    engaged_at = None
    for k in range(200):
        t = k * 0.002
        if fs.check(t, estimate(0.1), raw(t, 0.1 + math.radians(20))) is not None:
            engaged_at = t
            break
    assert engaged_at == pytest.approx(0.1, abs=0.003)
    assert fs.engaged and fs.reason == "IMU 20 deg off"


@pytest.mark.parametrize(("health", "needle"), [
    ({"lockout": "imu,rtk"}, "imu,rtk lockout"),
    ({"diverged": True}, "diverged"),
])  # fmt: skip
def test_a_lockout_or_divergence_engages_at_once(health: dict, needle: str) -> None:
    fs = EstimatorFailsafe(EkfFailsafeConfig())
    reason = fs.check(0.0, estimate(**health), raw(0.0))
    assert reason is not None and needle in reason


def test_an_inconsistency_engages_only_when_sustained() -> None:
    fs = EstimatorFailsafe(EkfFailsafeConfig(inconsistent_s=1.0))
    assert fs.check(0.0, estimate(inconsistent=True), raw(0.0)) is None
    assert fs.check(0.5, estimate(inconsistent=False), raw(0.5)) is None  # it passed
    assert fs.check(0.6, estimate(inconsistent=True), raw(0.6)) is None
    assert fs.check(1.59, estimate(inconsistent=True), raw(1.59)) is None
    assert fs.check(1.6, estimate(inconsistent=True), raw(1.6)) is not None


def test_disabled_it_never_engages() -> None:
    fs = EstimatorFailsafe(EkfFailsafeConfig(enabled=False))
    assert fs.check(0.0, estimate(diverged=True), raw(0.0)) is None


def test_engaged_it_brakes_within_the_torque_limit_and_reports_a_stop() -> None:
    fs = EstimatorFailsafe(EkfFailsafeConfig())
    fs.check(0.0, estimate(lockout="imu"), raw(0.0, speed_m_s=2.0))
    torque, diag = fs.step(0.002, 0.002, raw(0.002, speed_m_s=2.0))
    assert abs(torque) <= BYQ_GS.torque_limit_nm and diag["ekf_fs"] == 1.0
    assert diag["raw_v"] == pytest.approx(2.0)
    assert not fs.stopped(0.002)
    t = 0.004
    while t < 0.004 + STOPPED_HOLD_S + 0.01:
        fs.step(t, 0.002, raw(t, speed_m_s=0.05))
        t += 0.002
    assert fs.stopped(t)
    fs.reset()
    assert not fs.engaged


def test_a_late_imu_sample_is_not_compared_with_the_estimate() -> None:
    fs = EstimatorFailsafe(EkfFailsafeConfig(phi_window_s=0.1))
    for k in range(200):  # 30 deg off, but 50 ms old: a starved reader, not a lost filter
        t = k * 0.002
        assert fs.check(t, estimate(0.1), raw(t - 0.05, 0.1 + math.radians(30))) is None


def test_without_a_recent_imu_sample_the_raw_sensors_are_not_usable() -> None:
    fs = EstimatorFailsafe(EkfFailsafeConfig())
    assert fs.raw_usable(1.0, raw(1.0 - RAW_IMU_MAX_AGE_S + 0.01))
    assert not fs.raw_usable(1.0, raw(1.0 - RAW_IMU_MAX_AGE_S - 0.01))
    assert not fs.raw_usable(1.0, RawSensors(1.0, 0.0, 0.0, math.nan))
