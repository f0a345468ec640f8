"""Findings for ``docs/results.md``, computed from the study documents (never typed by hand).

Each function takes the JSON documents of ``compare``, ``ablate`` or ``robustness`` and returns
markdown bullet text whose every number comes from those documents.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from paper.text_table import num
from sim_bridge.desk.experiment import PAPER_D1_X_M

FAI = "fai-hsmc"
NAMES = {"fai-hsmc": "F-AIHSMC", "ahsmc": "AHSMC", "hsmc": "HSMC", "pid": "PID"}


def name(controller: str) -> str:
    return NAMES.get(controller, controller)


def _rows(compare: Mapping[str, Any], exp: int) -> list[Mapping[str, Any]]:
    return [r for r in compare["rows"] if r["experiment"] == exp]


def experiments(compare: Mapping[str, Any]) -> list[int]:
    return list(dict.fromkeys(r["experiment"] for r in compare["rows"]))


def _ranking(values: Mapping[str, float | None]) -> str:
    done = sorted((v, c) for c, v in values.items() if v is not None)
    failed = [c for c, v in values.items() if v is None]
    text = " < ".join(f"{name(c)} {v:.2f} s" for v, c in done)
    return text + (f" (not converged: {', '.join(name(c) for c in failed)})" if failed else "")


def stage1_findings(compare: Mapping[str, Any]) -> list[str]:
    """F-AIHSMC's stage 1 against the paper, and the stage-1 t_r ranking per experiment."""
    out = []
    for exp in experiments(compare):
        rows = {r["controller"]: r for r in _rows(compare, exp)}
        fai = rows.get(FAI)
        if fai is not None and fai["paper"]:
            o, p = fai["ours"]["stage1"], fai["paper"]["stage1"]
            out.append(
                f"Experiment {exp} ({fai['ours']['speed_mps']:g} m/s), F-AIHSMC stage 1: t_r "
                f"{num(o['t_r_s'], 3, 'n.c.')} s (paper {num(p['t_r_s'], 3, 'n.c.')}), e_x max "
                f"{num(o['ex_max_m'])} m (paper {num(p['ex_max_m'])}), e_phi max "
                f"{num(o['ephi_max_rad'])} rad (paper {num(p['ephi_max_rad'])}).")
        ours = {c: r["ours"]["stage1"]["t_r_s"] for c, r in rows.items()}
        paper = {c: r["paper"]["stage1"]["t_r_s"] for c, r in rows.items() if r["paper"]}
        out.append(f"Experiment {exp} stage-1 t_r ranking, ours: {_ranking(ours)}; "
                   f"paper: {_ranking(paper)}.")
    return out


def stage2_findings(compare: Mapping[str, Any]) -> list[str]:
    """Disturbance stage: e_x max per controller against the paper, recoveries D1-D3."""
    out = []
    for exp in experiments(compare):
        parts, recov = [], []
        for r in _rows(compare, exp):
            o = r["ours"]["stage2"]
            paper = r["paper"]["stage2"]["ex_max_m"] if r["paper"] else None
            parts.append(f"{name(r['controller'])} {num(o['ex_max_m'])} m"
                         + (f" (paper {num(paper)})" if paper is not None else ""))
            t_r = o["t_r_s"] or {}
            recov.append(f"{name(r['controller'])} {sum(v is not None for v in t_r.values())}"
                         f"/{len(t_r)}")
        out.append(f"Experiment {exp} stage 2, e_x max: {', '.join(parts)}; disturbances "
                   f"recovered (band re-entered and held): {', '.join(recov)}.")
    return out


def chattering_findings(compare: Mapping[str, Any]) -> list[str]:
    """Torque total variation (the paper's Fig. 9 claim: F-AIHSMC chatters least)."""
    out = []
    for exp in experiments(compare):
        tv = {r["controller"]: r["ours"]["tau_tv_nm_per_s"] for r in _rows(compare, exp)}
        done = sorted((v, c) for c, v in tv.items() if v is not None)
        out.append(f"Experiment {exp} torque total variation (N m/s): "
                   + ", ".join(f"{name(c)} {v:.2f}" for v, c in done) + ".")
    return out


def ablation_findings(ablate: Mapping[str, Any]) -> list[str]:
    """Which ingredients the default F-AIHSMC cannot do without, and what alpha = 0.65 does."""
    rows = [r for r in ablate["rows"] if r["variant"] != ablate["base"]]
    by_variant: dict[str, list[Mapping[str, Any]]] = {}
    for r in rows:
        by_variant.setdefault(r["variant"], []).append(r)
    base = [r for r in ablate["rows"] if r["variant"] == ablate["base"]]
    lost = [v for v, rs in by_variant.items() if any(r["lost"] for r in rs)]
    broken = [v for v, rs in by_variant.items()
              if v not in lost and not all(r["converged"] for r in rs)]
    harmless = [v for v, rs in by_variant.items() if all(r["converged"] for r in rs)]
    n_base = sum(r["converged"] for r in base)
    out = [f"The base converges in {n_base} of {len(base)} experiments. Changing one "
           f"ingredient loses the robot with: {', '.join(lost) or 'none'}; stops stage-1 "
           f"convergence (robot kept) with: {', '.join(broken) or 'none'}; keeps convergence in "
           f"every experiment with: {', '.join(harmless) or 'none'}."]
    fractional = [v for v in by_variant if v.endswith("-0.65")]
    for v in fractional:
        d = [r["delta"]["e_x RMSE 1"] for r in by_variant[v]]
        ok = sum(r["converged"] for r in by_variant[v])
        shown = ", ".join(num(x, 2) if x is not None else "—" for x in d)
        out.append(f"{v}: converges in {ok} of {len(d)} experiments; stage-1 e_x RMSE change "
                   f"against the base {shown} m (per experiment).")
    return out


