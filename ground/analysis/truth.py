"""Indicators FROM THE SIMULATOR'S TRUTH beside those from telemetry, and the estimation error.

Inputs: the truth log ``spherepilot-sim serve --truth-log FILE`` writes (one row per plant
step: ``t_s``, ``x_m``, ``xd_m_s``, ``phi_rad``, ``motor_torque_nm``, ...; ``t_s`` is the
simulator's time, ``step / rate_hz``, the state AFTER that step), the run as telemetry saw it
(:class:`~ground.analysis.telemetry.TelemetryRun`) and the vehicle's estimate: the onboard log
(every control tick: ``t_s``, ``x_m``, ``xd_m_s``, ``phi_rad``, ``torque_nm``) or, without it,
telemetry (LOCAL_POSITION_NED x and vx, ATTITUDE pitch).

Time base. In lockstep the simulator steps once per torque command and the vehicle's clock
counts the same control periods (tick k is at ``k / rate_hz`` and reads the sensors of the
simulator's state after step k), so vehicle time IS simulated time: offset 0. On the wall clock
(``--realtime``) the two start apart; the offset is then found by matching the vehicle's torque
command with the truth's applied torque (which lags it by one period in either clock), which
needs the onboard log. The torque lag is measured and reported in both cases as a check.

The truth's run starts at the telemetry's t = 0 and ends where the telemetry's does (the
experiment's end, or where the vehicle left AUTO). Its references are the experiment's
``x_d = v t`` from the TRUE start position (as the desk's) and the vehicle's own ``phi_ref``
(telemetry); its torque is the truth's applied motor torque (every step, so ``tau_tv`` is not
the lower bound telemetry gives). A pendulum past :data:`LOST_PHI_RAD` (the desk's 150 deg)
anywhere after the start is a LOST robot: the truth's run stops there and is not converged,
whatever telemetry says; ``lost_phase`` says whether it happened during the experiment or
after it (HOLD and disarm: the robot is still ours to keep).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ground.analysis.telemetry import TelemetryRun, feature_times_s
from ground.runlog.splog import SplogError, read_splog
from paper.course import PAPER_FEATURES
from paper.indicators import DEFAULT_BAND, Band, Trace, indicators

LOST_PHI_RAD = math.radians(150.0)
"""A pendulum beyond this is a lost robot (``sim_bridge/desk/experiment.py`` LOST_PHI_RAD)."""
TRUTH_COLUMNS = ("t_s", "x_m", "xd_m_s", "phi_rad", "motor_torque_nm")
ESTIMATE_COLUMNS = ("t_s", "x_m", "xd_m_s", "phi_rad", "torque_nm")
LAG_SEARCH_S = 0.05
"""Lockstep: the torque lag is looked for within this (it is one period by construction)."""
REALTIME_SEARCH_S = 120.0
SAME_RUN_TORQUE_NM = 0.1
"""Median |command - applied torque| above this: the truth log is another run's (the same
run's agree to float32 rounding; another run's differed by 0.46 N m)."""
_COARSE_S = 0.01


class TruthError(ValueError):
    """The truth (or onboard) log cannot be used (one line: what is wrong, what to do)."""


@dataclass(frozen=True, slots=True)
class States:
    """A time series of the robot's state (simulator's truth or vehicle's estimate), SI."""

    t_s: np.ndarray
    x_m: np.ndarray
    xd_m_s: np.ndarray
    phi_rad: np.ndarray
    torque_nm: np.ndarray
    source: str
    path: str = ""
    damage: str | None = None
    rate_hz: float | None = None


def _read_states(path: str | Path, names: tuple[str, ...], what: str, source: str) -> States:
    try:
        log = read_splog(path)
    except SplogError as exc:
        raise TruthError(f"{what}: {exc}") from None
    missing = [n for n in names if n not in log.columns]
    if missing:
        raise TruthError(f"{what} {path} lacks column(s) {', '.join(missing)}: is it a "
                         f"{what}?")
    if log.rows < 2:
        raise TruthError(f"{what} {path} has {log.rows} valid row(s)"
                         + (f" ({log.damage})" if log.damage else "")
                         + ": the run left nothing to compare")
    t = log.columns["t_s"]
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0.0):
        raise TruthError(f"{what} {path}: t_s is not strictly increasing (damaged log?)")
    rate = log.meta.get("rate_hz")
    x, xd, phi, tau = (log.columns[n] for n in names[1:])
    return States(t, x, xd, phi, tau, source=source, path=str(path), damage=log.damage,
                  rate_hz=float(rate) if isinstance(rate, int | float)
                  else float(1.0 / np.median(np.diff(t))))


