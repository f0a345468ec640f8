"""Indicators FROM TELEMETRY: a run's tlog -> the experiment's :class:`Trace` -> ``indicators``.

The timeline is LOCAL_POSITION_NED's (``time_boot_ms``, 50 Hz by default); ATTITUDE pitch and
the NAMED_VALUE_FLOATs ``x_ref_m``, ``v_ref_m_s``, ``phi_ref``, ``tau_nm`` (10 Hz by default)
are interpolated linearly onto it. Positions are counted from the start position ``x_start``,
so course features are distances from the start (paper course: D1 45 m, D2 47 m, D3 52 m).

t = 0 is the instant the AUTO mission started:
1. the mission is the first HEARTBEAT with ``custom_mode`` 10 (AUTO) while armed;
2. the start is the first ``v_ref_m_s`` sample after the previous HEARTBEAT that reaches half
   the experiment speed (the paper's step reference jumps to the speed at once);
3. that sample is up to one NAMED_VALUE_FLOAT period late, so it is refined from the reference
   itself: in AUTO ``x_ref = x_start + v (t - t0)``, hence ``t0 = t - (x_ref - x_start) / v``
   (median over the first second, kept between the previous sample and the jump), with
   ``x_start`` the last LOCAL_POSITION_NED x at or before t0 (the robot rests until then).
Without ``v_ref_m_s`` the HEARTBEAT's time is used (up to a heartbeat period late); without
``x_ref_m`` the reference is ``v t``; without ``phi_ref`` it is 0; without ``tau_nm`` the
torque is NaN (no torque indicators). The report's ``telemetry`` key says which was used.

The mission ends at the first HEARTBEAT that is not AUTO-armed or, sooner, where ``x_ref_m``
stops advancing at the speed (or ``v_ref_m_s`` drops): a disarm shows there at once.
Torque is only seen at the NAMED_VALUE_FLOAT rate, so ``tau_max_nm`` and ``tau_tv_nm_per_s``
are lower bounds of the desk's (raise the rate with MAV_CMD_SET_MESSAGE_INTERVAL). A log that
leaves AUTO (or ends) before ``duration_s`` is analysed as far as it goes and not converged.
Streams are timed by the vehicle's wall clock: in lockstep faster than real time they are
sparser in vehicle time (LOCAL_POSITION_NED at ~25 Hz instead of 50 was seen at --speedup 4).
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ground.analysis.telemetry_log import Series, TelemetryError, TelemetryLog, read_telemetry
from ground.mavlink.commands import AUTO_MODE
from paper.course import PAPER_FEATURES
from paper.experiments import EXPERIMENTS, Experiment
from paper.indicators import DEFAULT_BAND, Band, Trace, indicators
from paper.plots import plot_traces
from paper.table5 import compare, compare_table

__all__ = ["Start", "TelemetryError", "TelemetryRun",
           "build_run", "compare", "compare_table", "export_csv", "load_run", "plot_runs",
           "telemetry_indicators"]

START_SPEED_FRACTION = 0.5
HEARTBEAT_SLACK_S = 1.0
"""How long after the first AUTO heartbeat's date the speed jump may still show up."""
REFINE_WINDOW_S = 1.0
V_REF_STEADY_M_S = 0.02
"""v_ref within this of its value before a reference jump: the mode did not change."""
END_TOLERANCE_S = 0.25
"""A log covering ``duration_s`` less this is complete (the last samples may be missing)."""


@dataclass(frozen=True, slots=True)
class Start:
    """Where t = 0 is: vehicle time (s since boot), position, epoch and how it was found."""

    boot_s: float
    x_m: float
    epoch: int
    method: str


@dataclass(frozen=True, slots=True)
class TelemetryRun:
    """The experiment as telemetry saw it (``trace`` from the start position, t from 0)."""

    trace: Trace
    vx_m_s: np.ndarray
    start: Start
    experiment: Experiment
    complete: bool
    left_auto_s: float | None
    signals: dict[str, str]
    wall_s: float
    sysid: int
    vehicle: str


