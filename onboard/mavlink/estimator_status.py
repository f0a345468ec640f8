"""ESTIMATOR_STATUS's content from the estimator's health (EKF3's flags and test ratios).

The pendulum angle and rate are the "attitude", the forward axis the horizontal plane: attitude
while the IMU is accepted, horizontal velocity while the encoder is, relative position once the
encoder is calibrated, absolute position while RTK is accepted, GPS glitch while fixes are
rejected, no flag before the state exists. A test ratio is the sensor's recent NIS per
degree of freedom over the inconsistency bound (``EKF_*``: above 1 the estimator is
inconsistent), as EKF3's innovation test ratios (above 1: failing).
"""

from __future__ import annotations

from collections.abc import Mapping

from pymavlink.dialects.v20 import common as mavlink2

from onboard.estimation import Estimate, EstimatorParams, SensorStats
from onboard.mavlink.vehicle_api import EstimatorStatus

_M = mavlink2


def _ratio(stats: SensorStats, bound: float) -> float:
    per_dof = stats.nis_recent / stats.dof_recent if stats.dof_recent > 0.0 else 0.0
    return per_dof / bound


def estimator_status(
    estimate: Estimate, stats: Mapping[str, SensorStats], params: EstimatorParams,
    failsafe: bool = False,
) -> EstimatorStatus:  # fmt: skip
    """The ESTIMATOR_STATUS of ``estimate``; ``failsafe``: the vehicle distrusts it (no flag
    of a good solution is then set)."""
    h = estimate.health
    if not h.initialised:
        return EstimatorStatus(0)  # no solution yet
    flags = 0
    trusted = not (failsafe or h.diverged or h.lockout)
    for ok, bits in (
        (h.imu_ok, _M.ESTIMATOR_ATTITUDE),
        (h.encoder_ok, _M.ESTIMATOR_VELOCITY_HORIZ),
        (h.encoder_calibrated, _M.ESTIMATOR_POS_HORIZ_REL | _M.ESTIMATOR_PRED_POS_HORIZ_REL),
        (h.rtk_ok, _M.ESTIMATOR_POS_HORIZ_ABS | _M.ESTIMATOR_PRED_POS_HORIZ_ABS),
    ):
        if ok and trusted:
            flags |= bits
    if h.rtk_rejecting_s > 0.0:
        flags |= _M.ESTIMATOR_GPS_GLITCH
    if not trusted:
        flags |= _M.ESTIMATOR_ACCEL_ERROR
    bound = params.diverged_nis_per_dof
    return EstimatorStatus(flags, _ratio(stats["encoder"], bound), _ratio(stats["rtk"], bound),
                           estimate.sigma[0])  # fmt: skip