def read_truth(path: str | Path) -> States:
    """The simulator's truth log (TruthError for a missing, foreign or empty file)."""
    return _read_states(path, TRUTH_COLUMNS, "truth log", "truth")


def read_onboard_estimate(path: str | Path) -> States:
    """The vehicle's estimate at every control tick from its onboard log."""
    return _read_states(path, ESTIMATE_COLUMNS, "onboard log", "onboard-log")


def telemetry_estimate(run: TelemetryRun) -> States:
    """The vehicle's estimate as telemetry carried it (vehicle time, absolute position)."""
    tr = run.trace
    return States(tr.t_s + run.start.boot_s, tr.x_m + run.start.x_m, np.asarray(run.vx_m_s),
                  tr.phi_rad, tr.torque_nm, source="telemetry")


def torque_lag_s(est: States, truth: States, around_s: float = 0.0,
                 search_s: float = LAG_SEARCH_S) -> float | None:
    """The lag L (s) that best matches the truth's applied torque at ``t + L`` with the
    vehicle's command at ``t`` (least absolute difference over commanded samples), searched in
    ``around_s +- search_s``; None without a non-zero command."""
    busy = np.isfinite(est.torque_nm) & (np.abs(est.torque_nm) > 1e-6)
    if np.count_nonzero(busy) < 10:
        return None
    t, tau = est.t_s[busy], est.torque_nm[busy]
    period = 1.0 / (truth.rate_hz or 500.0)

    def cost(lags: np.ndarray, step: int) -> np.ndarray:
        ts, taus = t[::step], tau[::step]
        out = np.empty(lags.size)
        for i, lag in enumerate(lags):
            at = ts + lag
            inside = (at >= truth.t_s[0]) & (at <= truth.t_s[-1])
            out[i] = (np.mean(np.abs(np.interp(at[inside], truth.t_s, truth.torque_nm)
                                     - taus[inside])) if np.count_nonzero(inside) > 0.5 *
                      ts.size else math.inf)
        return out

    if search_s > 10 * _COARSE_S:  # coarse pass on every 10th sample, then refine
        coarse = np.arange(around_s - search_s, around_s + search_s, _COARSE_S)
        around_s, search_s = float(coarse[int(np.argmin(cost(coarse, 10)))]), 2 * _COARSE_S
    lags = around_s + period * np.arange(-round(search_s / period), round(search_s / period) + 1)
    costs = cost(lags, 1)
    return float(lags[int(np.argmin(costs))]) if np.isfinite(costs).any() else None


def clock_offset_s(est: States, truth: States, clock: str) -> dict[str, Any]:
    """How vehicle time maps onto simulated time (``sim = vehicle + offset_s``) and the
    measured torque lag (one period expected)."""
    period = 1.0 / (truth.rate_hz or 500.0)
    if clock == "lockstep":
        lag = torque_lag_s(est, truth) if est.source == "onboard-log" else None
        return {"clock": clock, "offset_s": 0.0, "method": "same control-period count",
                "torque_lag_s": lag, "period_s": period}
    if est.source != "onboard-log":
        raise TruthError("on the wall clock the truth can only be aligned with the onboard "
                         "log (torque matching); it is missing")
    lag = torque_lag_s(est, truth, 0.0, REALTIME_SEARCH_S)
    if lag is None:
        raise TruthError("cannot align the truth with the onboard log: no torque was commanded")
    return {"clock": clock, "offset_s": lag - period, "method": "torque matching",
            "torque_lag_s": lag, "period_s": period}


def check_same_run(truth: States, t_s: np.ndarray, tau_nm: np.ndarray, offset_s: float,
                   tolerance_nm: float = SAME_RUN_TORQUE_NM) -> float | None:
    """The median |command - applied torque one period later| (N m) over the vehicle's
    torque samples (telemetry's ``tau_nm``); TruthError when it exceeds ``tolerance_nm``: the
    truth log is not this run's. None without commanded samples."""
    period = 1.0 / (truth.rate_hz or 500.0)
    at = t_s + offset_s + period
    use = np.isfinite(tau_nm) & (np.abs(tau_nm) > 1e-6) & (at >= truth.t_s[0]) & (
        at <= truth.t_s[-1])
    if np.count_nonzero(use) < 10:
        return None
    miss = float(np.median(np.abs(tau_nm[use] - np.interp(at[use], truth.t_s,
                                                            truth.torque_nm))))
    if miss > tolerance_nm:
        raise TruthError(f"the truth log {truth.path} does not match this run (its torque "
                         f"differs from the vehicle's commands by {miss:.2f} N m, median): "
                         "give the truth log of this run")
    return miss


