"""The paper's performance indicators (docs/paper.md section 8) computed from one run's time series.

Pure functions over numpy arrays: no I/O, no clock, nothing from ``onboard`` or ``sim_bridge``, so
the desk experiment (true state) and the ground station (telemetry) share one definition.

Conventions: ``t_s`` is the time since the experiment started (the reference starts at t = 0),
``e_x = x_ref - x`` and ``e_phi = phi_ref - phi`` (paper convention). A non-finite error sample
(NaN: the robot was lost) is never inside the band, makes the statistics of its stage ``None``
and makes the run not converged. Every number returned is a plain Python float (or ``None``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np
from scipy.signal import savgol_filter

from paper.experiments import Experiment

SAVGOL_WINDOW = 30  # points, as the paper; even windows are widened by one to stay centred
SAVGOL_ORDER = 2
_REL_TOL = 1e-9  # relative tolerance on time comparisons (hold window exactly at record end)


@dataclass(frozen=True, slots=True)
class Band:
    """Convergence: ``|e_x| <= eps_x_m`` is reached and then held for ``hold_s``."""

    eps_x_m: float = 0.05
    hold_s: float = 1.0

    def __post_init__(self) -> None:
        if not (self.eps_x_m > 0.0 and self.hold_s >= 0.0):
            raise ValueError(f"band needs eps_x_m > 0 and hold_s >= 0, got {self}")


@dataclass(frozen=True, slots=True)
class Trace:
    """One run: 1-D float arrays of equal length, ``t_s`` finite and strictly increasing."""

    t_s: np.ndarray
    x_m: np.ndarray
    x_ref_m: np.ndarray
    phi_rad: np.ndarray
    phi_ref_rad: np.ndarray
    torque_nm: np.ndarray

    def __post_init__(self) -> None:
        names = ("t_s", "x_m", "x_ref_m", "phi_rad", "phi_ref_rad", "torque_nm")
        for name in names:
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float))
        shapes = {name: getattr(self, name).shape for name in names}
        if len(set(shapes.values())) != 1 or self.t_s.ndim != 1 or self.t_s.size == 0:
            raise ValueError(f"trace arrays must be 1-D, non-empty and of equal length: {shapes}")
        if not np.all(np.isfinite(self.t_s)) or np.any(np.diff(self.t_s) <= 0.0):
            raise ValueError("trace t_s must be finite and strictly increasing")


DEFAULT_BAND = Band()
_NOTHING: Mapping[str, Any] = MappingProxyType({})


def savgol_smooth(values: np.ndarray, window: int = SAVGOL_WINDOW,
                  order: int = SAVGOL_ORDER) -> np.ndarray:
    """Savitzky-Golay smoothing of each finite stretch of ``values`` (NaNs stay NaN).

    An even ``window`` is widened by one (a centred filter, no half-sample shift); a stretch
    shorter than the window uses the longest odd window that fits, and one too short for the
    polynomial order is left as is. Assumes (near-)uniform sampling, like the paper.
    """
    out = np.array(values, dtype=float)
    window += 1 - window % 2
    finite = np.isfinite(out)
    edges = np.flatnonzero(np.diff(np.concatenate(([0], finite.view(np.int8), [0]))))
    for start, stop in zip(edges[::2], edges[1::2], strict=True):
        n = stop - start
        w = min(window, n - 1 + n % 2)
        if w > order:
            out[start:stop] = savgol_filter(out[start:stop], w, order)
    return out


def tracking_errors(trace: Trace, *, smooth: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """``(e_x, e_phi) = (x_ref - x, phi_ref - phi)``, optionally Savitzky-Golay smoothed."""
    e_x = trace.x_ref_m - trace.x_m
    e_phi = trace.phi_ref_rad - trace.phi_rad
    if smooth:
        return savgol_smooth(e_x), savgol_smooth(e_phi)
    return e_x, e_phi


def convergence_time_s(t_s: np.ndarray, error: np.ndarray, start_s: float, band: Band,
                       end_s: float | None = None) -> float | None:
    """Time from ``start_s`` until ``|error|`` is inside ``band`` and stays so for ``hold_s``.

    The entry instant is the earliest ``t >= start_s`` from which ``|error| <= eps_x_m`` on every
    sample of ``[t, t + hold_s]``; it is interpolated linearly between the last sample outside and
    the first inside (``start_s`` itself if the error is already inside). The hold window must end
    by the last sample and by ``end_s``; otherwise, or if never, ``None``. NaN is outside.
    """
    t = np.asarray(t_s, dtype=float)
    err = np.abs(np.asarray(error, dtype=float))
    if t.shape != err.shape or t.ndim != 1:
        raise ValueError("t_s and error must be 1-D arrays of equal length")
    if t.size == 0:
        return None
    limit = float(t[-1]) if end_s is None else min(float(end_s), float(t[-1]))
    tol = _REL_TOL * max(1.0, abs(limit))
    inside = err <= band.eps_x_m  # False for NaN
    next_out = np.minimum.accumulate(np.where(inside, np.inf, t)[::-1])[::-1]
    entry = t.copy()
    prev_out = np.zeros_like(inside)
    prev_out[1:] = np.isfinite(err[:-1]) & ~inside[:-1]
    i = np.flatnonzero(prev_out & inside)
    entry[i] = t[i - 1] + (err[i - 1] - band.eps_x_m) / (err[i - 1] - err[i]) * (t[i] - t[i - 1])
    first = int(np.searchsorted(t, start_s - tol))
    if 0 < first < t.size and inside[first - 1] and inside[first]:
        entry[first] = start_s  # inside across start_s: already converged at the start
    entry = np.maximum(entry, start_s)
    done = entry + band.hold_s
    ok = inside & (t >= start_s - tol) & (done <= limit + tol) & (next_out > done + tol)
    hits = np.flatnonzero(ok)
    return float(entry[hits[0]] - start_s) if hits.size else None


def _weights(t: np.ndarray) -> np.ndarray:
    """Time each sample stands for (half the gap to each neighbour, edges mirrored)."""
    if t.size < 2:
        return np.ones_like(t)
    gaps = np.diff(t)
    return (np.concatenate(([gaps[0]], gaps)) + np.concatenate((gaps, [gaps[-1]]))) / 2.0


def _max_rmse(t: np.ndarray, err: np.ndarray) -> tuple[float | None, float | None]:
    if err.size == 0 or not np.all(np.isfinite(err)):
        return None, None
    w = _weights(t)
    return float(np.max(np.abs(err))), float(math.sqrt(np.sum(w * err**2) / np.sum(w)))


def _stage(t: np.ndarray, e_x: np.ndarray, e_phi: np.ndarray,
           mask: np.ndarray) -> dict[str, float | None]:
    ex_max, ex_rmse = _max_rmse(t[mask], e_x[mask])
    ephi_max, ephi_rmse = _max_rmse(t[mask], e_phi[mask])
    return {"ex_max_m": ex_max, "ex_rmse_m": ex_rmse,
            "ephi_max_rad": ephi_max, "ephi_rmse_rad": ephi_rmse}


def _window(t: np.ndarray, start_s: float, end_s: float, include_end: bool) -> np.ndarray:
    tol = _REL_TOL * max(1.0, abs(end_s))
    return (t >= start_s - tol) & ((t <= end_s + tol) if include_end else (t < end_s - tol))


def stage_indicators(trace: Trace, start_s: float, end_s: float, *,
                     include_end: bool = False) -> dict[str, float | None]:
    """``ex_max_m, ex_rmse_m, ephi_max_rad, ephi_rmse_rad`` over ``[start_s, end_s)``.

    Max of the absolute error; RMSE weighted by the time each sample stands for (the plain mean
    for uniform sampling). ``None`` if the window is empty or holds a non-finite error.
    """
    e_x, e_phi = tracking_errors(trace)
    return _stage(trace.t_s, e_x, e_phi, _window(trace.t_s, start_s, end_s, include_end))


def reach_time_s(t: np.ndarray, x: np.ndarray, x_start_m: float) -> float | None:
    """First instant ``x`` reaches ``x_start_m`` (interpolated), ``None`` if never."""
    hits = np.flatnonzero(x >= x_start_m)  # False for NaN
    if hits.size == 0:
        return None
    i = int(hits[0])
    if i == 0 or not math.isfinite(x[i - 1]):
        return float(t[i])
    return float(t[i - 1] + (x_start_m - x[i - 1]) / (x[i] - x[i - 1]) * (t[i] - t[i - 1]))


def torque_indicators(t: np.ndarray, tau: np.ndarray) -> tuple[float | None, float | None]:
    """(max |tau|, total variation of tau per second), ignoring non-finite samples."""
    finite = tau[np.isfinite(tau)]
    tau_max = float(np.max(np.abs(finite))) if finite.size else None
    span = float(t[-1] - t[0]) if t.size > 1 else 0.0
    steps = np.abs(np.diff(tau))
    steps = steps[np.isfinite(steps)]
    tau_tv = float(np.sum(steps) / span) if span > 0.0 and steps.size else None
    return tau_max, tau_tv


def _plain(value: Any) -> Any:
    """JSON-ready copy: numpy scalars and arrays to Python, non-finite floats to ``None``."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def indicators(trace: Trace, experiment: Experiment, *,
               features: Mapping[str, float] = _NOTHING, band: Band = DEFAULT_BAND,
               controller: str = "", source: str = "desk", smooth: bool = False,
               extra: Mapping[str, Any] = _NOTHING) -> dict[str, Any]:
    """The indicator JSON of docs/interfaces.md for one run.

    Only samples in ``[0, duration_s]`` are analysed. Stage 1 is ``[0, stage1_end_s)``: its
    ``t_r_s`` counts from 0, the entry must lie in stage 1, the hold may run into stage 2.
    Stage 2 is ``[stage1_end_s, duration_s]``; ``t_r_s[name]`` counts from the first instant x
    reaches ``features[name]`` (m) until the band is re-entered and held (no cut at the next
    feature), ``None`` if never or if the feature is never reached. Every hold must end by
    ``duration_s``. ``converged``: stage-1 ``t_r_s`` is not ``None`` and the robot was never lost
    (no non-finite error). ``extra`` keys are appended and must not replace a standard key.
    """
    keep = _window(trace.t_s, 0.0, experiment.duration_s, include_end=True)
    t, x, tau = trace.t_s[keep], trace.x_m[keep], trace.torque_nm[keep]
    e_x, e_phi = (e[keep] for e in tracking_errors(trace, smooth=smooth))
    t_r1 = convergence_time_s(t, e_x, 0.0, band, end_s=experiment.duration_s)
    if t_r1 is not None and t_r1 >= experiment.stage1_end_s:
        t_r1 = None
    t_r2: dict[str, float | None] = {}
    for name, x_start_m in features.items():
        reach = reach_time_s(t, x, float(x_start_m))
        t_r2[str(name)] = None if reach is None else convergence_time_s(
            t, e_x, reach, band, end_s=experiment.duration_s)
    lost = not (np.all(np.isfinite(e_x)) and np.all(np.isfinite(e_phi)))
    tau_max, tau_tv = torque_indicators(t, tau)
    s1 = _window(t, 0.0, experiment.stage1_end_s, include_end=False)
    s2 = _window(t, experiment.stage1_end_s, experiment.duration_s, include_end=True)
    report: dict[str, Any] = {
        "experiment": int(experiment.number), "controller": controller,
        "speed_mps": float(experiment.speed_mps), "source": source,
        "band": {"eps_x_m": float(band.eps_x_m), "hold_s": float(band.hold_s)},
        "stage1": {"t_r_s": t_r1, **_stage(t, e_x, e_phi, s1)},
        "stage2": {"t_r_s": t_r2, **_stage(t, e_x, e_phi, s2)},
        "converged": t_r1 is not None and not lost,
        "tau_max_nm": tau_max, "tau_tv_nm_per_s": tau_tv,
        "sim_s": float(t[-1] - t[0]) if t.size else 0.0,
    }
    clash = sorted(set(report) & set(extra))
    if clash:
        raise ValueError(f"extra keys would replace indicator keys: {clash}")
    report.update(_plain(dict(extra)))
    return _plain(report)
