"""The tuning cost: ONE definition for every controller, so a comparison is fair.

A candidate (controller, preset, settings) runs experiments 1-3 of the paper (``x_d = v t`` at
3 / 3.5 / 4 m/s from rest, 20 s, on the paper course with D1-D3) on the desk with ideal sensing
at 500 Hz, and then experiments 2 and 3 once more each on a PERTURBED robot: samples 0 and 1 of
the robustness study's plant family (masses and inertias +-10 %, rolling resistance x0.5-x2,
course heights +-50 %; ``sim_bridge.studies.robustness_samples``) drawn with base seed
``PERTURBED_SEED`` = 1, so the study's own samples (seed 0) stay out of sample. Without them the
optimiser found gains that win on the nominal robot and roll the pendulum over at start-up on
half of the +-10 % robots. Each of the five runs adds the sum of five normalised indicators::

    t_r / 5 s                  stage-1 convergence time (band 0.05 m held 1 s); a run that does
                               not converge counts 2 x the stage-1 length (20 / 24 / 22.5 s)
  + e_x RMSE stage 1 / 1 m
  + e_x RMSE stage 2 / 0.3 m   (the disturbances D1-D3)
  + e_phi RMSE / 0.2 rad       (both stages, weighted by their durations)
  + tau TV / 6 N m/s           (tau_tv_nm_per_s, total torque variation per second: chattering)

The normalisers are the (rounded) geometric means of the four presets before tuning, so each
term is O(1) for them: those cost 22.0-22.8 (HSMC, AHSMC, PID) and 63.3 (F-AIHSMC's
``paper-alpha1``, whose stage-2 e_x RMSE is 1.4-2.1 m and which converges on neither perturbed
robot; its tuned default costs 26.4).
A LOST robot (pendulum past 150 deg, a non-finite state, or abandoned once ``|e_x| > 25 m``;
the paper's worst e_x-max is 4.6 m) costs ``100 (2 - t_lost / 20 s)`` for that run (100-200:
surviving longer is still better, so the optimiser has a slope to follow), and the remaining
runs of a lost candidate are not run and cost 200 each (the hardest, 4 m/s, runs first; the
perturbed runs last). Gains the controller refuses to build cost 1000. Lower is better.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, cast

from onboard.control.base import Controller, Diagnostics
from onboard.control.registry import make_controller
from onboard.msgs import PlanarState, Reference
from onboard.support.errors import ConfigError
from paper.experiments import EXPERIMENTS
from sim_bridge.desk.experiment import DeskSetup, run_experiment
from sim_bridge.studies.robustness_samples import Sample, draw_samples
from sim_bridge.tuning.space import Space

T_R_NORM_S = 5.0
EX1_NORM_M = 1.0
EX2_NORM_M = 0.3
EPHI_NORM_RAD = 0.2
TAU_TV_NORM_NM_PER_S = 6.0
NOT_CONVERGED_FACTOR = 2.0
LOST_PENALTY = 100.0
SKIPPED_COST = 2.0 * LOST_PENALTY
INVALID_COST = 1000.0
ABANDON_EX_M = 25.0
PERTURBED_SEED = 1

TERMS = ("t_r", "ex1", "ex2", "ephi", "tau_tv")


@dataclass(frozen=True, slots=True)
class CostSpec:
    """Where the cost is measured. ``experiments`` and ``perturbed`` are internal test hooks
    (the CLI always uses the defaults); experiments run hardest (fastest) first, then each
    ``(experiment, sample index)`` of ``perturbed`` on that plant-family sample."""

    experiments: tuple[int, ...] = (1, 2, 3)
    perturbed: tuple[tuple[int, int], ...] = ((2, 0), (3, 1))
    course: str = "paper"
    rate_hz: float = 500.0


@dataclass(frozen=True, slots=True)
class Problem:
    """What a worker needs to cost one coordinate vector (plain data: it pickles)."""

    space: Space
    spec: CostSpec = field(default_factory=CostSpec)


@dataclass(frozen=True, slots=True)
class Evaluation:
    """One candidate's cost and, per experiment, its indicators and terms."""

    cost: float
    settings: dict[str, Any]
    experiments: dict[int | str, dict[str, Any]]
    """Per nominal experiment (its number) and per perturbed run (``"2 perturbed #0"``)."""
    error: str | None = None
    cpu_s: float = 0.0
    """Processor time the evaluation took in its worker (benchmarks)."""


class _AbandonedError(Exception):
    """Raised inside the desk loop to stop a hopeless run."""


class _Guard:
    """The controller as the desk sees it, abandoning the run once ``|e_x| > ABANDON_EX_M``."""

    def __init__(self, inner: Controller) -> None:
        self.inner = inner
        self.name = inner.name
        self.steps = 0

    def reset(self) -> None:
        self.steps = 0
        self.inner.reset()

    def step(
        self, state: PlanarState, reference: Reference, dt_s: float
    ) -> tuple[float, Diagnostics]:
        if not abs(reference.x_m - state.x_m) <= ABANDON_EX_M:  # also NaN
            raise _AbandonedError
        self.steps += 1
        return self.inner.step(state, reference, dt_s)


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value)


