"""``spherepilot-sim compare``: the paper's Tables 2-5 and Fig. 6-9 from the desk.

Every (experiment, controller) pair is one desk run (ideal sensing, the paper's course, 500 Hz),
run in parallel. The text output is one table per experiment (our indicators, the published
value beside each: Tables 2-4) and Table 5 (F-AIHSMC's improvement over each baseline, ours vs
the paper's). PID has no published values ("—" / null).
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sim_bridge.desk.experiment import DeskSetup, desk_experiment
from sim_bridge.desk.grid import Gains, GridJob, GridResult, run_grid, stderr_progress
from sim_bridge.studies.common import (
    check_controllers,
    check_workers,
    controller_gains,
    dump_json,
)

PAPER_TABLE = {1: 2, 2: 3, 3: 4}  # experiment -> the paper's table number


@dataclass(frozen=True, slots=True)
class CompareRun:
    """The grid's results (job order: experiment-major) and the gains each controller used."""

    results: list[GridResult]
    gains: dict[str, Gains]


def compare_jobs(experiments: Sequence[int], gains: Mapping[str, Gains], *,
                 keep_traces: bool = False) -> list[GridJob]:
    """One job per (experiment, controller), the controllers in ``gains`` order."""
    return [GridJob(name, DeskSetup(experiment=exp, course="paper", rate_hz=500.0,
                                    sensors="ideal"),
                    preset=g.preset, settings=g.settings, label=g.source,
                    keep_trace=keep_traces)
            for exp in experiments for name, g in gains.items()]


def run_compare(experiments: Sequence[int], controllers: Sequence[str], *,
                gains_dir: str | None = None, workers: int | None = None,
                keep_traces: bool = False, quiet: bool = True,
                gains: Mapping[str, Gains] | None = None) -> CompareRun:
    """Run the grid; ``keep_traces`` keeps the time series for figures. ``gains`` (per
    controller) replaces reading ``gains_dir``."""
    if gains is None:
        gains = controller_gains(check_controllers(controllers), gains_dir)
    jobs = compare_jobs(list(dict.fromkeys(experiments)), gains, keep_traces=keep_traces)
    progress = None if quiet else stderr_progress("compare")
    return CompareRun(run_grid(jobs, check_workers(workers), progress), dict(gains))


def reports(run: CompareRun) -> list[dict[str, Any]]:
    """Our indicator reports, each with ``gains`` (where its gains came from)."""
    out = []
    for r in run.results:
        report = {k: v for k, v in r.report.items() if k != "label"}
        report["gains"] = r.job.label
        out.append(report)
    return out


def compare_document(run: CompareRun) -> dict[str, Any]:
    """The ``--json`` document: ``{"rows": [...], "improvement": [...]}``."""
    from paper.tables import paper_results
    from sim_bridge.studies.improvement import improvement

    paper = paper_results()
    ours = reports(run)
    rows = [{"experiment": r["experiment"], "controller": r["controller"], "ours": r,
             "paper": paper.get((r["experiment"], r["controller"]))} for r in ours]
    return {"rows": rows, "improvement": improvement(ours, paper)}


def experiment_title(experiment: int) -> str:
    exp = desk_experiment(DeskSetup(experiment=experiment))
    return (f"experiment {experiment}: x_d = {exp.speed_mps:g} t, stage 1 0-{exp.stage1_end_s:g} s,"
            f" stage 2 to {exp.duration_s:g} s")


def compare_text(run: CompareRun, document: Mapping[str, Any] | None = None) -> str:
    """Tables 2-4 (one per experiment) and Table 5, as text."""
    from paper.indicator_table import format_table
    from paper.tables import paper_results
    from sim_bridge.studies.improvement import improvement_table

    document = document or compare_document(run)
    ours = [row["ours"] for row in document["rows"]]
    parts = ["gains: " + ", ".join(f"{name} {g.source}" for name, g in run.gains.items()),
             "desk: ideal sensing, paper course, 500 Hz; indicators on the true motion"]
    for exp in dict.fromkeys(r["experiment"] for r in ours):
        table = format_table([r for r in ours if r["experiment"] == exp], paper=paper_results())
        parts.append(f"Table {PAPER_TABLE[exp]} analogue, {experiment_title(exp)}\n{table}")
    parts.append("Table 5 analogue: F-AIHSMC's improvement over each baseline, ours vs paper\n"
                 + improvement_table(document["improvement"]))
    return "\n\n".join(parts)


def write_compare_figures(run: CompareRun, out_dir: str | Path,
                          prefix: str = "compare") -> list[Path]:
    """One 4-panel PNG per experiment (e_x, e_phi, speed, torque; controllers overlaid), like
    the paper's Fig. 6-9: ``<out_dir>/<prefix>-exp<N>.png``."""
    from paper.plots import plot_traces

    paths = []
    for exp in dict.fromkeys(r.job.setup.experiment for r in run.results):
        mine = [r for r in run.results if r.job.setup.experiment == exp and r.trace is not None]
        if not mine:
            continue
        arrivals = mine[0].report.get("feature_reached_s", {}) or {}
        reached = [t for t in arrivals.values() if t is not None]
        title = f"Desk, {experiment_title(exp)}"
        traces = {r.job.controller: r.trace for r in mine if r.trace is not None}
        paths.append(plot_traces(traces, Path(out_dir) / f"{prefix}-exp{exp}.png", title=title,
                                 features_s=reached))
    return paths


def main(args: argparse.Namespace) -> int:
    """``spherepilot-sim compare`` (parser in :mod:`sim_bridge.studies.cli`)."""
    run = run_compare(args.exp, args.controllers, gains_dir=args.gains_dir,  # progress: stderr
                      workers=args.workers, keep_traces=bool(args.out), quiet=False)
    document = compare_document(run)
    paths = write_compare_figures(run, args.out) if args.out else []
    if args.json:
        print(dump_json(document))
        return 0
    print(compare_text(run, document))
    for path in paths:
        print(f"figure written to {path}")
    return 0
