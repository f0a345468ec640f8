"""Indicators of a speed-profile run (``run --profile``) FROM TELEMETRY, against the vehicle's own
reference.

t = 0 and the reference are found as for the paper's experiments (``telemetry.py``: the first
AUTO-armed HEARTBEAT, the jump of ``v_ref_m_s`` to the first segment's speed refined from
``x_ref_m``; ``x_ref_m`` and ``phi_ref`` from NAMED_VALUE_FLOAT), and the run ends where the
vehicle left AUTO or its reference stopped (the vehicle switches to HOLD after the last
segment). Without ``x_ref_m`` the reference is the profile itself on a step reference.

Segment boundaries follow the vehicle's rule: a timed segment ends T seconds after it began, a
distance segment where the REFERENCE has advanced D metres since it began (between samples
the reference is taken to move at the segment's speed, see :func:`segment_bounds`); a segment
is completed when it ends by the end of the run (``END_TOLERANCE_S``). Per segment:
``t_r_s``, the time from the segment's start until ``|e_x|`` enters the band and stays there
for ``hold_s`` (:func:`metrics.convergence_time_s`, the hold ending within the segment; ``None``
= not converged), and the segment's e_x / e_phi max and RMSE over ``[start_s, end_s)``. Per
run: e_x / e_phi max and RMSE, ``tau_max_nm`` and ``tau_tv_nm_per_s`` (at the NAMED_VALUE_FLOAT
rate, so lower bounds, as for the experiments). After the last segment the vehicle's HOLD
restarts the reference at the robot, so only the samples up to the mission end are used.
``converged``: every segment completed and converged and the robot was never lost.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ground.analysis.telemetry import (
    END_TOLERANCE_S,
    Start,
    find_start,
    mission_end,
    reference_x,
    resample,
    samples_in_run,
)
from ground.analysis.telemetry_log import TelemetryError, TelemetryLog, read_telemetry
from paper.indicators import (
    DEFAULT_BAND,
    Band,
    Trace,
    convergence_time_s,
    stage_indicators,
    torque_indicators,
    tracking_errors,
)
from paper.text_table import table

REACH_TOL_M = 1e-3
"""A reference this close to a distance segment's end has reached it (float32 telemetry)."""

__all__ = ["ProfileRun", "SegmentSpec", "build_profile_run", "format_profile_report",
           "load_profile_run", "profile_indicators"]


class SegmentSpec(Protocol):
    """A profile segment (``ground.experiment.profile.Segment``): exactly one of the lengths is
    set."""

    @property
    def speed_m_s(self) -> float: ...
    @property
    def duration_s(self) -> float | None: ...
    @property
    def distance_m(self) -> float | None: ...


@dataclass(frozen=True, slots=True)
class ProfileRun:
    """The profile as telemetry saw it: the trace (x from the start position, t from 0) and
    per segment ``(start_s, end_s)`` (:func:`segment_bounds`; past the log's end = not reached
    or not completed)."""

    trace: Trace
    vx_m_s: np.ndarray
    start: Start
    bounds: tuple[tuple[float, float], ...]
    complete: bool
    left_auto_s: float | None
    signals: dict[str, str]
    wall_s: float
    sysid: int
    vehicle: str


def _nominal_knots(segments: Sequence[SegmentSpec]) -> tuple[np.ndarray, np.ndarray]:
    """(t, x) from (0, 0) at every segment end of the profile on a step reference."""
    knots_t, knots_x = [0.0], [0.0]
    for seg in segments:
        length = seg.duration_s if seg.duration_s is not None else \
            float(seg.distance_m or 0.0) / seg.speed_m_s
        knots_t.append(knots_t[-1] + length)
        knots_x.append(knots_x[-1] + seg.speed_m_s * length)
    return np.array(knots_t), np.array(knots_x)


def _vehicle_reference(log: TelemetryLog, start: Start,
                       segments: Sequence[SegmentSpec]) -> tuple[np.ndarray, np.ndarray]:
    """The vehicle's reference as sent, ``(t, x)`` from ``(0, 0)`` at the start (the profile's
    nominal knots without ``x_ref_m``)."""
    named = log.named.get("x_ref_m")
    if named is not None:
        t, x = named.in_epoch(start.epoch)
        keep = t > start.boot_s
        if np.any(keep):
            return (np.concatenate(([0.0], t[keep] - start.boot_s)),
                    np.concatenate(([0.0], x[keep] - start.x_m)))
    return _nominal_knots(segments)