def experiment_terms(report: Mapping[str, Any]) -> dict[str, float] | None:
    """The five normalised terms of one experiment's indicator report; None if the robot was
    lost or an indicator is missing."""
    exp = EXPERIMENTS[int(report["experiment"])]
    s1, s2 = report["stage1"], report["stage2"]
    if report.get("lost"):
        return None
    values = (s1["ex_rmse_m"], s2["ex_rmse_m"], s1["ephi_rmse_rad"], s2["ephi_rmse_rad"],
              report["tau_tv_nm_per_s"])
    if not all(_finite(v) for v in values):
        return None
    t_r = s1["t_r_s"] if _finite(s1["t_r_s"]) else NOT_CONVERGED_FACTOR * exp.stage1_end_s
    t1, t2 = exp.stage1_end_s, exp.duration_s - exp.stage1_end_s
    ephi = math.sqrt((t1 * s1["ephi_rmse_rad"] ** 2 + t2 * s2["ephi_rmse_rad"] ** 2) / (t1 + t2))
    return {
        "t_r": t_r / T_R_NORM_S,
        "ex1": s1["ex_rmse_m"] / EX1_NORM_M,
        "ex2": s2["ex_rmse_m"] / EX2_NORM_M,
        "ephi": ephi / EPHI_NORM_RAD,
        "tau_tv": report["tau_tv_nm_per_s"] / TAU_TV_NORM_NM_PER_S,
    }


def _summary(report: Mapping[str, Any]) -> dict[str, Any]:
    """The indicators the cost reads, flat (for the gains file header and the JSON)."""
    s1, s2 = report["stage1"], report["stage2"]
    return {
        "t_r_s": s1["t_r_s"],
        "ex_rmse1_m": s1["ex_rmse_m"],
        "ex_rmse2_m": s2["ex_rmse_m"],
        "ephi_rmse1_rad": s1["ephi_rmse_rad"],
        "ephi_rmse2_rad": s2["ephi_rmse_rad"],
        "ex_max1_m": s1["ex_max_m"],
        "tau_tv_nm_per_s": report["tau_tv_nm_per_s"],
        "tau_max_nm": report["tau_max_nm"],
        "lost": bool(report.get("lost")),
    }


def run_candidate(
    controller: str, settings: Mapping[str, Any], spec: CostSpec, preset: str = "default"
) -> Evaluation:
    """Cost of ``controller`` from ``preset`` with ``settings`` (module docstring)."""
    settings = dict(settings)
    try:
        make_controller(controller, preset=preset, settings=settings)
    except (ConfigError, ValueError, ArithmeticError) as exc:
        return Evaluation(INVALID_COST, settings, {}, error=f"refused: {exc}")
    order = sorted(spec.experiments, key=lambda n: -EXPERIMENTS[n].speed_mps)
    samples = _perturbed_samples(spec)
    runs: list[tuple[int | str, int, Sample | None]] = [(n, n, None) for n in order]
    runs += [(f"{n} perturbed #{i}", n, samples[i]) for n, i in spec.perturbed]
    results: dict[int | str, dict[str, Any]] = {}
    lost = False
    for key, number, sample in runs:
        if lost:
            results[key] = {"lost": True, "skipped": True, "cost": SKIPPED_COST}
            continue
        results[key] = _one_experiment(controller, settings, preset, spec, number, sample)
        lost = bool(results[key]["lost"])
    total = sum(float(entry["cost"]) for entry in results.values())
    ordered = [*sorted(spec.experiments), *(key for key, _, _ in runs[len(order):])]
    return Evaluation(total, settings, {key: results[key] for key in ordered})


def _perturbed_samples(spec: CostSpec) -> list[Sample]:
    """The plant-family samples ``spec.perturbed`` names (indexes into base seed 1's draws)."""
    count = max((i for _, i in spec.perturbed), default=-1) + 1
    return draw_samples(PERTURBED_SEED, count) if count else []


def _one_experiment(
    controller: str, settings: Mapping[str, Any], preset: str, spec: CostSpec, number: int,
    sample: Sample | None = None,
) -> dict[str, Any]:
    """Indicators, terms and cost of one experiment on the nominal robot or on ``sample``
    (``lost`` says whether the robot was)."""
    guard = _Guard(make_controller(controller, preset=preset, settings=settings))
    setup = DeskSetup(experiment=number, course=spec.course, rate_hz=spec.rate_hz)
    if sample is not None:
        setup = replace(setup, plant_params=sample.plant(), height_scale=sample.height_scale)
    duration_s = EXPERIMENTS[number].duration_s
    try:
        report = run_experiment(guard, setup).report
    except _AbandonedError:
        survived_s = guard.steps / spec.rate_hz
        cost = LOST_PENALTY * (2.0 - min(survived_s / duration_s, 1.0))
        return {"lost": True, "abandoned": True, "survived_s": round(survived_s, 3), "cost": cost}
    except (ArithmeticError, ValueError) as exc:  # a numerical failure of the plant
        return {"lost": True, "error": str(exc), "cost": SKIPPED_COST}
    terms = experiment_terms(report)
    entry = _summary(report)
    if terms is None:
        survived_s = float(cast(float, report.get("sim_s") or 0.0))
        entry.update(lost=True, survived_s=round(survived_s, 3))
        entry["cost"] = LOST_PENALTY * (2.0 - min(survived_s / duration_s, 1.0))
    else:
        entry.update(terms=terms, cost=sum(terms.values()))
    return entry


def evaluate(problem: Problem, coords: Sequence[float]) -> Evaluation:
    """Cost of the candidate at ``coords`` of ``problem.space`` (what a worker runs)."""
    started = time.process_time()
    space = problem.space
    result = run_candidate(space.controller, space.decode(list(coords)), problem.spec,
                           space.preset)
    return replace(result, cpu_s=time.process_time() - started)
