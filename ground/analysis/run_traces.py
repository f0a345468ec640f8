"""A catalog run as telemetry saw it, for ``logs export``/``plot`` and the demo's plot: its tlog,
its experiment or speed profile, and the trace with the times worth marking."""

from __future__ import annotations

from collections.abc import Mapping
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
    from ground.experiment.profile import ProfileError, parse_profile

    try:
        return parse_profile({"name": stored.get("name", run.id),
                              "segment": stored.get("segments", [])},
                             Path(str(stored.get("path", run.id))))
    except ProfileError as exc:
        raise GcsError(f"run {run.id}: its stored profile is unreadable: {exc}") from exc


def traced_run(run: Run) -> Any:
    """The run as telemetry saw it: an experiment's ``TelemetryRun`` or a profile's
    ``ProfileRun`` (both have ``trace`` and ``vx_m_s``)."""
    return _load(run, run_profile(run))


def _load(run: Run, profile: Any) -> Any:
    from ground.analysis.profile_metrics import load_profile_run
    from ground.analysis.telemetry import load_run

    if profile is not None:
        return load_profile_run(run_tlog(run), profile.segments, sysid=run.vehicle_sysid)
    return load_run(run_tlog(run), run_experiment(run), sysid=run.vehicle_sysid)


def run_features(run: Run) -> Mapping[str, float]:
    """The features of the course the run drove on (``run --course``; paper when not said)."""
    from paper.course import COURSE_FEATURES

    course = (run.parameters or {}).get("course", "paper")
    return COURSE_FEATURES.get(str(course), COURSE_FEATURES["paper"])


def plot_traced_run(run: Run, out: Path) -> Path:
    """The run's error, pendulum, speed and torque panels as a PNG at ``out``: an experiment
    with the course features marked where reached (``telemetry.plot_runs``), a profile with its
    segment starts."""
    from ground.analysis.telemetry import plot_runs
    from paper.plots import plot_traces

    profile = run_profile(run)
    traced = _load(run, profile)
    label = run.controller or run.id
    if profile is None:
        return plot_runs({label: traced}, out, title=f"run {run.id}: experiment {run.experiment}",
                         features=run_features(run))
    starts = [begin for begin, _ in traced.bounds[1:] if begin <= traced.trace.t_s[-1]]
    return plot_traces({label: traced.trace}, out, title=f"run {run.id}: profile {profile.name}",
                       features_s=starts)
