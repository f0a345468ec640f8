"""Given a 5 s RTK outage at 3 m/s, the estimator dead-reckons and resets on reacquisition."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from onboard.estimation import Fusion

OUTAGE = (6.0, 11.0)  # measurement times of the missing fixes


@pytest.fixture(scope="module")
def outage(sim: Any) -> Any:
    def drop(t_s: float, x_m: float) -> float | None:
        return None if OUTAGE[0] <= t_s < OUTAGE[1] else x_m

    return sim.replay(rtk_x=drop)


def test_drift_through_the_outage_is_bounded(sim: Any, outage: Any) -> None:
    start, end = sim.truth.index(OUTAGE[0] + 0.025), sim.truth.index(OUTAGE[1] + 0.02)
    err = np.abs(outage.x_m[start:end] - outage.x_true_m[start:end])
    assert err.max() < 0.05  # measured about 3 mm: the encoder odometry carries the position
    # the position uncertainty grows (odometry slip model: k |xd| sqrt(t))
    assert outage.sigma_x_m[end - 1] > 3.0 * outage.sigma_x_m[start]
    assert outage.sigma_x_m[end - 1] > 0.008
    # the flags say so, and the state stays usable for control
    late = sim.truth.index(OUTAGE[0] + 1.0)
    assert not outage.rtk_ok[late:end].any()
    assert outage.ready[start:end].all()


def test_first_fix_after_the_outage_resets_position(sim: Any, outage: Any) -> None:
    health = outage.estimator.health()
    assert health.rtk_reacquire_resets == 1 and health.rtk_jump_resets == 0
    first_after = next(res for t, res in outage.rtk_results if t >= OUTAGE[1])
    assert first_after is Fusion.RESET
    assert health.rtk_ok and not health.dead_reckoning
    after = outage.t_s > OUTAGE[1] + 0.1
    assert np.abs(outage.x_m[after] - outage.x_true_m[after]).max() < 0.03
    assert outage.estimator.stats()["rtk"].rejected <= 2
