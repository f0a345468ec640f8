"""Stage-1 ``t_r`` against the convergence definition (band and hold time), beside the paper's
(issue 15, item 5): the paper does not define convergence, so which definitions, if any, give
its three ``t_r`` per controller? Computed from the compare runs' traces (no new runs), raw and
Savitzky-Golay smoothed as the paper smoothed (docs/paper.md section 8)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from paper.indicators import Band, convergence_time_s, tracking_errors
from paper.tables import paper_results
from paper.text_table import render_table
from sim_bridge.desk.experiment import desk_experiment
from sim_bridge.desk.grid import GridResult

BANDS_M = (0.02, 0.05, 0.1, 0.2, 0.5)
HOLDS_S = (0.1, 0.5, 1.0, 2.0)
"""Hold times (s); 0 would count the start, where the robot sits on its reference."""


def band_document(results: Sequence[GridResult]) -> dict[str, Any]:
    """``t_r`` of stage 1 per controller, experiment, band, hold and smoothing (traces kept)."""
    paper = paper_results()
    rows = []
    for res in results:
        if res.trace is None:
            continue
        exp = desk_experiment(res.job.setup)
        t = np.asarray(res.trace.t_s)
        published = paper.get((res.job.setup.experiment, res.job.controller))
        for smooth in (False, True):
            e_x = tracking_errors(res.trace, smooth=smooth)[0]
            grid = [[_t_r(t, e_x, b, h, exp.stage1_end_s) for h in HOLDS_S] for b in BANDS_M]
            rows.append({"controller": res.job.controller,
                         "experiment": res.job.setup.experiment, "smooth": smooth,
                         "t_r_s": grid, "paper_t_r_s":
                         None if published is None else published["stage1"]["t_r_s"]})
    return {"bands_m": list(BANDS_M), "holds_s": list(HOLDS_S), "rows": rows}


def _t_r(t: np.ndarray, e_x: np.ndarray, band_m: float, hold_s: float,
         end_s: float) -> float | None:
    """``convergence_time_s`` from t = 0, counted only once ``|e_x|`` has left the band (the
    robot starts on its reference, inside every band)."""
    outside = np.flatnonzero(np.abs(e_x) > band_m)
    if outside.size == 0:
        return 0.0
    t_r = convergence_time_s(t, e_x, float(t[outside[0]]), Band(band_m, hold_s), end_s=end_s)
    return None if t_r is None else t_r + float(t[outside[0]])


def best_definitions(doc: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Per controller and smoothing: the (band, hold) whose three ``t_r`` are closest to the
    paper's (largest absolute difference over the experiments, minimised)."""
    groups: dict[tuple[str, bool], list[Mapping[str, Any]]] = {}
    for r in doc["rows"]:
        if r["paper_t_r_s"] is not None:
            groups.setdefault((r["controller"], r["smooth"]), []).append(r)
    out = []
    for (controller, smooth), rows in groups.items():
        best: tuple[float, float, float] | None = None
        for i, band in enumerate(doc["bands_m"]):
            for j, hold in enumerate(doc["holds_s"]):
                ours = [r["t_r_s"][i][j] for r in rows]
                if any(v is None for v in ours):
                    continue
                worst = max(abs(v - r["paper_t_r_s"]) for v, r in zip(ours, rows, strict=True))
                if best is None or worst < best[0]:
                    best = (worst, band, hold)
        out.append({"controller": controller, "smooth": smooth, "experiments": len(rows),
                    "worst_diff_s": None if best is None else best[0],
                    "band_m": None if best is None else best[1],
                    "hold_s": None if best is None else best[2]})
    return out


def band_table(doc: Mapping[str, Any]) -> str:
    """One line per controller, experiment and band (raw errors): ``t_r`` for each hold time."""
    head = ["controller", "exp", "band m", *(f"hold {h:g} s" for h in doc["holds_s"]),
            "paper t_r s"]
    body = []
    for r in doc["rows"]:
        if r["smooth"]:
            continue
        for i, band in enumerate(doc["bands_m"]):
            cells = ["n.c." if v is None else f"{v:.2f}" for v in r["t_r_s"][i]]
            paper = "—" if r["paper_t_r_s"] is None else f"{r['paper_t_r_s']:.2f}"
            body.append([r["controller"], str(r["experiment"]), f"{band:g}", *cells, paper])
    return render_table(head, body)


def _ranking_line(doc: Mapping[str, Any]) -> str | None:
    """In how many (experiment, band, hold) cells F-AIHSMC's raw t_r is the shortest of the
    controllers the paper published, as in the paper."""
    raw = [r for r in doc["rows"] if not r["smooth"] and r["paper_t_r_s"] is not None]
    by_exp: dict[int, list[Mapping[str, Any]]] = {}
    for r in raw:
        by_exp.setdefault(r["experiment"], []).append(r)
    total = agree = 0
    for rows in by_exp.values():
        fai = next((r for r in rows if r["controller"] == "fai-hsmc"), None)
        others = [r for r in rows if r is not fai]
        if fai is None or not others:
            continue
        for i in range(len(doc["bands_m"])):
            for j in range(len(doc["holds_s"])):
                mine = fai["t_r_s"][i][j]
                if mine is None:
                    continue
                total += 1
                agree += all(o["t_r_s"][i][j] is None or mine < o["t_r_s"][i][j]
                             for o in others)
    if not total:
        return None
    return (f"F-AIHSMC has the shortest t_r (the paper's ranking) in {agree} of {total} "
            "(experiment, band, hold) cells where it converges.")


def band_findings(doc: Mapping[str, Any]) -> list[str]:
    """Which definition comes closest to the paper's ``t_r``, per controller, and whether any
    gives the paper's ranking."""
    lines = [line for line in [_ranking_line(doc)] if line]
    for b in best_definitions(doc):
        kind = "Savitzky-Golay smoothed" if b["smooth"] else "raw"
        if b["worst_diff_s"] is None:
            lines.append(f"{b['controller']} ({kind}): no definition converges in all "
                         f"{b['experiments']} experiments.")
        else:
            lines.append(f"{b['controller']} ({kind}): closest definition band "
                         f"{b['band_m']:g} m, hold {b['hold_s']:g} s, within "
                         f"{b['worst_diff_s']:.2f} s of the paper's t_r in all "
                         f"{b['experiments']} experiments.")
    return lines
