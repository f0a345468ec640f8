"""The tuning driver: exact budget, reproducibility, and the dask backend agreeing with the local
one. Experiment 1 only (the CostSpec test hook) to stay quick."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from sim_bridge.tuning.backends import ProcessBackend
from sim_bridge.tuning.cost import INVALID_COST, CostSpec, Problem, run_candidate
from sim_bridge.tuning.driver import TuneResult, evaluate_coords, initial_population, tune
from sim_bridge.tuning.space import search_space

SHORT = CostSpec(experiments=(1,), perturbed=())


@pytest.fixture(scope="module")
def pool() -> Iterator[ProcessBackend]:
    backend = ProcessBackend(2)
    yield backend
    backend.close()


@pytest.fixture(scope="module")
def first(pool: ProcessBackend) -> TuneResult:
    return tune("hsmc", budget=8, seed=5, backend=pool, spec=SHORT)


def test_given_a_budget_then_exactly_that_many_evaluations_run(first: TuneResult) -> None:
    # 5 initial members + 3 of the first generation's 5 trials
    assert first.evaluations == 8 and first.population == 5
    assert first.best.evaluation.cost <= first.baseline.evaluation.cost
    assert first.baseline.evaluation.settings["c1_per_s"] == 0.8  # member 0 is the preset


def test_the_progress_callback_counts_every_evaluation(pool: ProcessBackend) -> None:
    seen: list[tuple[int, float]] = []
    result = tune("pid", budget=3, seed=0, backend=pool, spec=SHORT,
                  progress=lambda n, best: seen.append((n, best)))
    assert result.evaluations == 3 and [n for n, _ in seen] == [1, 2, 3]
    assert seen[-1][1] == result.best.evaluation.cost


def test_given_the_same_seed_then_the_same_result(first: TuneResult,
                                                  pool: ProcessBackend) -> None:
    again = tune("hsmc", budget=8, seed=5, backend=pool, spec=SHORT)
    assert [r.evaluation.cost for r in again.records] == [
        r.evaluation.cost for r in first.records
    ]
    assert all(np.array_equal(a.coords, b.coords)
               for a, b in zip(again.records, first.records, strict=True))
    assert again.best.evaluation.settings == first.best.evaluation.settings


def test_refused_gains_cost_the_invalid_penalty() -> None:
    result = run_candidate("hsmc", {"a_rad_per_m": 40.0}, SHORT)
    assert result.cost == INVALID_COST and result.error


def test_the_dask_backend_gives_the_same_cost_as_the_process_backend(
    pool: ProcessBackend,
) -> None:
    distributed = pytest.importorskip("dask.distributed")
    from sim_bridge.tuning.backends import DaskBackend

    space = search_space("hsmc")
    problem = Problem(space, SHORT)
    coords = initial_population(space, 5, 2)[1:2]
    local = evaluate_coords(problem, coords, pool)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, host="127.0.0.1") as cluster:
        backend = DaskBackend(cluster.scheduler_address)
        try:
            remote = evaluate_coords(problem, coords, backend)
        finally:
            backend.close()
    assert [e.cost for e in remote] == [e.cost for e in local]
    assert [e.experiments for e in remote] == [e.experiments for e in local]
