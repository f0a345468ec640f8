"""Closed-loop behaviour of every controller on the simulated robot (desk runs, ideal sensing)."""

from __future__ import annotations

import math

import pytest

from onboard.control.registry import CONTROLLER_NAMES, make_controller
from sim_bridge.desk.experiment import DeskSetup, run_experiment

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_given_flat_course_when_experiment_1_then_every_controller_converges_in_stage_1(
    name: str,
) -> None:
    run = run_experiment(make_controller(name), DeskSetup(experiment=1, course="flat"))
    report = run.report
    assert report["converged"] is True
    assert report["stage1"]["t_r_s"] < 10.0
    assert report["tau_max_nm"] <= 8.0
    assert report["stage2"]["ex_max_m"] < 0.05


@pytest.mark.parametrize("experiment", [1, 2, 3])
def test_given_paper_course_when_paper_gains_at_alpha_1_then_stage_1_converges_in_8_to_9_s(
    experiment: int,
) -> None:
    """The independent prototype of docs/paper.md section 9 found t_r 8.3 / 8.4 / 8.6 s."""
    run = run_experiment(make_controller("fai-hsmc", preset="paper-alpha1"),
                         DeskSetup(experiment=experiment))
    report = run.report
    assert not run.lost
    assert report["converged"] is True
    assert 7.5 < report["stage1"]["t_r_s"] < 9.5
    assert report["tau_max_nm"] <= 8.0
    assert all(math.isfinite(v) for v in run.trace.torque_nm)


@pytest.mark.parametrize("preset", ["paper", "paper-printed"])
def test_given_the_papers_parameters_when_run_then_the_outcome_is_reported(preset: str) -> None:
    """The paper's alpha = 0.65 does not converge in our simulation (docs/paper.md section 9);
    the printed law chatters at the torque limit. Either way the program reports it."""
    run = run_experiment(make_controller("fai-hsmc", preset=preset), DeskSetup(experiment=1))
    report = run.report
    assert isinstance(report["converged"], bool)
    assert report["tau_max_nm"] <= 8.0
    assert report["stage1"]["ex_max_m"] is not None
    if preset == "paper-printed":
        assert report["tau_tv_nm_per_s"] > 1000.0  # bang-bang: u_k ~ -lambda u_(k-1)


@pytest.mark.parametrize("experiment", [1, 2, 3])
def test_given_paper_course_when_default_fai_hsmc_then_it_converges_sooner_than_the_papers_gains(
    experiment: int,
) -> None:
    """The default is the tuned set (docs/gains/fai-hsmc.toml, docs/results.md section 0)."""
    tuned = run_experiment(make_controller("fai-hsmc"), DeskSetup(experiment=experiment))
    paper = run_experiment(make_controller("fai-hsmc", preset="paper-alpha1"),
                           DeskSetup(experiment=experiment))
    assert not tuned.lost and tuned.report["converged"] is True
    assert tuned.report["stage1"]["t_r_s"] < paper.report["stage1"]["t_r_s"]
    assert tuned.report["tau_max_nm"] <= 8.0
