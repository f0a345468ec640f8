"""Desk runs with the estimator in the loop: emulated drives, IMU and RTK as frames and bytes,
decoded with the project's codecs and fused by the onboard Kalman filter."""

from __future__ import annotations

import pytest

from onboard.control.registry import make_controller
from sim_bridge.desk.experiment import DeskSetup, run_experiment

pytestmark = pytest.mark.slow


def test_given_noisy_sensing_when_hsmc_then_it_still_converges_in_stage_1() -> None:
    ideal = run_experiment(make_controller("hsmc"), DeskSetup(course="flat")).report
    noisy = run_experiment(
        make_controller("hsmc"), DeskSetup(course="flat", sensors="noisy", seed=3)
    ).report
    assert noisy["sensors"] == "noisy" and noisy["converged"] is True
    assert noisy["stage1"]["t_r_s"] == pytest.approx(ideal["stage1"]["t_r_s"], abs=0.5)
    assert noisy["stage2"]["ex_rmse_m"] < 0.02
    assert noisy["tau_max_nm"] <= 8.0


def test_given_a_seed_then_a_noisy_run_repeats_exactly() -> None:
    def run(seed: int) -> list[float]:
        setup = DeskSetup(course="flat", sensors="noisy", seed=seed)
        trace = run_experiment(make_controller("pid"), setup).trace
        return list(trace.x_m[::500])

    assert run(5) == run(5)
    assert run(5) != run(6)


@pytest.mark.parametrize("seed", [0, 1])
def test_given_the_imus_wandering_pitch_error_when_fai_hsmc_then_it_converges(seed: int) -> None:
    """F-AIHSMC computes ``e''`` from the model at the measured angle, so a pitch error ``b``
    parks ``e_x`` at about 120 b (m/rad: 0.5 m for the emulated MTi's 0.25 deg); the estimator's
    Gauss-Markov pitch-error state brings that inside the 5 cm band in 10 of seeds 0-11 (t_r
    7.4-9.6 s against 8.3 s with the true state; 8 and 9 enter the band after stage 1);
    without that state none of the twelve converged."""
    report = run_experiment(
        make_controller("fai-hsmc"), DeskSetup(sensors="noisy", seed=seed)
    ).report
    assert report["converged"] is True
    assert report["stage1"]["t_r_s"] < 10.0
