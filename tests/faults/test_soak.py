"""Soak: the robot drives in GUIDED with a speed change every 15 s (lockstep, as fast as the
machine allows) while the onboard process's RSS is sampled.

``test_soak_short`` (60 simulated seconds) runs with the rest; ``test_soak`` is marked ``soak``
(deselected by default; ``make soak`` or ``pytest -m soak tests/faults``) and runs
``SOAK_SIM_S`` simulated seconds (default 3600). Asserted: no RSS growth after warm-up, no
disarm and no failsafe (no estimator divergence), the estimate within 5 cm of the truth, the
F-AIHSMC adaptive gains finite, inside their projection bounds and at them at most 5 % of the
time, and an onboard log with one row per control period and no gap.
"""

from __future__ import annotations

import itertools
import math
import os
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from onboard.log import LogReader

SPEEDS_M_S = (1.5, 0.5, 2.0, 1.0)
SEGMENT_S = 15.0
SAMPLE_S = 5.0  # RSS sampling period (simulated)
PERIOD_S = 1.0 / 500.0
GAIN_BOUND = 2.0  # FaiHsmcGains.mu_max / eta_max (projection)
MAX_AT_BOUND = 0.05  # share of the time any adaptive gain may sit at the bound (0-0.1 % seen)
ADAPTIVE = ("diag_mu1", "diag_mu2", "diag_eta1", "diag_eta2")
SOAK_SIM_S = float(os.environ.get("SOAK_SIM_S", "3600"))


@dataclass
class LogScan:
    """One pass over a (possibly very long) onboard log, block by block."""

    rows: int
    max_gap_s: float
    armed_after_arm: bool
    gain_abs_max: dict[str, float]
    gains_finite: bool
    gains_last: dict[str, float]
    at_bound: dict[str, float]
    """Share of the armed rows with each adaptive gain at its projection bound."""
    t_1hz: np.ndarray
    x_1hz: np.ndarray


def scan_log(reader: LogReader, arm_s: float) -> LogScan:
    names = [c.name for c in reader.columns]
    col = {n: names.index(n) for n in ("t_s", "x_m", "armed", *ADAPTIVE)}
    rows, gap, armed_ok, finite, armed_rows = 0, 0.0, True, True, 0
    at_bound = dict.fromkeys(ADAPTIVE, 0)
    gmax = dict.fromkeys(ADAPTIVE, 0.0)
    last: dict[str, float] = {}
    t_prev: float | None = None
    ts, xs = [], []
    for block in reader.iter_blocks():
        t = block[col["t_s"]]
        rows += t.size
        steps = np.diff(t) if t_prev is None else np.diff(np.r_[t_prev, t])
        gap = max(gap, float(steps.max(initial=0.0)))
        t_prev = float(t[-1])
        after = t >= arm_s
        armed_ok &= bool((block[col["armed"]][after] > 0.5).all())
        armed_rows += int(after.sum())
        for name in ADAPTIVE:
            g = block[col[name]][after]
            at_bound[name] += int((np.abs(g) >= 0.999 * GAIN_BOUND).sum())
            if g.size:
                finite &= bool(np.isfinite(g).all())
                gmax[name] = max(gmax[name], float(np.abs(g).max()))
                last[name] = float(g[-1])
        pick = np.round(t / PERIOD_S) % 500 == 0
        ts.append(t[pick])
        xs.append(block[col["x_m"]][pick])
    return LogScan(rows, gap, armed_ok, gmax, finite, last,
                   {k: n / max(armed_rows, 1) for k, n in at_bound.items()},
                   np.concatenate(ts), np.concatenate(xs))


def truth_x_at(path: Any, t_s: np.ndarray) -> np.ndarray:
    """True x at the given times (from every 10th step), reading block by block."""
    tt, xx = [], []
    for block in LogReader(path).iter_blocks():
        tt.append(block[0][::10])
        xx.append(block[1][::10])
    return np.interp(t_s, np.concatenate(tt), np.concatenate(xx))


def soak(rig: Any, faults: Any, sim_s: float, warmup_s: float, rss_growth_kib: int) -> None:
    wall0 = time.monotonic()
    r = rig()
    pid = r.vehicle.proc.pid
    r.drive(SPEEDS_M_S[-1])
    arm_s = r.seen.t_s
    rss: list[tuple[float, int]] = []
    speeds = itertools.cycle(SPEEDS_M_S)
    next_change = arm_s + SEGMENT_S
    while r.seen.t_s < sim_s:
        r.watch(min(next_change, r.seen.t_s + SAMPLE_S, sim_s), timeout_s=300.0)
        rss.append((r.seen.t_s, faults.rss_kib(pid)))
        if r.seen.t_s >= next_change:
            r.speed(next(speeds))
            next_change += SEGMENT_S
    out_rc = r.vehicle.stop()
    r.served.stop(timeout_s=60.0)
    wall_s = time.monotonic() - wall0
    summary = faults.sim_summary(r.served.stderr)
    reader = faults.Rig.read_log(r.log_dir)
    scan = scan_log(reader, arm_s + 1.0)
    keep = scan.t_1hz >= arm_s
    err = np.abs(scan.x_1hz[keep] - truth_x_at(r.truth_path, scan.t_1hz[keep]))
    warm = [k for t, k in rss if t >= warmup_s]
    growth = max(warm) - warm[0]
    texts = [text for _t, text in r.seen.texts]
    print(f"soak {sim_s:.0f} s simulated in {wall_s:.0f} s wall: RSS {rss[0][1] / 1024:.1f} -> "
          f"{warm[0] / 1024:.1f} (warm) -> {rss[-1][1] / 1024:.1f} MiB, growth after warm-up "
          f"{growth} KiB; rows {scan.rows} for {summary['core']['steps']} steps, largest gap "
          f"{scan.max_gap_s * 1e3:.1f} ms; x error max {err.max() * 1e3:.1f} mm; adaptive |max| "
          f"{ {k: round(v, 3) for k, v in scan.gain_abs_max.items()} } last "
          f"{ {k: round(v, 3) for k, v in scan.gains_last.items()} } (at the bound "
          f"{ {k: f'{v:.1%}' for k, v in scan.at_bound.items()} } of the time); texts {texts}")
    assert out_rc == 0 and not reader.torn_tail
    assert growth < rss_growth_kib
    assert scan.armed_after_arm and not any("Failsafe" in t or "EKF" in t for t in texts)
    assert math.isfinite(err.max()) and err.max() < 0.05
    assert scan.gains_finite and max(scan.gain_abs_max.values()) <= GAIN_BOUND
    assert max(scan.at_bound.values()) <= MAX_AT_BOUND  # dead zone + leakage: no drift to it
    assert abs(scan.rows - summary["core"]["steps"]) <= 2  # one row per control period
    assert scan.max_gap_s < 1.5 * PERIOD_S


def test_soak_short(rig: Any, faults: Any) -> None:
    soak(rig, faults, sim_s=60.0, warmup_s=20.0, rss_growth_kib=3 * 1024)


@pytest.mark.soak
@pytest.mark.timeout(int(300 + 2 * SOAK_SIM_S))
def test_soak(rig: Any, faults: Any) -> None:
    soak(rig, faults, sim_s=SOAK_SIM_S, warmup_s=min(300.0, SOAK_SIM_S / 4),
         rss_growth_kib=5 * 1024)
