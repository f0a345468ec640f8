"""``spherepilot-sim robustness``: seeded samples, the document, arbitrary speeds."""

from __future__ import annotations

import json
import math

import pytest

from sim_bridge.cli import main
from sim_bridge.desk.experiment import DeskSetup, desk_experiment, experiment_at_speed
from sim_bridge.desk.grid import Gains
from sim_bridge.plant import PlantParams
from sim_bridge.studies.robustness import advantage, robustness_jobs, summary
from sim_bridge.studies.robustness_samples import Spread, draw_samples


def test_samples_depend_on_the_seed_only_and_stay_in_their_ranges() -> None:
    assert draw_samples(7, 3) == draw_samples(7, 3) == draw_samples(7, 5)[:3]
    assert draw_samples(7, 3) != draw_samples(8, 3)
    spread = Spread()
    for s in draw_samples(0, 50):
        assert all(abs(m - 1.0) <= spread.mass_frac for m in (*s.mass_scale, *s.inertia_scale))
        assert 0.5 <= s.rolling_scale_hard <= 2.0 and 0.5 <= s.rolling_scale_foam <= 2.0
        assert 0.5 <= s.height_scale <= 1.5
    s = draw_samples(0, 1)[0]
    p, nominal = s.plant(), PlantParams()
    assert p.m3_kg == pytest.approx(nominal.m3_kg * s.mass_scale[2])
    assert p.foam.rolling_resistance_m == pytest.approx(
        nominal.foam.rolling_resistance_m * s.rolling_scale_foam)


def test_families_perturb_the_plant_or_add_sensor_noise() -> None:
    samples = draw_samples(0, 2)
    jobs = robustness_jobs(["plant", "noise"], [5.0], {"hsmc": Gains()}, samples)
    plant, noise = jobs[:2], jobs[2:]
    assert [j.setup.sensors for j in plant] == ["ideal", "ideal"]
    assert plant[1].setup.height_scale == samples[1].height_scale
    assert [j.setup.sensors for j in noise] == ["noisy", "noisy"]
    assert [j.setup.seed for j in noise] == [s.sensor_seed for s in samples]
    assert noise[0].setup.plant_params == PlantParams() and noise[0].setup.height_scale == 1.0
    (combined,) = robustness_jobs(["combined"], [5.0], {"hsmc": Gains()}, samples[1:])
    assert combined.setup.sensors == "noisy" and combined.setup.seed == samples[1].sensor_seed
    assert combined.setup.plant_params == samples[1].plant()
    assert combined.setup.height_scale == samples[1].height_scale


def test_experiments_at_other_speeds_end_stage_1_at_d1() -> None:
    assert experiment_at_speed(3.5).stage1_end_s == 12.0  # the paper's experiment 2
    assert experiment_at_speed(4.0).number == 3
    assert experiment_at_speed(5.0).stage1_end_s == pytest.approx(9.0)
    assert experiment_at_speed(2.0).stage1_end_s == 12.0
    assert desk_experiment(DeskSetup(experiment=2)).speed_mps == 3.5
    with pytest.raises(ValueError, match="speed"):
        experiment_at_speed(math.nan)


def test_summary_and_advantage() -> None:
    assert summary([None, None])["n"] == 0
    s = summary([1.0, 2.0, 3.0, None])
    assert (s["mean"], s["n"]) == (2.0, 3) and s["p10"] == pytest.approx(1.2)
    cell = {"mean": 2.0, "std": 0.0, "p10": 2.0, "p90": 2.0, "n": 1}
    half = {**cell, "mean": 1.0}
    cells = [{"family": "plant", "controller": c, "speed_mps": 3.0, "failure_rate": f,
              "t_r_s": m, "ex_rmse1_m": m, "ex_rmse2_m": m, "tau_tv_nm_per_s": m}
             for c, f, m in (("fai-hsmc", 0.0, half), ("hsmc", 0.5, cell))]
    (row,) = advantage(cells)
    assert row["ex_rmse1_m_pct"] == pytest.approx(50.0) and row["failure_rate_baseline"] == 0.5


def test_given_two_seeds_then_cells_and_the_same_result_twice(
        capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["robustness", "--seeds", "2", "--speeds", "3.5", "--families", "plant",
            "--controllers", "fai-hsmc", "pid", "--json", "--workers", "1", "--seed", "3"]
    assert main(argv) == 0
    first = json.loads(capsys.readouterr().out)
    assert set(first) == {"config", "samples", "cells", "advantage"}
    assert [(c["controller"], c["n"]) for c in first["cells"]] == [("fai-hsmc", 2), ("pid", 2)]
    for c in first["cells"]:
        assert 0.0 <= c["loss_rate"] <= c["failure_rate"] <= 1.0
        assert set(c["ex_rmse1_m"]) == {"mean", "std", "p10", "p90", "n"}
    assert [a["baseline"] for a in first["advantage"]] == ["pid"]
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out) == first


def test_the_noisy_rig_runs_the_scaled_course_the_ideal_rig_runs() -> None:
    from sim_bridge.plant.course import Course
    from sim_bridge.service.simulation import SimConfig, Simulation

    scaled = Course.paper(height_scale=1.4)
    sim = Simulation(SimConfig(course_height_scale=1.4))
    for x_m in (44.0, 45.5, 48.0, 52.3, 60.0):
        assert sim.plant.course.height_m(x_m) == scaled.height_m(x_m)
    assert Simulation(SimConfig()).plant.course.height_m(45.5) < scaled.height_m(45.5)
