"""Benchmark of ``spherepilot-sim tune``: cost evaluations per minute with two local worker
processes (the default budget is chosen from it: ``DEFAULT_BUDGET`` in sim_bridge/tuning/cli.py).

Figures per controller, each the median over ``repeats`` runs on an already started pool (the
steady rate of a long run, not the pool's start-up):

- ``NAME``: a short tuning run (budget 10: the preset, four Latin-hypercube members, five DE
  trials). Random candidates are often lost within a second, so this is optimistic for the late
  generations of a long run, where most candidates survive all 60 s of simulation.
- ``full_NAME``: candidates that survive every run of the cost (the preset; for fai-hsmc the
  paper's gains at alpha = 0.65 with CFE, the slowest realisation): the rate of late
  generations, the figure the budget is chosen from.
- ``cpu_NAME``: the short run's rate computed from the workers' processor time (what an idle
  machine would do; the machine is shared, so wall figures may be lower).
"""

from __future__ import annotations

import statistics
import time
from dataclasses import replace

import numpy as np

from sim_bridge.tuning.backends import ProcessBackend
from sim_bridge.tuning.cost import Problem
from sim_bridge.tuning.driver import evaluate_coords, tune
from sim_bridge.tuning.space import search_space

CONTROLLERS = ("hsmc", "fai-hsmc")


def _surviving(name: str, count: int) -> list[np.ndarray]:
    space = search_space(name)
    coords = space.preset_coords()
    if name == "fai-hsmc":  # the paper's gains survive at 0.65 (the tuned default's do not)
        coords = replace(space, preset="paper-alpha1").preset_coords()
        coords[space.names.index("alpha")] = 0.65
    return [coords] * count


def tune_evals_per_min(
    controllers: tuple[str, ...] = CONTROLLERS, *, budget: int = 10, repeats: int = 2,
    workers: int = 2,
) -> dict[str, float]:
    """Evaluations per minute with ``workers`` processes (module docstring for the keys)."""
    backend = ProcessBackend(workers)
    out: dict[str, float] = {}
    try:
        warm = search_space(controllers[0])
        evaluate_coords(Problem(warm), [warm.preset_coords()] * workers, backend)
        for name in controllers:
            wall, cpu, full = [], [], []
            for seed in range(repeats):
                t0 = time.perf_counter()
                result = tune(name, budget=budget, seed=seed, backend=backend)
                wall.append(60.0 * result.evaluations / (time.perf_counter() - t0))
                cpu_s = sum(r.evaluation.cpu_s for r in result.records) / result.evaluations
                cpu.append(60.0 * workers / cpu_s)
                batch = _surviving(name, 2 * workers)
                t0 = time.perf_counter()
                evaluate_coords(Problem(search_space(name)), batch, backend)
                full.append(60.0 * len(batch) / (time.perf_counter() - t0))
            out[name] = round(statistics.median(wall), 1)
            out[f"full_{name}"] = round(statistics.median(full), 1)
            out[f"cpu_{name}"] = round(statistics.median(cpu), 1)
    finally:
        backend.close()
    return out


if __name__ == "__main__":
    print(tune_evals_per_min())
