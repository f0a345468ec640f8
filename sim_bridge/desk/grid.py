"""Many desk experiments at once: a job list run over the cores with a process pool.

A :class:`GridJob` is plain data (controller name, preset, settings, :class:`DeskSetup`), so it
pickles to a worker process; each worker builds its own controller and rig, runs
:func:`~sim_bridge.desk.experiment.run_experiment` and sends back the indicator report (and, if
asked, the trace for plotting). Results come back in job order, so a run is reproducible whatever
the number of workers.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any

from onboard.control.gains_file import load_gains_file
from onboard.control.registry import make_controller
from paper.indicators import Trace
from sim_bridge.desk.experiment import DeskSetup, run_experiment

Settings = tuple[tuple[str, Any], ...]


@dataclass(frozen=True, slots=True)
class GridJob:
    """One desk run: ``controller`` from ``preset`` with ``settings``, on ``setup``.

    ``label`` names the run in reports (e.g. an ablation variant); ``keep_trace`` returns the
    time series too (for figures)."""

    controller: str
    setup: DeskSetup = field(default_factory=DeskSetup)
    preset: str = "default"
    settings: Settings = ()
    label: str = ""
    keep_trace: bool = False

    def build(self) -> Any:
        """A fresh controller for this job (raises ``ControllerConfigError`` if misconfigured)."""
        return make_controller(self.controller, preset=self.preset, settings=dict(self.settings))


@dataclass(frozen=True, slots=True)
class GridResult:
    """What one job produced: the indicator report, the trace if kept, whether it was lost."""

    job: GridJob
    report: dict[str, Any]
    lost: bool
    trace: Trace | None = None


@dataclass(frozen=True, slots=True)
class Gains:
    """Where a controller's gains come from: a preset plus settings, and a name to print."""

    preset: str = "default"
    settings: Settings = ()
    source: str = "default"


def gains_from_dir(controller: str, gains_dir: str | None) -> Gains:
    """``gains_dir/<controller>.toml`` when it exists (a gains file), else the default preset.

    Raises ``ValueError`` if the file names another controller."""
    if gains_dir is None:
        return Gains()
    path = os.path.join(gains_dir, f"{controller}.toml")
    if not os.path.isfile(path):
        return Gains()
    return gains_file(path, controller)


def gains_file(path: str, controller: str) -> Gains:
    """The gains file at ``path``; ``ValueError`` if it names another controller."""
    loaded = load_gains_file(path)
    if loaded.controller != controller:
        raise ValueError(f"gains file {path} is for {loaded.controller}, not {controller}")
    return Gains(loaded.preset, tuple(sorted(loaded.settings.items())), path)


def run_job(job: GridJob) -> GridResult:
    """Run one job in this process."""
    run = run_experiment(job.build(), job.setup)
    report = dict(run.report)
    if job.label:
        report["label"] = job.label
    return GridResult(job, report, run.lost, run.trace if job.keep_trace else None)


def check_jobs(jobs: Sequence[GridJob]) -> None:
    """Build every distinct controller once, so a bad preset or setting fails before any run."""
    for key in dict.fromkeys((j.controller, j.preset, j.settings) for j in jobs):
        GridJob(key[0], preset=key[1], settings=key[2]).build()


def default_workers() -> int:
    """One worker per core this process may use."""
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
               else (os.cpu_count() or 1))


def run_grid(jobs: Sequence[GridJob], workers: int | None = None,
             progress: Callable[[int, int], None] | None = None) -> list[GridResult]:
    """Run ``jobs`` on ``workers`` processes (None: one per core; 1: in this process).

    Results are in job order. ``progress(done, total)`` is called after each job."""
    workers = default_workers() if workers is None else workers
    if workers < 1:
        raise ValueError(f"--workers must be at least 1, got {workers}")
    check_jobs(jobs)
    total = len(jobs)
    if workers == 1 or total <= 1:
        out = []
        for i, job in enumerate(jobs):
            out.append(run_job(job))
            if progress:
                progress(i + 1, total)
        return out
    with ProcessPoolExecutor(max_workers=min(workers, total)) as pool:
        results = []
        for i, result in enumerate(pool.map(run_job, jobs, chunksize=1)):
            results.append(result)
            if progress:
                progress(i + 1, total)
        return results


def stderr_progress(what: str, *, tty: bool | None = None,
                    clock: Callable[[], float] = time.perf_counter) -> Callable[[int, int], None]:
    """A progress callback for stderr (never stdout: ``--json`` stays one document). On a
    terminal an updating ``compare: 12/48 runs, 35 s, ~105 s left`` line; otherwise the same
    line at every tenth of the runs; always a last ``what: N runs in S s`` line."""
    started = clock()
    tty = sys.stderr.isatty() if tty is None else tty
    shown = [0]  # the last tenth reported (not a terminal)

    def report(done: int, total: int) -> None:
        elapsed_s = clock() - started
        if done == total:
            print(f"{chr(13) if tty else ''}{what}: {total} runs in {elapsed_s:.1f} s"
                  + (" " * 12 if tty else ""), file=sys.stderr, flush=True)
            return
        left = f", ~{elapsed_s / done * (total - done):.0f} s left" if done else ""
        text = f"{what}: {done}/{total} runs, {elapsed_s:.0f} s{left}"
        if tty:
            print(f"\r{text}   ", end="", file=sys.stderr, flush=True)
        elif (tenth := done * 10 // total) > shown[0]:
            shown[0] = tenth
            print(text, file=sys.stderr, flush=True)

    return report