def find_start(log: TelemetryLog, speed: float) -> Start:
    beats = log.heartbeats
    first = next((i for i, b in enumerate(beats)
                  if b.custom_mode == AUTO_MODE and b.armed and math.isfinite(b.t_s)), None)
    if first is None:
        raise TelemetryError("no AUTO mission in the tlog (no HEARTBEAT with custom_mode 10 "
                             "while armed): was the run started?")
    beat = beats[first]
    prev = beats[first - 1] if first > 0 else None
    after = prev.t_s if prev is not None and prev.epoch == beat.epoch and \
        math.isfinite(prev.t_s) else -math.inf
    t_pos, x_pos = log.x_m.in_epoch(beat.epoch)
    if t_pos.size == 0:
        raise TelemetryError("no LOCAL_POSITION_NED around the mission start")
    if "v_ref_m_s" not in log.named:
        rest = after if math.isfinite(after) else beat.t_s  # the robot may move by then
        return Start(beat.t_s, _rest_x(t_pos, x_pos, rest), beat.epoch, "heartbeat")
    t_v, v = log.named["v_ref_m_s"].in_epoch(beat.epoch)
    hits = np.flatnonzero((t_v > after) & (t_v <= beat.t_s + HEARTBEAT_SLACK_S)
                          & (v >= START_SPEED_FRACTION * speed))
    if hits.size == 0:
        raise TelemetryError(f"v_ref_m_s never reaches {START_SPEED_FRACTION * speed:g} m/s "
                             "when the AUTO mission starts: is it the experiment's profile?")
    jump = int(hits[0])
    t_jump, v_jump = float(t_v[jump]), float(v[jump])
    lower = max(after, float(t_v[jump - 1]) if jump > 0 else -math.inf)
    t0, method = t_jump, "v_ref_m_s"
    if "x_ref_m" in log.named and v_jump > 0.0:
        t_r, x_r = log.named["x_ref_m"].in_epoch(beat.epoch)
        steady = np.abs(np.interp(t_r, t_v, v) - v_jump) <= 1e-3 * max(1.0, abs(v_jump))
        use = (t_r >= t_jump) & (t_r <= t_jump + REFINE_WINDOW_S) & steady
        if np.any(use):
            t0 = lower if math.isfinite(lower) else t_jump
            for _ in range(3):  # x_start is where the robot rested at t0: converges at once
                x0 = _rest_x(t_pos, x_pos, t0)
                guess = float(np.median(t_r[use] - (x_r[use] - x0) / v_jump))
                t0 = min(max(guess, lower), t_jump)
            method = "v_ref_m_s+x_ref_m"
    return Start(t0, _rest_x(t_pos, x_pos, t0), beat.epoch, method)


def _rest_x(t: np.ndarray, x: np.ndarray, at_s: float) -> float:
    """x of the last sample at or before ``at_s`` (the robot rests until the start)."""
    i = int(np.searchsorted(t, at_s + 1e-9, side="right")) - 1
    return float(x[max(i, 0)])


def resample(series: Series | None, epoch: int, t_from: float,
              t_dst: np.ndarray) -> np.ndarray | None:
    """``series`` (samples at or after ``t_from``) interpolated at ``t_dst``; ends held."""
    if series is None:
        return None
    t, v = series.in_epoch(epoch)
    keep = t >= t_from
    return np.interp(t_dst, t[keep], v[keep]) if np.any(keep) else None


def reference_x(log: TelemetryLog, start: Start, t_dst: np.ndarray,
                 speed: float) -> tuple[np.ndarray, str]:
    """x_ref at ``t_dst`` (absolute): the samples after t0 plus (t0, x_start), extended past
    the last sample at its reference speed; ``x_start + speed (t - t0)`` without samples."""
    named = log.named.get("x_ref_m")
    if named is not None:
        t, x = named.in_epoch(start.epoch)
        keep = t > start.boot_s
        if np.any(keep):
            t = np.concatenate(([start.boot_s], t[keep]))
            x = np.concatenate(([start.x_m], x[keep]))
            out = np.interp(t_dst, t, x)
            v_last = resample(log.named.get("v_ref_m_s"), start.epoch, start.boot_s,
                               np.array([t[-1]]))
            past = t_dst > t[-1]
            out[past] = x[-1] + (speed if v_last is None else v_last[0]) * (t_dst[past] - t[-1])
            return out, "x_ref_m"
    return start.x_m + speed * (t_dst - start.boot_s), "x0 + v t"


def _position_resets(log: TelemetryLog, start: Start, t: np.ndarray,
                     stalled: np.ndarray) -> np.ndarray:
    """Per reference step: an RTK position reset the mode followed, not a stop. One slow
    (or backward) step, the next advancing again, v_ref the same before and after: a switch
    to HOLD also jumps the reference once, but its v_ref starts from the estimated speed and
    ramps down."""
    resets = np.zeros_like(stalled)
    named = log.named.get("v_ref_m_s")
    if named is None or stalled.size < 2:
        return resets
    tv, vv = named.in_epoch(start.epoch)
    if tv.size == 0:
        return resets
    v = np.interp(t, tv, vv)  # at the reference's samples: len(t) = len(stalled) + 1
    after = np.minimum(np.arange(stalled.size) + 2, stalled.size)
    steady = ((np.abs(v[after[:-1]] - v[:-2]) <= V_REF_STEADY_M_S)
              & (np.abs(v[1:-1] - v[:-2]) <= V_REF_STEADY_M_S))
    resets[:-1] = stalled[:-1] & ~stalled[1:] & steady
    return resets


