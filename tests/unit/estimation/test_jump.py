"""Given RTK jumping by 2 m, a short jump is gated out and a persistent one declared and reset."""

from __future__ import annotations

from typing import Any

import numpy as np

from onboard.estimation import Fusion

JUMP_M = 2.0


def test_a_half_second_jump_is_rejected(sim: Any) -> None:
    def jump(t_s: float, x_m: float) -> float:
        return x_m + JUMP_M if 7.0 <= t_s < 7.5 else x_m

    run = sim.replay(rtk_x=jump, t_end_s=10.0)
    after = run.t_s > 1.0
    assert np.abs(run.x_m[after] - run.x_true_m[after]).max() < 0.05
    stats = run.estimator.stats()["rtk"]
    assert stats.rejected == 10  # every fix of the jump, nothing else
    rejected = [t for t, res in run.rtk_results if res is Fusion.REJECTED]
    assert min(rejected) >= 7.0 and max(rejected) < 7.5
    health = run.estimator.health()
    assert health.rtk_jump_resets == 0 and health.rtk_reacquire_resets == 0
    assert health.rtk_ok and health.rtk_rejecting_s == 0.0


def test_a_persistent_jump_is_declared_and_reset_within_1_s(sim: Any) -> None:
    def jump(t_s: float, x_m: float) -> float:
        return x_m + JUMP_M if t_s >= 6.0 else x_m

    run = sim.replay(rtk_x=jump)
    resets = [t for t, res in run.rtk_results if res is Fusion.RESET][1:]  # [0]: start-up
    assert len(resets) == 1
    jump_s = run.estimator.params.rtk_jump_reset_s  # EKF_RTK_JUMP_S, 0.9 s
    assert 6.0 + jump_s <= resets[0] <= 6.0 + jump_s + 0.05 <= 7.0
    health = run.estimator.health()
    assert health.rtk_jump_resets == 1 and health.rtk_reacquire_resets == 0
    # before the declaration the estimate ignored the jump; after it follows the new frame
    before = (run.t_s > 1.0) & (run.t_s < 6.0 + jump_s)
    assert np.abs(run.x_m[before] - run.x_true_m[before]).max() < 0.05
    after = run.t_s > 6.0 + jump_s + 0.2
    assert np.abs(run.x_m[after] - (run.x_true_m[after] + JUMP_M)).max() < 0.03
    assert run.ready[after].all() and health.rtk_ok
