"""Table 5 side by side: F-AIHSMC's improvement over each baseline in our runs and in the paper.

Both columns use :func:`paper.table5.compare` (``(baseline - fai) / baseline``), the
paper's from its Tables 2-4 (which reproduces its printed Table 5), so the arithmetic is one.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from paper.table5 import compare
from paper.tables import PaperResults
from paper.text_table import pct_cell, render_table

_LABELS = {"t_r_s": "t_r", "ex_max_m": "e_x max", "ex_rmse_m": "e_x RMSE",
           "ephi_max_rad": "e_phi max", "ephi_rmse_rad": "e_phi RMSE",
           "tau_tv_nm_per_s": "tau TV"}


def paper_reports(paper: PaperResults) -> list[dict[str, Any]]:
    """The published results as indicator-shaped reports (no torque: tau TV is missing)."""
    return [{"experiment": e, "controller": c, **entry} for (e, c), entry in paper.items()]


def _key(row: Mapping[str, Any]) -> tuple[Any, ...]:
    return row["experiment"], row["baseline"], row["stage"], row["indicator"], row["feature"]


def improvement(reports: Sequence[Mapping[str, Any]],
                paper: PaperResults) -> list[dict[str, Any]]:
    """One row per (experiment, baseline, stage, indicator, feature) of our ``reports``:
    ``ours_fai, ours_baseline, ours_pct`` and the paper's ``paper_fai, paper_baseline,
    paper_pct`` (None where the paper has no value, e.g. for PID or tau TV)."""
    theirs = {_key(r): r for r in compare(paper_reports(paper))}
    rows = []
    for r in compare(reports):
        p = theirs.get(_key(r), {})
        rows.append({"experiment": r["experiment"], "baseline": r["baseline"],
                     "stage": r["stage"], "indicator": r["indicator"], "feature": r["feature"],
                     "ours_fai": r["fai"], "ours_baseline": r["baseline_value"],
                     "ours_pct": r["improvement_pct"], "paper_fai": p.get("fai"),
                     "paper_baseline": p.get("baseline_value"),
                     "paper_pct": p.get("improvement_pct")})
    return rows


def _label(row: Mapping[str, Any]) -> str:
    label = _LABELS.get(row["indicator"], row["indicator"])
    return f"{label} {row['feature']}" if row["feature"] else label


def improvement_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """Table 5 as text: per experiment, baseline and stage an "ours" and a "paper" line."""
    if not rows:
        return "nothing to compare: give F-AIHSMC and at least one baseline"
    labels = list(dict.fromkeys(_label(r) for r in rows))
    groups: dict[tuple[Any, Any, Any], dict[str, Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["experiment"], r["baseline"], r["stage"]), {})[_label(r)] = r
    body: list[list[str]] = []
    for (exp, base, stage), cells in groups.items():
        for source in ("ours", "paper"):
            first = [str(exp), base, stage.replace("stage", "stage ")] if source == "ours" \
                else ["", "", ""]
            body.append([*first, source, *(pct_cell(cells[lb][f"{source}_pct"])
                                           if lb in cells else "" for lb in labels)])
    notes = ("F-AIHSMC against the baseline: ↓ = F-AIHSMC lower (better), ↑ = higher (worse), "
             "— = not comparable (not converged, or no published value)",)
    return render_table(["exp", "vs", "stage", "source", *labels], body, left=4, notes=notes)