def segment_bounds(ref_t: np.ndarray, ref_x: np.ndarray, segments: Sequence[SegmentSpec]
                   ) -> tuple[tuple[float, float], ...]:
    """``(start_s, end_s)`` per segment by the vehicle's rule (module docstring) from its
    reference samples ``(ref_t, ref_x)`` while in AUTO (after it the reference is HOLD's).

    Between samples the reference moves at the segment's speed (the step reference): a segment
    begins at ``x0`` = the last sample before it plus ``v_prev`` times the time since, and a
    distance segment ends ``(x0 + D - x) / v`` after the last point below ``x0 + D`` (never past
    a sample that reached it). Past the last sample it is extrapolated the same way, so a
    segment the samples do not cover ends after them: the caller decides what was completed."""
    out: list[tuple[float, float]] = []
    begin, x0, v_prev = 0.0, 0.0, 0.0
    for seg in segments:
        j = int(np.searchsorted(ref_t, begin, side="right")) - 1
        if out:
            x0 = float(ref_x[j]) + v_prev * (begin - float(ref_t[j]))
        if seg.duration_s is not None:
            end = begin + seg.duration_s
        else:
            target = x0 + float(seg.distance_m or 0.0)
            after = ref_t > begin
            pts_t = np.concatenate(([begin], ref_t[after]))
            pts_x = np.concatenate(([x0], ref_x[after]))
            hits = np.flatnonzero(pts_x >= target - REACH_TOL_M)
            i = int(hits[0]) if hits.size else pts_t.size
            below = max(i - 1, 0)
            end = float(pts_t[below]) + max(0.0, target - float(pts_x[below])) / seg.speed_m_s
            if i < pts_t.size:
                end = min(end, float(pts_t[i]))
        out.append((begin, end))
        begin, v_prev = end, float(seg.speed_m_s)
    return tuple(out)


def build_profile_run(log: TelemetryLog, segments: Sequence[SegmentSpec]) -> ProfileRun:
    """The profile's trace from ``log`` (see the module docstring)."""
    if not segments:
        raise TelemetryError("a profile needs at least one segment")
    speeds = [float(s.speed_m_s) for s in segments]
    start = find_start(log, speeds[0])
    left = mission_end(log, start, min(speeds))
    t_pos, x_pos = log.x_m.in_epoch(start.epoch)
    keep = samples_in_run(log, start, left if left is not None else math.inf)
    t_b = t_pos[keep]
    t = t_b - start.boot_s
    pitch = resample(log.pitch_rad, start.epoch, -math.inf, t_b)
    if pitch is None:
        raise TelemetryError("no ATTITUDE in the tlog: the pendulum angle is needed")
    x_ref, x_ref_source = reference_x(log, start, t_b, speeds[0])
    x_ref = x_ref - start.x_m
    ref_t, ref_x = _vehicle_reference(log, start, segments)
    if x_ref_source != "x_ref_m":
        x_ref, x_ref_source = np.interp(t, ref_t, ref_x), "profile (no x_ref_m)"
    phi_ref = resample(log.named.get("phi_ref"), start.epoch, start.boot_s, t_b)
    tau = resample(log.named.get("tau_nm"), start.epoch, start.boot_s, t_b)
    _, vx = log.vx_m_s.in_epoch(start.epoch)
    _, wall = log.wall_s.in_epoch(start.epoch)
    trace = Trace(t, x_pos[keep] - start.x_m, x_ref, pitch,
                  np.zeros_like(t) if phi_ref is None else phi_ref,
                  np.full_like(t, np.nan) if tau is None else tau)
    in_auto = ref_t <= (math.inf if left is None else left - start.boot_s) + 1e-6  # then HOLD
    bounds = segment_bounds(ref_t[in_auto], ref_x[in_auto], segments)
    last = float(t[-1])
    complete = all(end <= last + END_TOLERANCE_S for _, end in bounds)
    signals = {"start": start.method, "x_ref": x_ref_source,
               "phi_ref": "phi_ref" if phi_ref is not None else "0 (no phi_ref)",
               "torque": "tau_nm" if tau is not None else "none (no tau_nm)"}
    return ProfileRun(trace, vx[keep], start, bounds, complete,
                      None if left is None else float(left - start.boot_s), signals,
                      float(wall[keep][-1] - wall[keep][0]), log.sysid, log.vehicle)


def load_profile_run(tlog: str | Path, segments: Sequence[SegmentSpec], *,
                     sysid: int | None = None) -> ProfileRun:
    """:func:`build_profile_run` on the telemetry read from ``tlog``."""
    return build_profile_run(read_telemetry(tlog, sysid=sysid), segments)


def _length(seg: SegmentSpec) -> dict[str, float]:
    if seg.duration_s is not None:
        return {"duration_s": float(seg.duration_s)}
    return {"distance_m": float(seg.distance_m or 0.0)}