def mission_end(log: TelemetryLog, start: Start, speed: float) -> float | None:
    """When the mission stopped: the first HEARTBEAT that is not AUTO-armed, or earlier, the
    instant the reference stopped advancing at the speed (a disarm or failsafe shows there at
    once, a heartbeat only up to a period later; a position reset's jump is not a stop, see
    :func:`_position_resets`); None if it never stopped."""
    ends = [b.t_s for b in log.heartbeats if b.epoch == start.epoch and b.t_s > start.boot_s
            and not (b.custom_mode == AUTO_MODE and b.armed)][:1]
    if "x_ref_m" in log.named:
        t, x = log.named["x_ref_m"].in_epoch(start.epoch)
        t, x = np.concatenate(([start.boot_s], t[t > start.boot_s])), \
            np.concatenate(([start.x_m], x[t > start.boot_s]))
        step, full = np.diff(x), speed * np.diff(t)
        stalled = step < START_SPEED_FRACTION * full
        stalled &= ~_position_resets(log, start, t, stalled)
        slow = np.flatnonzero(stalled)
        if slow.size:
            i = int(slow[0])  # stalled here; it may have stopped inside the interval before
            i -= 1 if i > 0 and step[i - 1] < (1.0 - 1e-3) * full[i - 1] else 0
            ends.append(float(t[i] + max(0.0, step[i]) / speed))
    if "v_ref_m_s" in log.named:
        t, v = log.named["v_ref_m_s"].in_epoch(start.epoch)
        drop = np.flatnonzero((t > start.boot_s) & (v < START_SPEED_FRACTION * speed))
        ends += [float(t[drop[0]])] if drop.size else []
    return min(ends, default=None)


def samples_in_run(log: TelemetryLog, start: Start, stop_s: float) -> np.ndarray:
    """Which LOCAL_POSITION_NED samples of the start's epoch lie from the start to ``stop_s``,
    or an error saying why fewer than two do."""
    t_pos, _ = log.x_m.in_epoch(start.epoch)
    keep = (t_pos >= start.boot_s) & (t_pos <= stop_s + 1e-6)
    if np.count_nonzero(keep) >= 2:
        return keep
    last = f"{float(t_pos[-1]):.2f} s" if t_pos.size else "none"
    raise TelemetryError(
        f"fewer than two LOCAL_POSITION_NED samples between the start at {start.boot_s:.2f} s "
        f"(vehicle time, {start.method}) and the end at {stop_s:.2f} s (last sample: {last}): "
        "the run ended, or telemetry stopped, as it began")


def build_run(log: TelemetryLog, experiment: Experiment | int = 1) -> TelemetryRun:
    """The experiment's trace from ``log`` (see the module docstring for t = 0)."""
    exp = EXPERIMENTS[experiment] if isinstance(experiment, int) else experiment
    start = find_start(log, exp.speed_mps)
    end = start.boot_s + exp.duration_s
    left = mission_end(log, start, exp.speed_mps)
    left_early = left is not None and left < end - END_TOLERANCE_S
    stop = left if left_early and left is not None else end
    t_pos, x_pos = log.x_m.in_epoch(start.epoch)
    keep = samples_in_run(log, start, stop)
    t_b = t_pos[keep]
    pitch = resample(log.pitch_rad, start.epoch, -math.inf, t_b)
    if pitch is None:
        raise TelemetryError("no ATTITUDE in the tlog: the pendulum angle is needed")
    x_ref, x_ref_source = reference_x(log, start, t_b, exp.speed_mps)
    phi_ref = resample(log.named.get("phi_ref"), start.epoch, start.boot_s, t_b)
    tau = resample(log.named.get("tau_nm"), start.epoch, start.boot_s, t_b)
    _, vx = log.vx_m_s.in_epoch(start.epoch)
    _, wall = log.wall_s.in_epoch(start.epoch)
    t = t_b - start.boot_s
    trace = Trace(t, x_pos[keep] - start.x_m, x_ref - start.x_m, pitch,
                  np.zeros_like(t) if phi_ref is None else phi_ref,
                  np.full_like(t, np.nan) if tau is None else tau)
    signals = {"start": start.method, "x_ref": x_ref_source,
               "phi_ref": "phi_ref" if phi_ref is not None else "0 (no phi_ref)",
               "torque": "tau_nm" if tau is not None else "none (no tau_nm)"}
    complete = not left_early and float(t[-1]) >= exp.duration_s - END_TOLERANCE_S
    return TelemetryRun(trace, vx[keep], start, exp, complete,
                        None if left is None else float(left - start.boot_s), signals,
                        float(wall[keep][-1] - wall[keep][0]), log.sysid, log.vehicle)