def lost_at(truth: States, from_s: float) -> float | None:
    """Simulated time of the first truth sample at or after ``from_s`` whose pendulum is past
    :data:`LOST_PHI_RAD` (or not finite); None if the robot was kept."""
    after = truth.t_s >= from_s
    bad = after & ~(np.abs(truth.phi_rad) <= LOST_PHI_RAD)
    hits = np.flatnonzero(bad)
    return float(truth.t_s[hits[0]]) if hits.size else None


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def estimation_error(est: States, truth: States, start_s: float, end_s: float,
                     offset_s: float = 0.0) -> dict[str, Any]:
    """RMS, p99 and max of estimate minus truth for ``x``, ``xd`` and ``phi`` over vehicle
    times ``[start_s, end_s]``; the truth is interpolated at ``t + offset_s``."""
    keep = (est.t_s >= start_s) & (est.t_s <= end_s)
    at = est.t_s[keep] + offset_s
    keep[keep] = (at >= truth.t_s[0]) & (at <= truth.t_s[-1])
    at = est.t_s[keep] + offset_s
    out: dict[str, Any] = {"source": est.source, "samples": int(at.size),
                           "window_s": [float(start_s), float(end_s)]}
    for name, unit in (("x", "m"), ("xd", "m_s"), ("phi", "rad")):
        col = {"x": "x_m", "xd": "xd_m_s", "phi": "phi_rad"}[name]
        err = getattr(est, col)[keep] - np.interp(at, truth.t_s, getattr(truth, col))
        err = _wrap(err) if name == "phi" else err
        finite = np.isfinite(err)
        stats = (None, None, None) if not finite.any() or not finite.all() else (
            float(np.sqrt(np.mean(err**2))), float(np.percentile(np.abs(err), 99.0)),
            float(np.max(np.abs(err))))
        out.update({f"{name}_rms_{unit}": stats[0], f"{name}_p99_{unit}": stats[1],
                    f"{name}_max_{unit}": stats[2]})
    return out


def truth_indicators(truth: States, run: TelemetryRun, offset_s: float = 0.0, *,
                     controller: str = "", features: Mapping[str, float] = PAPER_FEATURES,
                     band: Band = DEFAULT_BAND) -> dict[str, Any]:
    """The indicator JSON (same schema as telemetry's, ``source`` = ``truth``) of the run as
    the simulator saw it (module docstring), with ``lost`` and ``lost_at_s``."""
    exp = run.experiment
    t0 = run.start.boot_s + offset_s
    t_end = t0 + float(run.trace.t_s[-1])
    if truth.t_s[-1] < t0:
        raise TruthError(f"the truth log {truth.path} ends at t = {truth.t_s[-1]:.2f} s, "
                         f"before the run started (t = {t0:.2f} s): not this run's log?")
    lost_s = lost_at(truth, t0)
    stop = t_end if lost_s is None else min(t_end, lost_s)
    keep = (truth.t_s >= t0) & (truth.t_s <= stop + 1e-9)
    if np.count_nonzero(keep) < 2:
        raise TruthError(f"the truth log {truth.path} has fewer than two samples in the run")
    t = truth.t_s[keep] - t0
    x0 = float(np.interp(t0, truth.t_s, truth.x_m))
    x = truth.x_m[keep] - x0
    phi_ref = np.interp(t, run.trace.t_s, run.trace.phi_ref_rad)
    trace = Trace(t, x, exp.speed_mps * t, truth.phi_rad[keep], phi_ref,
                  truth.torque_nm[keep])
    covered = bool(truth.t_s[-1] >= t_end - 2.0 / (truth.rate_hz or 500.0))
    details = {
        "lost": lost_s is not None,
        "lost_at_s": None if lost_s is None else lost_s - t0,
        "lost_phase": None if lost_s is None else ("experiment" if lost_s <= t_end
                                                   else "stopping"),
        "feature_reached_s": feature_times_s(trace, features),
        "truth_log": {"path": truth.path, "samples": int(t.size), "rate_hz": truth.rate_hz,
                      "start_sim_s": t0, "start_x_m": x0,
                      "covers_run": covered, "damage": truth.damage},
        "wall_s": run.wall_s,
    }
    report = indicators(trace, exp, features=features, band=band, controller=controller,
                        source="truth", extra=details)
    if lost_s is not None or not run.complete or not covered:
        report["converged"] = False
    return report


