"""Corrupt sensor values (what a hostile or broken device sends) never enter the state, and a
state blown up anyway starts again instead of raising (bench.fuzz's vehicle target found an
IMU reset putting a rate of 1e9 rad/s into phid, then an OverflowError in the model)."""

from __future__ import annotations

import math

import pytest

from onboard.estimation import Fusion
from onboard.estimation.measurements import RATE_MAX_RAD_S

from .conftest import feed_at_rest, settled_estimator


@pytest.mark.parametrize(("pitch", "rate"), [
    (0.0, 1.0e9), (0.0, RATE_MAX_RAD_S * 1.01), (10.0, 0.0), (0.0, math.inf), (math.nan, 0.0),
])
def test_an_imu_value_beyond_the_sensors_range_is_invalid_and_never_reset_into_the_state(
        pitch: float, rate: float) -> None:
    est = settled_estimator()
    t = 1.0
    while t < 1.3:  # far longer than imu_reset_s: a corrupt stream must not reset phi, phid
        est.predict(t, 0.0)
        est.update_encoder(t, 0.0, 0.0)
        assert est.update_imu(t, pitch, rate, 9.81, 0.0) is Fusion.INVALID
        t = round(t + 0.002, 6)
    estimate = est.estimate()
    assert abs(estimate.phid_rad_s) < 0.1 and abs(estimate.phi_rad) < 0.1
    assert est.stats()["imu"].invalid >= 150


def test_a_blown_up_state_starts_again_without_raising() -> None:
    est = settled_estimator()
    est._xs[3] = 1.0e200  # noqa: SLF001 - what no input may do any more, forced
    est.predict(1.002, 0.0)  # phid**2 overflows in the model: caught, not raised
    assert est.state_resets == 1
    assert not est.health().ready
    feed_at_rest(est, 1.004, 2.5, until_ready=True)  # then it initialises again from the sensors
    assert est.health().ready and math.isfinite(est.estimate().phid_rad_s)