def load_run(tlog: str | Path, experiment: Experiment | int = 1, *,
             sysid: int | None = None) -> TelemetryRun:
    """:func:`build_run` on the telemetry read from ``tlog``."""
    return build_run(read_telemetry(tlog, sysid=sysid), experiment)


def _median_rate_hz(t: np.ndarray) -> float | None:
    gaps = np.diff(t)
    return float(1.0 / np.median(gaps)) if gaps.size and np.median(gaps) > 0 else None


def feature_times_s(trace: Trace, features: Mapping[str, float]) -> dict[str, float | None]:
    """First sample time at which x reaches each feature (None if never)."""
    out: dict[str, float | None] = {}
    for name, at_m in features.items():
        hits = np.flatnonzero(trace.x_m >= at_m)
        out[name] = float(trace.t_s[hits[0]]) if hits.size else None
    return out


def telemetry_indicators(run: TelemetryRun | str | Path, experiment: Experiment | int = 1, *,
                         controller: str = "", features: Mapping[str, float] = PAPER_FEATURES,
                         band: Band = DEFAULT_BAND, smooth: bool = False,
                         sysid: int | None = None,
                         extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The indicator JSON (same schema as the desk, ``source`` = ``telemetry``) of a run or a
    tlog. ``experiment`` is ignored when ``run`` is already built."""
    if not isinstance(run, TelemetryRun):
        run = load_run(run, experiment, sysid=sysid)
    details = {
        "telemetry": {
            **run.signals, "start_boot_s": run.start.boot_s, "start_x_m": run.start.x_m,
            "complete": run.complete, "left_auto_s": run.left_auto_s,
            "samples": int(run.trace.t_s.size), "rate_hz": _median_rate_hz(run.trace.t_s),
            "sysid": run.sysid, "vehicle": run.vehicle,
        },
        "feature_reached_s": feature_times_s(run.trace, features),
        "wall_s": run.wall_s,
        **dict(extra or {}),
    }
    report = indicators(run.trace, run.experiment, features=features, band=band,
                        controller=controller, source="telemetry", smooth=smooth, extra=details)
    if not run.complete:
        report["converged"] = False
    return report


_CSV_COLUMNS = ("t_s", "x_m", "x_ref_m", "e_x_m", "vx_m_s", "phi_rad", "phi_ref_rad",
                "e_phi_rad", "torque_nm")


class TracedRun(Protocol):
    """What :func:`export_csv` needs of a run: an experiment's :class:`TelemetryRun` or a
    profile's ``ProfileRun``."""

    @property
    def trace(self) -> Trace: ...
    @property
    def vx_m_s(self) -> np.ndarray: ...


def export_csv(run: TracedRun | str | Path, out: str | Path,
               experiment: Experiment | int = 1, *, sysid: int | None = None) -> Path:
    """Write the run's trace as CSV (columns ``_CSV_COLUMNS``, empty = not available); the file
    appears complete or not at all. A path is read as experiment ``experiment``'s tlog."""
    if isinstance(run, (str, Path)):
        run = load_run(run, experiment, sysid=sysid)
    tr = run.trace
    columns = (tr.t_s, tr.x_m, tr.x_ref_m, tr.x_ref_m - tr.x_m, run.vx_m_s, tr.phi_rad,
               tr.phi_ref_rad, tr.phi_ref_rad - tr.phi_rad, tr.torque_nm)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    with tmp.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(_CSV_COLUMNS)
        for row in zip(*columns, strict=True):
            writer.writerow([f"{v:.9g}" if math.isfinite(v) else "" for v in row])
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, out)
    return out


def plot_runs(runs: Mapping[str, TelemetryRun], path: str | Path, *, title: str = "",
              features: Mapping[str, float] = PAPER_FEATURES) -> Path:
    """The paper's Fig. 6-9 panels for ``runs`` (label -> run) via ``plots.plot_traces``;
    features are marked where the first run reached them."""
    first = next(iter(runs.values()), None)
    reached = [] if first is None else [
        t for t in feature_times_s(first.trace, features).values() if t is not None]
    return plot_traces({label: run.trace for label, run in runs.items()}, path, title=title,
                       features_s=reached)
