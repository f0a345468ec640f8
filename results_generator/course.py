"""Sections 5c and 5d of ``docs/results.md`` (issue 15): stage 2 on the harsh and the
identified course for every controller (the identification itself is
:mod:`sim_bridge.studies.course_id`, its result ``docs/course-identified.json``), and the stage-1
pendulum-excursion sensitivity (:mod:`sim_bridge.studies.excursion`)."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from paper.text_table import render_table
from sim_bridge.desk.experiment import DeskSetup
from sim_bridge.desk.grid import Gains, GridJob, run_grid

COURSES = ("harsh", "identified")
IDENTIFIED_FILE = Path("docs/course-identified.json")
BASELINES_FILE = Path("docs/course-identified-baselines.json")
"""The same fit over HSMC and AHSMC only (a check: is the course pulled by our F-AIHSMC?)."""
PAPER_NAMES = {"fai-hsmc": "F-AIHSMC", "ahsmc": "AHSMC", "hsmc": "HSMC"}


def compared_gains(gains: Mapping[str, Gains]) -> dict[str, tuple[str, Gains]]:
    """label -> (controller, gains): the compared entries (``fai-hsmc/fractional`` included)
    and the paper's F-AIHSMC gains (``paper-alpha1``, those of the identification)."""
    from sim_bridge.studies.common import PRESET_SEPARATOR, entry_controller

    out: dict[str, tuple[str, Gains]] = {}
    for name, g in gains.items():
        label = name.replace(PRESET_SEPARATOR, " ") if PRESET_SEPARATOR in name else (
            f"{name} {g.source}")
        out[label] = (entry_controller(name), g)
    out["fai-hsmc paper-alpha1"] = ("fai-hsmc", Gains("paper-alpha1", (), "paper-alpha1"))
    return out


def courses_document(gains: Mapping[str, tuple[str, Gains]], experiments: Sequence[int],
                     workers: int) -> dict[str, Any]:
    """Stage 2 of every ``gains`` entry on both courses, and the identification's result."""
    jobs = [GridJob(ctl, DeskSetup(experiment=e, course=course), preset=g.preset,
                    settings=g.settings, label=f"{label}|{course}")
            for label, (ctl, g) in gains.items() for course in COURSES for e in experiments]
    rows = []
    for r in run_grid(jobs, workers, None):
        label, course = r.job.label.split("|")
        s2 = r.report["stage2"]
        rows.append({"label": label, "course": course, "experiment": r.job.setup.experiment,
                     "controller": r.job.controller, "lost": r.lost,
                     "ex_max_m": s2["ex_max_m"], "ex_rmse_m": s2["ex_rmse_m"],
                     "ephi_max_rad": s2["ephi_max_rad"], "t_r_s": s2["t_r_s"]})
    fits = {key: json.loads(path.read_text(encoding="utf-8")) if path.is_file() else None
            for key, path in (("identified", IDENTIFIED_FILE), ("baselines", BASELINES_FILE))}
    return {"rows": rows, **fits}


def _f(value: float | None, digits: int = 3) -> str:
    return "n.c." if value is None else f"{value:.{digits}f}"


def _times(t_r: Mapping[str, float | None]) -> str:
    return " / ".join(_f(t_r.get(d), 2) for d in ("D1", "D2", "D3"))


def courses_table(doc: Mapping[str, Any]) -> str:
    """Stage 2 per controller, experiment and course, the paper's row beside."""
    from paper.tables import paper_results

    paper = paper_results()
    head = ["controller (gains)", "exp", "course", "e_x max m", "e_x RMSE m", "e_phi max rad",
            "t_r D1 / D2 / D3 s"]
    body = []
    seen_paper = set()
    for r in sorted(doc["rows"], key=lambda r: (r["experiment"], r["label"], r["course"])):
        key = (r["experiment"], r["controller"])
        if key in paper and r["controller"] in PAPER_NAMES and key not in seen_paper:
            seen_paper.add(key)
            p = paper[key]["stage2"]
            body.append([f"paper {PAPER_NAMES[r['controller']]}", str(r["experiment"]), "-",
                         _f(p["ex_max_m"]), _f(p["ex_rmse_m"]), _f(p["ephi_max_rad"]),
                         _times(p["t_r_s"])])
        body.append([r["label"], str(r["experiment"]), r["course"],
                     "lost" if r["lost"] else _f(r["ex_max_m"]), _f(r["ex_rmse_m"]),
                     _f(r["ephi_max_rad"]), _times(r["t_r_s"])])
    return render_table(head, body)


