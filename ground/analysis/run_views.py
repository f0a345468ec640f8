"""What ``logs`` and the browser view show of the run catalog: one function each, so the
command line and the web page cannot drift apart."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ground.analysis.run_traces import run_experiment, run_features, run_profile, run_tlog
from ground.errors import GcsError, InputError
from ground.runlog import Run, RunCatalog, RunLogError


def find_run(catalog: RunCatalog, run_id: str) -> Run:
    """The run whose id is (or starts with) ``run_id``; InputError when there is none."""
    try:
        return catalog.show(run_id)
    except RunLogError as exc:
        raise InputError(str(exc)) from exc


def run_rows(runs: Sequence[Run]) -> list[dict[str, Any]]:
    """The rows of ``logs list --json`` (and ``GET /api/runs``), newest first."""
    return [{"id": r.id, "started": r.started, "ended": r.ended, "experiment": r.experiment,
             "controller": r.controller, "outcome": r.outcome,
             "converged": (r.indicators or {}).get("converged"),
             "tlog": None if r.tlog is None else str(r.tlog)} for r in runs]


def run_report(run: Run) -> dict[str, Any]:
    """The run's stored indicators, else computed from its tlog (e.g. an aborted run)."""
    if run.indicators:
        return dict(run.indicators)
    from ground.analysis.profile_metrics import profile_indicators
    from ground.analysis.telemetry import TelemetryError, telemetry_indicators

    profile = run_profile(run)
    try:
        if profile is not None:
            report = profile_indicators(run_tlog(run), profile.segments, profile=profile.to_json(),
                                        controller=run.controller or "",
                                        sysid=run.vehicle_sysid)
        else:
            report = telemetry_indicators(run_tlog(run), run_experiment(run),
                                          controller=run.controller, sysid=run.vehicle_sysid,
                                          features=run_features(run))
    except TelemetryError as exc:
        raise GcsError(f"run {run.id}: no indicators from its tlog: {exc}") from exc
    report["run_id"], report["tlog"] = run.id, str(run.tlog)
    return report


def export_run_csv(run: Run, out: Path) -> Path:
    """The run's trace (t, x, x_ref, errors, speed, phi, torque) as CSV at ``out``."""
    from ground.analysis.run_traces import traced_run
    from ground.analysis.telemetry import TelemetryError, export_csv

    try:
        return export_csv(traced_run(run), out)
    except TelemetryError as exc:
        raise GcsError(f"run {run.id}: cannot export: {exc}") from exc
