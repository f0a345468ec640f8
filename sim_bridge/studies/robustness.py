"""``spherepilot-sim robustness``: Monte Carlo over the robot, the course and the sensors.

Three families: the first two so that a failure can be attributed, the third as a robot is:

- ``plant``: masses and inertias +-10 %, rolling resistance x0.5-x2 (log-uniform, hard floor and
  foam independently), course feature heights +-50 %; ideal sensing.
- ``noise``: the nominal robot and course, the emulated drives, IMU and RTK through the onboard
  estimator (noise seeded per sample). Noisy runs cost about 6x an ideal one.
- ``combined``: both at once (sample ``i``'s robot and course with sample ``i``'s sensor noise),
  the onboard model and estimator still nominal.

Each (family, controller, speed) runs the same samples
(:mod:`sim_bridge.studies.robustness_samples`). Speeds other than 3, 3.5 and 4 m/s use
:func:`sim_bridge.desk.experiment.experiment_at_speed`. Reported:
failure rate (stage 1 not converged, lost runs included), loss rate (pendulum past 150 deg)
and when the losses happened (``lost_at_s``), and mean, std, 10th and 90th percentile of t_r
(over converged runs), stage-1 and stage-2 e_x RMSE and tau TV (over runs not lost).
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from dataclasses import asdict, replace
from typing import Any

import numpy as np

from paper.table5 import improvement_pct
from paper.text_table import num, pct_cell, render_table
from sim_bridge.desk.estimation_error import ERRORS, SENSORS
from sim_bridge.desk.experiment import DeskSetup, experiment_at_speed
from sim_bridge.desk.grid import Gains, GridJob, GridResult, run_grid, stderr_progress
from sim_bridge.studies.common import (
    StudyUsageError,
    check_controllers,
    check_workers,
    controller_gains,
    dump_json,
)
from sim_bridge.studies.robustness_samples import Sample, Spread, draw_samples

DEFAULT_FAMILIES = ("plant", "noise")
METRICS = (("t_r_s", "t_r (s)"), ("ex_rmse1_m", "e_x RMSE 1 (m)"),
           ("ex_rmse2_m", "e_x RMSE 2 (m)"), ("tau_tv_nm_per_s", "tau TV (N m/s)"))


def robustness_jobs(families: Sequence[str], speeds: Sequence[float],
                    gains: Mapping[str, Gains], samples: Sequence[Sample]) -> list[GridJob]:
    """One job per (family, speed, controller, sample)."""
    jobs = []
    for family in families:
        for speed in speeds:
            for name, g in gains.items():
                for s in samples:
                    setup = DeskSetup(speed_m_s=speed)
                    if family in ("plant", "combined"):
                        setup = replace(setup, plant_params=s.plant(),
                                        height_scale=s.height_scale)
                    if family in ("noise", "combined"):
                        setup = replace(setup, sensors="noisy", seed=s.sensor_seed)
                    jobs.append(GridJob(name, setup, preset=g.preset, settings=g.settings,
                                        label=f"{family}:{s.index}"))
    return jobs


def _outcome(r: GridResult) -> dict[str, Any]:
    rep = r.report
    return {"converged": bool(rep.get("converged")), "lost": r.lost, "sim_s": rep["sim_s"],
            "t_r_s": rep["stage1"]["t_r_s"], "ex_rmse1_m": rep["stage1"]["ex_rmse_m"],
            "ex_rmse2_m": rep["stage2"]["ex_rmse_m"], "tau_tv_nm_per_s": rep["tau_tv_nm_per_s"],
            "estimation_error": rep.get("estimation_error")}


def estimation_cell(runs: Sequence[Mapping[str, Any]]) -> dict[str, Any] | None:
    """Over the runs with an estimator (noisy sensing), lost ones included: per error the RMS
    over the runs, the worst run's p99 and the worst value anywhere; per sensor the longest
    time without an accepted sample. None without such runs."""
    errors = [o["estimation_error"] for o in runs if o.get("estimation_error")]
    if not errors:
        return None
    out: dict[str, Any] = {}
    for name in ERRORS:
        rms = [e[name]["rms"] for e in errors]
        out[name] = {"rms": float(np.sqrt(np.mean(np.square(rms)))),
                     "p99_worst": float(max(e[name]["p99"] for e in errors)),
                     "max": float(max(e[name]["max"] for e in errors))}
    out["max_age_s"] = {s: float(max(e["max_age_s"][s] for e in errors)) for s in SENSORS}
    return out


def summary(values: Sequence[float | None]) -> dict[str, float | int | None]:
    """mean, std, p10, p90 and n of the values that are not None."""
    data = np.array([v for v in values if v is not None], dtype=float)
    if data.size == 0:
        return {"mean": None, "std": None, "p10": None, "p90": None, "n": 0}
    p10, p90 = np.percentile(data, [10.0, 90.0])
    return {"mean": float(np.mean(data)), "std": float(np.std(data)), "p10": float(p10),
            "p90": float(p90), "n": int(data.size)}


def cells(results: Sequence[GridResult]) -> list[dict[str, Any]]:
    """Per (family, controller, speed): rates and metric summaries."""
    groups: dict[tuple[str, str, float], list[dict[str, Any]]] = {}
    for r in results:
        group = (r.job.label.split(":")[0], r.job.controller, float(r.job.setup.speed_m_s or 0))
        groups.setdefault(group, []).append(_outcome(r))
    out = []
    for (family, controller, speed), runs in groups.items():
        kept = [o for o in runs if not o["lost"]]
        cell: dict[str, Any] = {
            "family": family, "controller": controller, "speed_mps": speed, "n": len(runs),
            "failure_rate": sum(not o["converged"] for o in runs) / len(runs),
            "loss_rate": sum(o["lost"] for o in runs) / len(runs),
            "stage1_end_s": experiment_at_speed(speed).stage1_end_s,
            "lost_at_s": summary([o["sim_s"] for o in runs if o["lost"]])}
        for key, _label in METRICS:
            source = [o for o in kept if o["converged"]] if key == "t_r_s" else kept
            cell[key] = summary([o[key] for o in source])
        estimation = estimation_cell(runs)
        if estimation is not None:
            cell["estimation_error"] = estimation
        out.append(cell)
    return out


def advantage(cell_rows: Sequence[Mapping[str, Any]], fai: str = "fai-hsmc") -> list[dict]:
    """F-AIHSMC's improvement (%, + = lower = better) of each mean over each baseline's, and
    both failure rates, per family and speed."""
    index = {(c["family"], c["controller"], c["speed_mps"]): c for c in cell_rows}
    rows = []
    for (family, controller, speed), base in index.items():
        mine = index.get((family, fai, speed))
        if controller == fai or mine is None:
            continue
        row: dict[str, Any] = {"family": family, "speed_mps": speed, "baseline": controller}
        for key, _label in METRICS:
            row[f"{key}_pct"] = improvement_pct(mine[key]["mean"], base[key]["mean"])
        row["failure_rate_fai"] = mine["failure_rate"]
        row["failure_rate_baseline"] = base["failure_rate"]
        rows.append(row)
    return rows


def run_robustness(controllers: Sequence[str], speeds: Sequence[float], seeds: int, *,
                   families: Sequence[str] = DEFAULT_FAMILIES, seed: int = 0,
                   gains_dir: str | None = None, workers: int | None = None,
                   quiet: bool = True, gains: Mapping[str, Gains] | None = None
                   ) -> dict[str, Any]:
    """Run the study; the ``--json`` document (config, samples, cells, advantage). ``gains``
    (per controller) replaces reading ``gains_dir``."""
    for speed in speeds:
        if not 0.0 < speed <= 10.0:
            raise StudyUsageError(f"--speeds: {speed:g} m/s is outside (0, 10] m/s")
    if seeds < 1:
        raise StudyUsageError(f"--seeds must be at least 1, got {seeds}")
    if gains is None:
        gains = controller_gains(check_controllers(controllers), gains_dir)
    samples = draw_samples(seed, seeds)
    speeds = list(dict.fromkeys(float(s) for s in speeds))
    families = list(dict.fromkeys(families))
    jobs = robustness_jobs(families, speeds, gains, samples)
    progress = None if quiet else stderr_progress("robustness")
    results = run_grid(jobs, check_workers(workers), progress)
    cell_rows = cells(results)
    return {"config": {"families": families, "speeds_mps": speeds, "seeds": seeds,
                       "seed": seed, "spread": asdict(Spread()),
                       "gains": {n: g.source for n, g in gains.items()}},
            "samples": [s.as_dict() for s in samples], "cells": cell_rows,
            "advantage": advantage(cell_rows)}


def _spread_cell(s: Mapping[str, Any]) -> str:
    if s["mean"] is None:
        return "—"
    return f"{num(s['mean'])} [{num(s['p10'])}, {num(s['p90'])}]"


def robustness_tables(document: Mapping[str, Any]) -> str:
    """The per-cell table (mean [p10, p90]) and the advantage-vs-speed table, as text."""
    head = ["family", "controller", "v (m/s)", "n", "fail", "lost",
            *(label for _k, label in METRICS)]
    body = [[c["family"], c["controller"], f"{c['speed_mps']:g}", str(c["n"]),
             f"{c['failure_rate']:.0%}", f"{c['loss_rate']:.0%}",
             *(_spread_cell(c[key]) for key, _label in METRICS)] for c in document["cells"]]
    first = render_table(head, body, left=2, notes=(
        "mean [10th, 90th percentile]; t_r over converged runs, the rest over runs not lost; "
        "fail = stage 1 not converged (lost included); stage 1 ends at "
        + ", ".join(f"{v:g} m/s: {experiment_at_speed(v).stage1_end_s:.3g} s"
                    for v in document["config"]["speeds_mps"]),))
    head2 = ["family", "v (m/s)", "vs", *(label.split(" (")[0] for _k, label in METRICS),
             "fail F-AIHSMC", "fail baseline"]
    body2 = [[a["family"], f"{a['speed_mps']:g}", a["baseline"],
              *(pct_cell(a[f"{key}_pct"]) for key, _label in METRICS),
              f"{a['failure_rate_fai']:.0%}", f"{a['failure_rate_baseline']:.0%}"]
             for a in document["advantage"]]
    second = render_table(head2, body2, left=3, notes=(
        "F-AIHSMC's mean against the baseline's: ↓ = F-AIHSMC lower (better), ↑ = higher",))
    text = f"{first}\n\nF-AIHSMC's advantage against speed\n{second}"
    estimated = [c for c in document["cells"] if c.get("estimation_error")]
    if estimated:
        text += f"\n\nEstimate against the truth (noisy sensing)\n{estimation_table(estimated)}"
    return text


def estimation_table(cell_rows: Sequence[Mapping[str, Any]]) -> str:
    """Per cell: RMS / worst p99 / worst max of ``x``, ``xd``, ``phi`` (deg) and the longest
    time each sensor went unaccepted."""
    head = ["family", "controller", "v (m/s)", "x (m)", "xd (m/s)", "phi (deg)",
            "unaccepted max (s) imu/enc/rtk"]
    body = []
    for c in cell_rows:
        e = c["estimation_error"]
        deg = {k: float(np.degrees(v)) for k, v in e["phi_rad"].items()}
        cols = [_error_cell(e["x_m"]), _error_cell(e["xd_m_s"]), _error_cell(deg)]
        ages = "/".join(f"{e['max_age_s'][s]:.3f}" for s in SENSORS)
        body.append([c["family"], c["controller"], f"{c['speed_mps']:g}", *cols, ages])
    return render_table(head, body, left=3, notes=(
        "RMS / worst run's p99 / worst anywhere, lost runs included",))


def _error_cell(e: Mapping[str, float]) -> str:
    return f"{num(e['rms'])} / {num(e['p99_worst'])} / {num(e['max'])}"


def main(args: argparse.Namespace) -> int:
    """``spherepilot-sim robustness`` (parser in :mod:`sim_bridge.studies.cli`)."""
    document = run_robustness(args.controllers, args.speeds, args.seeds,
                              families=args.families, seed=args.seed, gains_dir=args.gains_dir,
                              workers=args.workers, quiet=False)  # stderr, with --json too
    paths = []
    if args.out:
        from sim_bridge.studies.plots_sweep import plot_speed_sweep

        paths.append(plot_speed_sweep(document["cells"], f"{args.out}/robustness-speed.png"))
    if args.json:
        print(dump_json(document))
        return 0
    config = document["config"]
    print(f"robustness: {config['seeds']} samples (seed {config['seed']}) per family, "
          f"controller and speed; families {', '.join(config['families'])}")
    print(robustness_tables(document))
    for path in paths:
        print(f"figure written to {path}")
    return 0
