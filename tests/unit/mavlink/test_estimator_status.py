"""ESTIMATOR_STATUS: flags from the estimator's health, distrust clears the good-solution bits."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink2

from onboard.estimation import Estimate, EstimatorHealth, EstimatorParams, SensorStats
from onboard.mavlink import telemetry as tm
from onboard.mavlink.estimator_status import estimator_status
from onboard.mavlink.vehicle_api import Telemetry

HEALTHY = EstimatorHealth(True, True, True, True, True, True, False, False, False, 0.0, 0.0, 0.0,
                          0.0, 0, 0)  # fmt: skip
STATS = {name: SensorStats(10, 0, 0, 0, 1.0, 2.0, 1.0) for name in
         ("encoder", "imu", "rtk", "rtk_speed")}  # fmt: skip
GOOD = (mavlink2.ESTIMATOR_ATTITUDE | mavlink2.ESTIMATOR_VELOCITY_HORIZ
        | mavlink2.ESTIMATOR_POS_HORIZ_REL | mavlink2.ESTIMATOR_POS_HORIZ_ABS)  # fmt: skip


def estimate(**health: object) -> Estimate:
    return Estimate(1.0, 0.0, 0.0, 0.0, 0.0, 0.0, (0.02,) * 5, 0.0, 0.0,
                    HEALTHY._replace(**health))  # fmt: skip


def test_a_healthy_filter_reports_its_solution_and_test_ratios() -> None:
    status = estimator_status(estimate(), STATS, EstimatorParams())
    assert status.flags & GOOD == GOOD
    assert not status.flags & mavlink2.ESTIMATOR_ACCEL_ERROR
    assert math.isclose(status.vel_ratio, 2.0 / EstimatorParams().diverged_nis_per_dof)
    msg = tm.build(tm.MSG_ESTIMATOR_STATUS, Telemetry(time_s=2.0, estimator=status))[0]
    assert msg.flags == status.flags and msg.time_usec == 2_000_000
    assert math.isclose(msg.pos_horiz_accuracy, 0.02, rel_tol=1e-6)


def test_a_lockout_or_the_failsafe_clears_the_solution_bits() -> None:
    for status in (estimator_status(estimate(lockout="imu"), STATS, EstimatorParams()),
                   estimator_status(estimate(), STATS, EstimatorParams(), failsafe=True)):
        assert not status.flags & GOOD
        assert status.flags & mavlink2.ESTIMATOR_ACCEL_ERROR


def test_before_initialisation_it_reports_no_solution() -> None:
    status = estimator_status(estimate(initialised=False), STATS, EstimatorParams())
    assert status.flags == 0
