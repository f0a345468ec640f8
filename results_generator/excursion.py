"""Section 5d of ``docs/results.md`` (issue 15): the stage-1 pendulum-excursion sensitivity
(runs in :mod:`sim_bridge.studies.excursion`), as a table and plain findings."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from paper.text_table import render_table
from results_generator.course import PAPER_NAMES
from sim_bridge.desk.grid import Gains
from sim_bridge.studies.excursion import INDICATORS, misfit, run_excursion


def _paper_stage1(controller: str) -> dict[int, dict[str, float]]:
    from paper.tables import paper_results

    paper = paper_results()
    return {exp: paper[(exp, controller)]["stage1"] for exp in (1, 2, 3)
            if (exp, controller) in paper}


def excursion_document(gains: Mapping[str, tuple[str, Gains]],
                       experiments: Sequence[int]) -> dict[str, Any]:
    """Run the sensitivity (one process: ~0.3 s a run) and score each row against the paper
    (F-AIHSMC's figures for both F-AIHSMC presets, each baseline's its own; PID none)."""
    rows = run_excursion(gains, experiments)
    for row in rows:
        controller = gains[row["controller"]][0]
        row["misfit"] = (misfit(row, _paper_stage1(controller))
                         if controller in PAPER_NAMES else None)
    return {"rows": rows, "experiments": list(experiments)}


def _triple(row: Mapping[str, Any], key: str, digits: int) -> str:
    cells = [row["experiments"][e].get(key) for e in sorted(row["experiments"])]
    return " / ".join("n.c." if v is None else f"{v:.{digits}f}" for v in cells)


def excursion_table(doc: Mapping[str, Any]) -> str:
    """Knob value -> stage-1 indicators (experiments 1 / 2 / 3) per controller, paper rows
    first."""
    head = ["knob", "controller (gains)"] + [title for _, title, _ in INDICATORS] + ["misfit"]
    body = []
    for controller, name in PAPER_NAMES.items():
        stage1 = _paper_stage1(controller)
        row = {"experiments": {e: stage1[e] for e in sorted(stage1)}}
        body.append(["paper", name] + [_triple(row, k, d) for k, _, d in INDICATORS] + ["-"])
    for r in doc["rows"]:
        m = r.get("misfit")
        body.append([r["label"], r["controller"]]
                    + [_triple(r, k, d) for k, _, d in INDICATORS]
                    + ["-" if m is None else f"{m:.2f}"])
    return render_table(head, body)


def excursion_findings(doc: Mapping[str, Any]) -> list[str]:
    """Per controller the setting that fits the paper's stage 1 best, and per knob the best
    swing reached."""
    rows = doc["rows"]
    out = []
    for controller in dict.fromkeys(r["controller"] for r in rows):
        mine = [r for r in rows if r["controller"] == controller and r["misfit"] is not None]
        if not mine:
            continue
        plain = next((r for r in mine if r["knob"] == "none"), None)
        best = min(mine, key=lambda r: r["misfit"])
        text = (f"{controller}: best fit to the paper's stage 1 with {best['label']} (misfit "
                f"{best['misfit']:.2f}; e_phi max {_triple(best, 'ephi_max_rad', 3)} rad, t_r "
                f"{_triple(best, 't_r_s', 2)} s, e_x max {_triple(best, 'ex_max_m', 2)} m)")
        if plain is not None:
            text += (f"; the desk as built: misfit {plain['misfit']:.2f}, e_phi max "
                     f"{_triple(plain, 'ephi_max_rad', 3)} rad")
        out.append(text + ".")
    return out


def excursion_markdown(doc: Mapping[str, Any]) -> list[str]:
    """Section 5d."""
    return ["### 5d. The stage-1 pendulum excursion\n\n"
            "The desk's pendulum swings 0.6-1.1 rad in stage 1 against the paper's 0.23-0.31. "
            "One knob at a time between the controller and the robot "
            "(`sim_bridge/studies/excursion.py`): `accel` an acceleration limit on the speed "
            "reference's start (the error is still measured to `x_d = v t`), `smooth` a "
            "first-order low-pass on the measured state, `torque` a lower motor-torque limit, "
            "`lean` a lean limiter (beyond `phi_max` the torque leaning further is held to "
            "`m3 g L sin(phi_max)`). Values are experiments 1 / 2 / 3 (desk, harsh course, "
            "ideal sensing); misfit = mean `|ln(ours/paper)|` over the four indicators and "
            "three experiments (against F-AIHSMC's figures for both F-AIHSMC presets).",
            "\n".join(f"- {line}" for line in excursion_findings(doc)),
            "```text\n" + excursion_table(doc) + "\n```"]
