"""Differential evolution (``scipy.optimize.differential_evolution``) under an EXACT budget.

Every objective evaluation goes through :class:`BudgetedMap`, DE's map-like ``workers``
(``updating="deferred"``: a whole generation is costed at once, in parallel). It evaluates at
most the remaining budget and pads the rest of a generation with :data:`UNEVALUATED` (such
trials never replace a population member); the generation callback stops DE once the budget is
spent. No polishing (it would evaluate outside the budget). ``tol = atol = 0``: DE does not stop
early on its own.

The initial population has ``S = clamp(budget // 10, 5, 15 N)`` members (about ten generations
whatever the budget; ``N`` dimensions): member 0 is the preset itself (its cost is the baseline,
and the best found is never worse than the preset), the others a Latin hypercube drawn from the
seed. Deterministic for a given seed and budget: DE's random stream is seeded, costs are
deterministic (ideal sensing) and results come back in population order from every backend.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import OptimizeResult, differential_evolution
from scipy.stats import qmc

from sim_bridge.tuning.backends import Backend
from sim_bridge.tuning.cost import CostSpec, Evaluation, Problem, evaluate
from sim_bridge.tuning.space import Space, search_space

UNEVALUATED = 1e12
"""DE's energy for trials beyond the budget (finite: keeps DE's statistics NaN-free)."""
MIN_POPULATION = 5

Progress = Callable[[int, float], None]
"""``progress(evaluations done, best cost so far)``."""


@dataclass(slots=True)
class Record:
    """One evaluated candidate, in evaluation order."""

    coords: np.ndarray
    evaluation: Evaluation


@dataclass(frozen=True, slots=True)
class TuneResult:
    """What a tuning run found (``records[0]`` is the preset when ``evaluations >= 1``)."""

    controller: str
    preset: str
    budget: int
    seed: int
    space: Space
    records: tuple[Record, ...]
    wall_s: float
    backend: str
    workers: int
    generations: int
    population: int

    @property
    def evaluations(self) -> int:
        return len(self.records)

    @property
    def best(self) -> Record:
        """The lowest cost (the first such, in evaluation order)."""
        return min(self.records, key=lambda r: r.evaluation.cost)

    @property
    def baseline(self) -> Record:
        return self.records[0]

    @property
    def failures(self) -> int:
        """Candidates the controller refused (cost 1000) or whose run raised."""
        return sum(1 for r in self.records if r.evaluation.error)


def population_size(budget: int, dims: int) -> int:
    """``clamp(budget // 10, 5, 15 dims)``."""
    return int(min(max(budget // 10, MIN_POPULATION), 15 * dims))


@dataclass(slots=True)
class BudgetedMap:
    """DE's ``workers``: evaluates at most ``budget`` candidates in all, in parallel."""

    problem: Problem
    backend: Backend
    budget: int
    progress: Progress | None = None
    records: list[Record] = field(default_factory=list)
    batches: int = 0

    @property
    def spent(self) -> bool:
        return len(self.records) >= self.budget

    def __call__(self, _func: Callable[..., Any], population: Any) -> list[float]:
        batch = [np.array(x, dtype=float) for x in population]
        take = max(0, min(len(batch), self.budget - len(self.records)))
        if not take:
            return [UNEVALUATED] * len(batch)
        self.batches += 1
        done_before = len(self.records)
        best = [min((r.evaluation.cost for r in self.records), default=np.inf)]
        finished = [0]

        def on_done(_index: int, evaluation: Evaluation) -> None:
            finished[0] += 1
            best[0] = min(best[0], evaluation.cost)
            if self.progress is not None:
                self.progress(done_before + finished[0], best[0])

        evaluations = self.backend.map(functools.partial(evaluate, self.problem), batch[:take],
                                       on_done)
        self.records.extend(Record(x, e) for x, e in zip(batch[:take], evaluations, strict=True))
        return [e.cost for e in evaluations] + [UNEVALUATED] * (len(batch) - take)


def _never(_x: np.ndarray) -> float:
    raise AssertionError("DE evaluated outside the budgeted map")


def initial_population(space: Space, size: int, seed: int) -> np.ndarray:
    """Member 0 the preset, the rest a seeded Latin hypercube (integers spread over
    ``[low - 0.5, high + 0.5)`` so that DE's rounding gives each value the same share)."""
    bounds = np.array(space.bounds(), dtype=float)
    integer = space.integrality()
    low, high = bounds[:, 0].copy(), bounds[:, 1].copy()
    low[integer] -= 0.499999
    high[integer] += 0.499999
    unit = qmc.LatinHypercube(d=len(space.dims), rng=np.random.default_rng(seed)).random(size - 1)
    rest = low + unit * (high - low)
    return np.vstack([space.preset_coords(), rest])


def tune(
    controller: str,
    *,
    budget: int,
    seed: int,
    backend: Backend,
    spec: CostSpec | None = None,
    onboard: bool = False,
    fractional_only: bool = False,
    progress: Progress | None = None,
    preset: str = "default",
) -> TuneResult:
    """Tune ``controller`` with exactly ``budget`` cost evaluations (module docstring);
    ``onboard`` and ``fractional_only`` as in :func:`search_space`."""
    if budget < 1:
        raise ValueError(f"the budget must be at least 1 evaluation, got {budget}")
    space = search_space(controller, onboard=onboard, fractional_only=fractional_only,
                         preset=preset)
    problem = Problem(space, spec or CostSpec())
    size = population_size(budget, len(space.dims))
    mapper = BudgetedMap(problem, backend, budget, progress)

    def stop(intermediate_result: OptimizeResult) -> None:
        if mapper.spent:
            raise StopIteration

    started = time.perf_counter()
    differential_evolution(
        _never,
        space.bounds(),
        maxiter=budget,
        init=initial_population(space, size, seed),
        tol=0.0,
        atol=0.0,
        rng=np.random.default_rng(seed),
        polish=False,
        updating="deferred",
        workers=mapper,
        integrality=space.integrality(),
        callback=stop,
    )
    return TuneResult(
        controller=controller,
        preset=space.preset,
        budget=budget,
        seed=seed,
        space=space,
        records=tuple(mapper.records),
        wall_s=time.perf_counter() - started,
        backend=backend.name,
        workers=backend.workers,
        generations=max(0, mapper.batches - 1),
        population=size,
    )


def evaluate_coords(
    problem: Problem, coords: Sequence[np.ndarray | Sequence[float]], backend: Backend
) -> list[Evaluation]:
    """Cost of given candidates on ``backend`` (no search; tests and benchmarks)."""
    fn = functools.partial(evaluate, problem)
    return list(backend.map(fn, [np.asarray(c, dtype=float) for c in coords], lambda i, r: None))