def truth_report(truth: States, run: TelemetryRun, estimate: States | None, *, clock: str,
                 controller: str = "", features: Mapping[str, float] = PAPER_FEATURES,
                 band: Band = DEFAULT_BAND,
                 torque_samples: tuple[np.ndarray, np.ndarray] | None = None) -> dict[str, Any]:
    """What the demo adds to the telemetry report: ``truth`` (indicators), ``estimation_error``
    over the analysed run (up to a loss), ``lost``, ``lost_at_s`` and ``truth_alignment``.
    ``torque_samples`` (vehicle time, command: telemetry's ``tau_nm``) check that the truth
    log is this run's (:func:`check_same_run`)."""
    est = estimate if estimate is not None else telemetry_estimate(run)
    alignment = clock_offset_s(est, truth, clock)
    offset = float(alignment["offset_s"])
    if torque_samples is not None:
        alignment["torque_mismatch_nm"] = check_same_run(truth, *torque_samples, offset)
    report = truth_indicators(truth, run, offset, controller=controller, features=features,
                              band=band)
    start = run.start.boot_s
    end = start + float(run.trace.t_s[-1])
    if report["lost_at_s"] is not None:
        end = min(end, start + float(report["lost_at_s"]))
    return {"truth": report, "estimation_error": estimation_error(est, truth, start, end, offset),
            "lost": report["lost"], "lost_at_s": report["lost_at_s"],
            "truth_alignment": alignment}


def _num(value: Any, scale: float = 1.0) -> str:
    return "—" if value is None else f"{value * scale:.3g}"


def format_truth_notes(report: Mapping[str, Any]) -> str:
    """The lines under the demo's table: the estimation error and, loudly, a lost robot."""
    err = report.get("estimation_error") or {}
    lines = [f"estimation error ({err.get('source', '?')} - truth, {err.get('samples', 0)} "
             f"samples): x RMS {_num(err.get('x_rms_m'))} max {_num(err.get('x_max_m'))} m; "
             f"xd RMS {_num(err.get('xd_rms_m_s'))} max {_num(err.get('xd_max_m_s'))} m/s; "
             f"phi RMS {_num(err.get('phi_rms_rad'), 180 / math.pi)} max "
             f"{_num(err.get('phi_max_rad'), 180 / math.pi)} deg"]
    if report.get("lost"):
        at = report.get("lost_at_s")
        phase = (report.get("truth") or {}).get("lost_phase")
        when = " after the experiment, while stopping" if phase == "stopping" else ""
        seen = " (telemetry converged: it did NOT see it)" if report.get("converged") else ""
        lines.append(f"LOST: the truth's pendulum passed {math.degrees(LOST_PHI_RAD):.0f} deg "
                     f"at t = {_num(at)} s{when}{seen}")
    return "\n".join(lines)


def truth_check(truth: States, estimate: States, *, clock: str) -> dict[str, Any]:
    """For a run without the experiment's indicators (a speed profile): ``lost`` (from the
    first commanded torque on, in vehicle time), ``estimation_error`` over the commanded span
    and ``truth_alignment``."""
    alignment = clock_offset_s(estimate, truth, clock)
    offset = float(alignment["offset_s"])
    busy = np.flatnonzero(np.isfinite(estimate.torque_nm) & (np.abs(estimate.torque_nm) > 1e-6))
    if busy.size == 0:
        raise TruthError("the onboard log has no commanded torque: was the robot armed?")
    start, end = float(estimate.t_s[busy[0]]), float(estimate.t_s[busy[-1]])
    lost_s = lost_at(truth, start + offset)
    lost = None if lost_s is None else lost_s - offset
    error = estimation_error(estimate, truth, start, end if lost is None else min(end, lost),
                             offset)
    return {"estimation_error": error, "lost": lost is not None,
            "lost_at_s": None if lost is None else lost - start, "truth_alignment": alignment}
