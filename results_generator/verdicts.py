"""Where the desk agrees with the paper and where it does not, decided from the documents.

Each check compares one published claim with our runs and files its sentence (numbers filled
in) under "agrees" or "differs"; the thresholds are stated in the sentences' module constants.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from paper.text_table import num
from results_generator.findings import FAI, experiments, name

CLOSE_REL = 0.25
"""A value of ours within 25 % of the published one counts as agreeing."""
SAME_WAY_SHARE = 0.75
"""Table 5 agrees if at least 75 % of the cells point the same way."""


def _fai_rows(compare: Mapping[str, Any]) -> list[Mapping[str, Any]]:
    return [r for r in compare["rows"] if r["controller"] == FAI and r["paper"]]


def _close(ours: float | None, paper: float | None) -> bool:
    return ours is not None and paper is not None and abs(ours - paper) <= CLOSE_REL * paper


def _stage1_values(compare: Mapping[str, Any], key: str, unit: str) -> tuple[bool, str]:
    rows = _fai_rows(compare)
    pairs = [(r["ours"]["stage1"][key], r["paper"]["stage1"][key]) for r in rows]
    text = ", ".join(f"{num(o, 3, 'n.c.')} vs {num(p, 3, 'n.c.')} {unit}" for o, p in pairs)
    return bool(pairs) and all(_close(o, p) for o, p in pairs), text


def _check_stage1(compare: Mapping[str, Any], out: dict[bool, list[str]]) -> None:
    speeds = "/".join(f"{r['ours']['speed_mps']:g}" for r in _fai_rows(compare))
    labels = (("t_r_s", "s", "convergence time t_r"), ("ex_max_m", "m", "largest lag e_x max"),
              ("ephi_max_rad", "rad", "pendulum error e_phi max"))
    for key, unit, label in labels:
        ok, text = _stage1_values(compare, key, unit)
        out[ok].append(f"F-AIHSMC's stage-1 {label} at {speeds} m/s (ours vs paper): {text}"
                       f" ({'all' if ok else 'not all'} within {CLOSE_REL:.0%}).")


def _check_ranking(compare: Mapping[str, Any], out: dict[bool, list[str]]) -> None:
    fastest = []
    for exp in experiments(compare):
        t_r = {r["controller"]: r["ours"]["stage1"]["t_r_s"] for r in compare["rows"]
               if r["experiment"] == exp and r["ours"]["stage1"]["t_r_s"] is not None}
        if t_r:
            fastest.append(min(t_r, key=lambda c: t_r[c]))
    wins = sum(c == FAI for c in fastest)
    out[bool(fastest) and wins == len(fastest)].append(
        f"The paper's F-AIHSMC converges fastest in all its experiments; here it is fastest in "
        f"{wins} of {len(fastest)} (fastest: "
        f"{', '.join(name(c) for c in fastest) or 'none'}).")
    cells = [r for r in compare["rows"] if r["paper"]]
    odd = [r for r in cells if (r["ours"]["stage1"]["t_r_s"] is None)
           != (r["paper"]["stage1"]["t_r_s"] is None)]
    listed = "; ".join(
        f"{name(r['controller'])} in experiment {r['experiment']} "
        f"{'does not converge' if r['ours']['stage1']['t_r_s'] is None else 'converges'} here"
        for r in odd)
    out[not odd].append(f"Stage-1 convergence (converged or not) matches the paper in "
                        f"{len(cells) - len(odd)} of {len(cells)} (experiment, controller) "
                        f"cells{': ' + listed if odd else ''}.")


def _check_stage2(compare: Mapping[str, Any], out: dict[bool, list[str]]) -> None:
    ours, paper = [], []
    for exp in experiments(compare):
        rows = [r for r in compare["rows"] if r["experiment"] == exp]
        o = [r["ours"]["stage2"]["ex_max_m"] for r in rows
             if r["ours"]["stage2"]["ex_max_m"] is not None]
        p = [r["paper"]["stage2"]["ex_max_m"] for r in rows if r["paper"]]
        if o and p:
            ours.append(min(o))
            paper.append(min(p))
    if not ours:
        return
    ok = all(o <= 2.0 * p for o, p in zip(ours, paper, strict=True))
    out[ok].append("The disturbances D1-D3: the smallest stage-2 e_x max of any controller is "
                   + ", ".join(f"{o:.3g} m (paper {p:.3g})" for o, p in zip(ours, paper,
                                                                             strict=True))
                   + f" per experiment ({'within' if ok else 'more than'} twice the paper's).")
    fai = {r["experiment"]: r["ours"]["stage2"]["ex_max_m"] for r in compare["rows"]
           if r["controller"] == FAI}
    ratios = []
    for exp in experiments(compare):
        base = [r["ours"]["stage2"]["ex_max_m"] for r in compare["rows"] if r["experiment"]
                == exp and r["controller"] != FAI and r["ours"]["stage2"]["ex_max_m"]]
        if base and fai.get(exp) is not None:
            ratios.append(fai[exp] / min(base))
    if ratios:
        out[all(x <= 1.0 for x in ratios)].append(
            "The paper's F-AIHSMC rejects the disturbances best; here its stage-2 e_x max is "
            + ", ".join(f"{x:.2g}x" for x in ratios) + " the best baseline's (per experiment).")


def _check_table5_and_torque(compare: Mapping[str, Any], out: dict[bool, list[str]]) -> None:
    both = [r for r in compare["improvement"]
            if r["ours_pct"] is not None and r["paper_pct"] is not None]
    same = sum((r["ours_pct"] >= 0.0) == (r["paper_pct"] >= 0.0) for r in both)
    if both:
        out[same >= SAME_WAY_SHARE * len(both)].append(
            f"Table 5: {same} of {len(both)} comparable cells point the same way as the paper's "
            "(F-AIHSMC better, or worse, than the baseline).")
    lowest = []
    for exp in experiments(compare):
        tv = {r["controller"]: r["ours"]["tau_tv_nm_per_s"] for r in compare["rows"]
              if r["experiment"] == exp and r["ours"]["tau_tv_nm_per_s"] is not None}
        if tv:
            lowest.append(min(tv, key=lambda c: tv[c]))
    wins = sum(c == FAI for c in lowest)
    if lowest:
        out[wins == len(lowest)].append(
            f"Chattering (Fig. 9): F-AIHSMC's torque has the lowest total variation in {wins} of "
            f"{len(lowest)} experiments.")


def _check_speed_trend(robustness: Mapping[str, Mapping[str, Any]],
                       out: dict[bool, list[str]]) -> None:
    doc = robustness.get("plant")
    if doc is None:
        return
    worst: dict[float, float] = {}
    for a in doc["advantage"]:
        pct = a["ex_rmse1_m_pct"]
        if pct is not None and a["speed_mps"] <= 4.0:
            worst[a["speed_mps"]] = min(pct, worst.get(a["speed_mps"], pct))
    speeds: Sequence[float] = sorted(worst)
    if len(speeds) < 2:
        return
    first, last = worst[speeds[0]], worst[speeds[-1]]
    if last > 0.0:
        trend = "F-AIHSMC ahead, the lead growing" if last > first else \
            "F-AIHSMC ahead, the lead not growing"
    else:
        trend = "F-AIHSMC behind, the gap narrowing" if last > first else \
            "F-AIHSMC behind, the gap not narrowing"
    out[last > 0.0 and last > first].append(
        "The paper: F-AIHSMC's advantage grows from 3 to 4 m/s. Here (plant family, stage-1 "
        "e_x RMSE against the best baseline, + = F-AIHSMC lower): "
        + ", ".join(f"{v:g} m/s {worst[v]:+.0f} %" for v in speeds) + f" ({trend}).")


def verdicts(compare: Mapping[str, Any],
             robustness: Mapping[str, Mapping[str, Any]]) -> tuple[list[str], list[str]]:
    """(sentences where the desk agrees with the paper, sentences where it does not)."""
    out: dict[bool, list[str]] = {True: [], False: []}
    _check_stage1(compare, out)
    _check_ranking(compare, out)
    _check_stage2(compare, out)
    _check_table5_and_torque(compare, out)
    _check_speed_trend(robustness, out)
    return out[True], out[False]