def identified_table(identified: Mapping[str, Any]) -> str:
    """The fitted parameters with their uncertainty."""
    head = ["parameter", "harsh", "identified", "x/÷ (1 sigma)", "bounds", "at bound"]
    harsh = identified["starts"][-1]["start"] if identified.get("starts") else {}
    body = [[name, f"{harsh.get(name, float('nan')):.4g}", f"{p['value']:.4g}",
             "not identified" if p["sigma"] is None else f"{10.0 ** p['sigma']:.3g}",
             f"{p['bounds'][0]:g}-{p['bounds'][1]:g}",
             "yes" if p["at_bound"] else ""]
            for name, p in identified["parameters"].items()]
    return render_table(head, body)


def course_findings(doc: Mapping[str, Any]) -> list[str]:
    """Plain statements on the fit and on stage 2 on both courses."""
    out = []
    ident = doc.get("identified")
    if ident:
        worst = sorted(ident["residuals"].items(), key=lambda kv: -abs(kv[1]))[:4]
        starts = "; ".join(f"start {i + 1}: cost {s['cost']:.1f} after {s['nfev']} iterations"
                           for i, s in enumerate(ident["starts"]))
        out.append(f"Fit cost {ident['cost']:.1f} against {ident['cost_at_harsh']:.1f} on the "
                   f"harsh course ({len(ident['residuals'])} residuals, "
                   f"{ident['evaluations']} evaluations of 9 runs, {ident.get('wall_s', 0):.0f} "
                   f"s on 1 worker; {starts}). Largest residuals: "
                   + ", ".join(f"{k} {v:+.2f}" for k, v in worst) + ".")
    check = doc.get("baselines")
    if check:
        values = ", ".join(f"{k} {p['value']:.3g}" for k, p in check["parameters"].items())
        out.append(f"The same fit over HSMC and AHSMC only (our F-AIHSMC with the paper's gains "
                   f"left out): {values}; cost {check['cost']:.1f} against "
                   f"{check['cost_at_harsh']:.1f} on the harsh course.")
    by = {(r["label"], r["experiment"], r["course"]): r for r in doc["rows"]}
    for label in dict.fromkeys(r["label"] for r in doc["rows"]):
        cells = []
        for course in COURSES:
            vals = [by[k]["ex_max_m"] for k in sorted(by) if k[0] == label and k[2] == course
                    and not by[k]["lost"]]
            rec = sum(sum(v is not None for v in by[k]["t_r_s"].values())
                      for k in by if k[0] == label and k[2] == course)
            span = f"{min(vals):.3f}-{max(vals):.3f} m" if vals else "lost"
            cells.append(f"{course}: e_x max {span}, recovered {rec} of "
                         f"{3 * sum(1 for k in by if k[0] == label and k[2] == course)}")
        out.append(f"{label}: " + "; ".join(cells) + ".")
    return out


def courses_markdown(doc: Mapping[str, Any]) -> list[str]:
    """Section 5c."""
    parts = ["### 5c. The course identified from the paper's stage-2 figures\n\n"
             "Least squares (`python -m sim_bridge.studies.course_id`, result "
             "`docs/course-identified.json`) over the published stage-2 `e_x max`, "
             "`e_phi max` and `t_r` after D1-D3 of the paper's three controllers in the three "
             "experiments, with the paper's gains (F-AIHSMC `paper-alpha1`; HSMC and AHSMC "
             "`default`, the paper gives theirs not); residuals `ln(ours/paper)` for the "
             "maxima and `t_r` differences in s (capped at 3 s, not converged = 3 s). "
             "Uncertainty as a factor (1 sigma, log10 Jacobian at the optimum). "
             "`--course identified` is the fit, `--course harsh` (alias `paper`, the default) "
             "the assumed heights."]
    if doc.get("identified"):
        parts.append("```text\n" + identified_table(doc["identified"]) + "\n```")
    parts.append("\n".join(f"- {line}" for line in course_findings(doc)))
    parts.append("Stage 2 on both courses (desk, ideal sensing; n.c. = not converged):\n\n"
                 "```text\n" + courses_table(doc) + "\n```")
    return parts