def _cell(doc: Mapping[str, Any], controller: str, speed: float) -> Mapping[str, Any] | None:
    for c in doc["cells"]:
        if c["controller"] == controller and c["speed_mps"] == speed:
            return c
    return None


def _loss_times(lost: Mapping[str, Any]) -> str:
    if not lost.get("n"):
        return ""
    lo, hi = f"{lost['p10']:.3g}", f"{lost['p90']:.3g}"
    return f" (t = {lo} s)" if lo == hi else f" (t = {lo}-{hi} s)"


def robustness_findings(robustness: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """Failure rates per controller and speed, and F-AIHSMC's advantage against speed."""
    out = []
    for family, doc in robustness.items():
        speeds: Sequence[float] = doc["config"]["speeds_mps"]
        n = doc["config"]["seeds"]
        controllers = list(dict.fromkeys(c["controller"] for c in doc["cells"]))
        rates = []
        for ctrl in controllers:
            cells = [_cell(doc, ctrl, v) for v in speeds]
            rates.append(f"{name(ctrl)} " + "/".join(
                f"{c['failure_rate']:.0%}" if c else "—" for c in cells))
        lost = [f"{name(c['controller'])} {c['loss_rate']:.0%} at {c['speed_mps']:g} m/s"
                + _loss_times(c.get("lost_at_s") or {})
                for c in doc["cells"] if c["loss_rate"] > 0.0]
        out.append(f"Robustness, {family} family ({n} samples per cell), failure rate at "
                   f"{'/'.join(f'{v:g}' for v in speeds)} m/s: {'; '.join(rates)}. Losses: "
                   f"{', '.join(lost) or 'none'}.")
        trend = []
        for v in speeds:
            adv = [a for a in doc["advantage"] if a["speed_mps"] == v
                   and a["ex_rmse1_m_pct"] is not None]
            if adv:
                best = min(adv, key=lambda a: a["ex_rmse1_m_pct"])
                pct, rival = best["ex_rmse1_m_pct"], name(best["baseline"])
                trend.append(f"{v:g} m/s {pct:+.0f} % vs {rival}")
            else:
                trend.append(f"{v:g} m/s —")
        out.append(f"F-AIHSMC's stage-1 e_x RMSE advantage over the best baseline ({family}; "
                   f"+ = F-AIHSMC lower): {', '.join(trend)}.")
    return out


def sensing_finding(robustness: Mapping[str, Mapping[str, Any]]) -> str | None:
    """Where noisy sensing (nominal robot) loses robots that a perturbed robot with ideal
    sensing keeps: a failure of the estimate, not of the robot's parameters."""
    if "plant" not in robustness or "noise" not in robustness:
        return None
    plant = {(c["controller"], c["speed_mps"]): c["loss_rate"]
             for c in robustness["plant"]["cells"]}
    worse = [c for c in robustness["noise"]["cells"]
             if c["loss_rate"] > plant.get((c["controller"], c["speed_mps"]), 1.0)]
    if not worse:
        return "Noisy sensing loses no robot that the plant family keeps."
    def when(c: Mapping[str, Any]) -> str:
        lost = c.get("lost_at_s") or {}
        if not lost.get("n"):
            return ""
        d1_s = PAPER_D1_X_M / c["speed_mps"]
        return ", after reaching D1" if lost["p10"] >= d1_s else ", before D1" \
            if lost["p90"] < d1_s else ", before and after D1"

    return ("Noisy sensing (nominal robot) loses robots that ideal sensing keeps even with a "
            "perturbed robot: " + ", ".join(
                f"{name(c['controller'])} at {c['speed_mps']:g} m/s "
                f"({c['loss_rate']:.0%} vs {plant[(c['controller'], c['speed_mps'])]:.0%}"
                f"{when(c)})" for c in worse)
            + ". A loss after D1 with the nominal robot is a failure of the estimate over the "
            "course; one before D1, of the start-up transient with noisy feedback.")


def printed_law_finding(ablate: Mapping[str, Any]) -> str:
    """What the law and gains exactly as printed do (the ``paper-printed`` variant)."""
    rows = [r for r in ablate["rows"] if r["variant"] == "paper-printed"]
    if not rows:
        return "The law as printed was not run in this ablation."
    conv = sum(r["converged"] for r in rows)
    lost = sum(r["lost"] for r in rows)
    tv = [r["report"]["tau_tv_nm_per_s"] for r in rows]
    base = [r["report"]["tau_tv_nm_per_s"] for r in ablate["rows"]
            if r["variant"] == ablate["base"]]
    verdict = (" The published runs therefore cannot come from the law exactly as printed."
               if conv == 0 else "")
    return (f"With the paper's gains and law exactly as printed (`paper-printed`) F-AIHSMC "
            f"converges in {conv} of {len(rows)} experiments and loses the robot in {lost}; "
            f"its torque total variation is {', '.join(num(v, 4) for v in tv)} N m/s (the "
            f"base's {', '.join(num(v, 3) for v in base)})."
            + verdict)