def profile_indicators(run: ProfileRun | str | Path, segments: Sequence[SegmentSpec], *,
                       profile: Mapping[str, Any] | None = None, controller: str = "",
                       band: Band = DEFAULT_BAND, sysid: int | None = None,
                       extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The profile report (docs/interfaces.md's indicator conventions, ``source`` = telemetry):
    ``profile``, ``segments`` (one entry per segment), the whole run's ``ex_max_m``,
    ``ex_rmse_m``, ``ephi_max_rad``, ``ephi_rmse_rad``, ``tau_max_nm``, ``tau_tv_nm_per_s``,
    ``converged``, ``sim_s``, ``wall_s`` and ``telemetry`` (what was found in the log)."""
    if not isinstance(run, ProfileRun):
        run = load_profile_run(run, segments, sysid=sysid)
    tr = run.trace
    t = tr.t_s
    e_x, e_phi = tracking_errors(tr)
    last = float(t[-1])
    rows: list[dict[str, Any]] = []
    for index, (seg, (begin, end)) in enumerate(zip(segments, run.bounds, strict=True), 1):
        reached, done = begin < last, end <= last + END_TOLERANCE_S
        row: dict[str, Any] = {"index": index, "speed_m_s": float(seg.speed_m_s), **_length(seg),
                               "start_s": begin if reached else None,
                               "end_s": end if done else None, "completed": done, "t_r_s": None}
        if reached:
            until = min(end, last)
            row["t_r_s"] = convergence_time_s(t, e_x, begin, band, end_s=until)
            row.update(stage_indicators(tr, begin, until, include_end=index == len(segments)))
        else:
            row.update(dict.fromkeys(("ex_max_m", "ex_rmse_m", "ephi_max_rad",
                                      "ephi_rmse_rad")))
        rows.append(row)
    lost = not (np.all(np.isfinite(e_x)) and np.all(np.isfinite(e_phi)))
    tau_max, tau_tv = torque_indicators(t, tr.torque_nm)
    report: dict[str, Any] = {
        "profile": dict(profile or {"segments": [{"speed_m_s": float(s.speed_m_s),
                                                  **_length(s)} for s in segments]}),
        "experiment": None, "controller": controller, "source": "telemetry",
        "band": {"eps_x_m": float(band.eps_x_m), "hold_s": float(band.hold_s)},
        "segments": rows,
        **stage_indicators(tr, 0.0, last, include_end=True),
        "converged": run.complete and not lost and all(r["t_r_s"] is not None for r in rows),
        "tau_max_nm": tau_max, "tau_tv_nm_per_s": tau_tv,
        "sim_s": float(t[-1] - t[0]),
        "wall_s": run.wall_s,
        "telemetry": {
            **run.signals, "start_boot_s": run.start.boot_s, "start_x_m": run.start.x_m,
            "complete": run.complete, "left_auto_s": run.left_auto_s,
            "samples": int(t.size), "sysid": run.sysid, "vehicle": run.vehicle,
        },
    }
    clash = sorted(set(report) & set(extra or {}))
    if clash:
        raise ValueError(f"extra keys would replace indicator keys: {clash}")
    report.update(extra or {})
    return report


def _num(value: Any, digits: int = 3) -> str:
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return f"{value:.{digits}g}" if isinstance(value, int | float) else str(value)


def format_profile_report(report: Mapping[str, Any]) -> str:
    """The human form: one row per segment, then the whole run."""
    prof = report.get("profile") or {}
    head = (f"profile {prof.get('name', '?')!r}  controller {report.get('controller') or '?'}"
            f"  source {report.get('source', '?')}")
    rows = []
    for seg in report.get("segments", []):
        length = (f"{seg['duration_s']:g} s" if "duration_s" in seg
                  else f"{seg.get('distance_m', 0):g} m")
        t_r = seg.get("t_r_s")
        rows.append([seg.get("index"), f"{seg.get('speed_m_s', 0):g}", length,
                     _num(seg.get("start_s"), 4), _num(seg.get("end_s"), 4),
                     "n.c." if t_r is None else _num(t_r), _num(seg.get("ex_max_m")),
                     _num(seg.get("ex_rmse_m")), _num(seg.get("ephi_max_rad")),
                     _num(seg.get("ephi_rmse_rad"))])
    body = table(["seg", "v (m/s)", "length", "start (s)", "end (s)", "t_r (s)",
                  "e_x max (m)", "e_x RMSE (m)", "e_phi max (rad)", "e_phi RMSE (rad)"], rows)
    band = report.get("band", {})
    run = (f"run: e_x max {_num(report.get('ex_max_m'))} m, RMSE "
           f"{_num(report.get('ex_rmse_m'))} m; e_phi max {_num(report.get('ephi_max_rad'))} "
           f"rad, RMSE {_num(report.get('ephi_rmse_rad'))} rad; tau max "
           f"{_num(report.get('tau_max_nm'))} N m, TV {_num(report.get('tau_tv_nm_per_s'))} "
           f"N m/s; {_num(report.get('sim_s'), 4)} s; converged "
           f"{_num(report.get('converged'))}")
    notes = (f"band: |e_x| <= {band.get('eps_x_m')} m held for {band.get('hold_s')} s; "
             "n.c. = not converged; — = not available or segment not reached")
    return "\n".join([head, body, run, notes])
