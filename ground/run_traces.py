"""A catalog run as telemetry saw it, for ``logs export``/``plot`` and the demo's plot: its tlog,
its experiment or speed profile, and the trace with the times worth marking."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ground.errors import GcsError, InputError
from ground.runlog import Run


def run_tlog(run: Run) -> Path:
    """The run's tlog; GcsError if it is not on disk."""
    if run.tlog is None or not run.tlog.is_file():
        raise GcsError(f"run {run.id} has no tlog on disk ({run.tlog})")
    return run.tlog


def run_experiment(run: Run) -> int:
    """The paper's experiment the run drove; InputError for any other run."""
    if run.experiment not in (1, 2, 3):
        raise InputError(f"run {run.id} is not one of the paper's experiments 1-3")
    return int(run.experiment)  # type: ignore[arg-type]


def run_profile(run: Run) -> Any:
    """The run's speed profile (``run --profile``), None for an experiment run."""
    stored = (run.parameters or {}).get("profile")
    if not isinstance(stored, dict) or run.experiment in (1, 2, 3):
        return None
    from ground.profile import ProfileError, parse_profile

    try:
        return parse_profile({"name": stored.get("name", run.id),
                              "segment": stored.get("segments", [])},
                             Path(str(stored.get("path", run.id))))
    except ProfileError as exc:
        raise GcsError(f"run {run.id}: its stored profile is unreadable: {exc}") from exc


def traced_run(run: Run) -> tuple[Any, str, list[float]]:
    """The run as telemetry saw it (an experiment's or a profile's), the plot title and the
    times to mark (the course features reached, or the profile's segment starts)."""
    from ground.analysis.profile_metrics import load_profile_run
    from ground.analysis.telemetry import PAPER_FEATURES, feature_times_s, load_run

    profile = run_profile(run)
    if profile is not None:
        segments = load_profile_run(run_tlog(run), profile.segments, sysid=run.vehicle_sysid)
        starts = [begin for begin, _ in segments.bounds[1:] if begin <= segments.trace.t_s[-1]]
        return segments, f"run {run.id}: profile {profile.name}", starts
    experiment = load_run(run_tlog(run), run_experiment(run), sysid=run.vehicle_sysid)
    reached = [t for t in feature_times_s(experiment.trace, PAPER_FEATURES).values()
               if t is not None]
    return experiment, f"run {run.id}: experiment {run.experiment}", reached


def plot_traced_run(run: Run, out: Path) -> Path:
    """The run's error, pendulum, speed and torque panels as a PNG at ``out`` (the times of
    :func:`traced_run` marked)."""
    from ground.analysis.plots import plot_traces

    traced, title, marks = traced_run(run)
    return plot_traces({run.controller or run.id: traced.trace}, out, title=title,
                       features_s=marks)
