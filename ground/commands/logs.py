"""``spherepilot-gcs logs {list,show,report,export,plot,compare}``: the run catalog and tlogs."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ground.analysis.run_traces import plot_traced_run, run_tlog
from ground.analysis.run_views import export_run_csv, find_run, run_report, run_rows
from ground.commands.common import emit, finite, open_catalog
from ground.errors import GcsError, InputError
from ground.runlog import Run


def list_runs(args: argparse.Namespace) -> int:
    with open_catalog(args) as catalog:
        rows = run_rows(catalog.list(args.limit))
    lines = [f"{'id':<22} {'started':<25} {'exp':>3}  {'controller':<10} outcome"]
    lines += [f"{r['id']:<22} {r['started']:<25} {r['experiment'] or 'prf'!s:>3}  "
              f"{r['controller'] or '?':<10} {r['outcome']}" for r in rows]
    emit(args, rows, "\n".join(lines) if rows else "no runs in the catalog")
    return 0


def show_run(args: argparse.Namespace) -> int:
    with open_catalog(args) as catalog:
        run = find_run(catalog, args.run)
    doc = run.to_json()
    human = "\n".join([
        f"run        {run.id}", f"started    {run.started}", f"ended      {run.ended or '-'}",
        f"outcome    {run.outcome}", f"vehicle    {run.vehicle_sysid} {run.vehicle}",
        f"experiment {run.experiment}", f"controller {run.controller or '?'}",
        f"tlog       {run.tlog}",
        *[f"{kind:<10} {', '.join(map(str, paths))}" for kind, paths in run.paths.items()
          if kind != "tlog"],
        f"converged  {(run.indicators or {}).get('converged', '-')}",
    ])
    emit(args, doc, human)
    return 0


def _first(run: Run, kind: str) -> Path | None:
    paths = run.paths.get(kind) or ()
    return paths[0] if paths else None


def report_run(args: argparse.Namespace) -> int:
    from ground.commands.demo import add_truth
    from ground.commands.run import format_report

    with open_catalog(args) as catalog:
        run = find_run(catalog, args.run)
    report = run_report(run)
    truth_log = args.truth_log or _first(run, "truth")
    if truth_log is not None and (args.truth_log or "truth" not in report):
        if report.get("segments") is not None or run.experiment not in (1, 2, 3):
            raise InputError(f"run {run.id}: the truth is compared for experiments 1-3 only")
        onboard = args.onboard_log or _first(run, "onboard-log")
        clock = str((run.parameters or {}).get("sim", "lockstep"))
        add_truth(report, Path(truth_log), None if onboard is None else Path(onboard), clock)
    emit(args, finite(report), format_report(report) + f"\nrun {run.id}")
    return 0


def export_run(args: argparse.Namespace) -> int:
    with open_catalog(args) as catalog:
        run = find_run(catalog, args.run)
        out = export_run_csv(run, Path(args.csv))
        catalog.attach(run.id, "export", out)
    emit(args, {"run_id": run.id, "csv": str(out)}, f"wrote {out}")
    return 0


def plot_run(args: argparse.Namespace) -> int:
    from ground.analysis.telemetry import TelemetryError

    with open_catalog(args) as catalog:
        run = find_run(catalog, args.run)
        tlog = run_tlog(run)
        out = Path(args.out) if args.out else tlog.with_suffix(".png")
        try:
            plot_traced_run(run, out)
        except TelemetryError as exc:
            raise GcsError(f"run {run.id}: cannot plot: {exc}") from exc
        catalog.attach(run.id, "plot", out)
    emit(args, {"run_id": run.id, "plot": str(out)}, f"wrote {out}")
    return 0


def compare_runs(args: argparse.Namespace) -> int:
    from ground.analysis.telemetry import compare, compare_table

    with open_catalog(args) as catalog:
        reports = [run_report(find_run(catalog, r)) for r in args.runs]
    emit(args, finite({"runs": args.runs, "rows": compare(reports)}), compare_table(reports))
    return 0


def add_logs_actions(actions: Any, subcommand: Any) -> None:
    """Register the ``logs`` actions; ``subcommand(actions, name, help, description)`` makes
    one parser with the common options."""
    from ground.commands.common import add_catalog_option

    def make(name: str, help_text: str) -> argparse.ArgumentParser:
        p: argparse.ArgumentParser = subcommand(actions, name, help_text,
                                                help_text[0].upper() + help_text[1:] + ".")
        add_catalog_option(p)
        return p

    p = make("list", "the runs in the catalog, newest first (incomplete ones too)")
    p.add_argument("--limit", type=int, default=None, metavar="N", help="at most N runs")
    p.set_defaults(handler=list_runs)
    p = make("show", "one run: times, outcome, parameters, files (the tlog)")
    p.add_argument("run", metavar="RUN", help="run id or a unique prefix of it")
    p.set_defaults(handler=show_run)
    p = make("report", "a run's indicators beside the paper's values (and the truth's)")
    p.add_argument("run", metavar="RUN")
    p.add_argument("--truth-log", metavar="FILE", default=None,
                   help="the simulator's truth log of the run (spherepilot-sim serve "
                        "--truth-log); default: the one kept with a demo run")
    p.add_argument("--onboard-log", metavar="FILE", default=None,
                   help="the vehicle's onboard log of the run (.splog) for the estimation "
                        "error at every tick (default: the demo's; else telemetry's)")
    p.set_defaults(handler=report_run)
    p = make("export", "a run's trace (t, x, x_ref, errors, torque) as CSV (experiment or "
                       "profile run)")
    p.add_argument("run", metavar="RUN")
    p.add_argument("--csv", required=True, metavar="FILE")
    p.set_defaults(handler=export_run)
    p = make("plot", "a run's error, pendulum, speed and torque panels as PNG (experiment: the "
                     "course features marked; profile: the segment starts)")
    p.add_argument("run", metavar="RUN")
    p.add_argument("--out", metavar="FILE.png", help="default: next to the run's tlog")
    p.set_defaults(handler=plot_run)
    p = make("compare", "F-AIHSMC against the baselines (the paper's Table 5) over runs")
    p.add_argument("runs", nargs="+", metavar="RUN")
    p.set_defaults(handler=compare_runs)
