"""Section 5 of ``docs/results.md``: F-AIHSMC as a fractional controller (issue 15;
docs/fractional.md): the second layer's stiffness per operator, the closed-loop check that
separates structure from operator accuracy, and the ``fractional`` preset against alpha = 1 and
the baselines (every number from the runs)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from paper.text_table import render_table
from sim_bridge.desk.experiment import DeskSetup
from sim_bridge.desk.grid import GridJob, GridResult, run_grid
from sim_bridge.studies import fractional as sf

PRESET = "fractional"
FIGURE = "fractional-layer.png"


def _row(label: str, res: GridResult) -> dict[str, Any]:
    rep = res.report
    recovered = [k for k, v in rep["stage2"]["t_r_s"].items() if v is not None]
    return {"label": label, "experiment": res.job.setup.experiment, "lost": res.lost,
            "t_r_s": rep["stage1"]["t_r_s"], "ex1_rmse_m": rep["stage1"]["ex_rmse_m"],
            "ephi1_max_rad": rep["stage1"]["ephi_max_rad"],
            "ex2_max_m": rep["stage2"]["ex_max_m"], "ex2_rmse_m": rep["stage2"]["ex_rmse_m"],
            "recovered": recovered, "tau_tv": rep["tau_tv_nm_per_s"]}


def fractional_document(compare_results: Sequence[GridResult], experiments: Sequence[int],
                        figures_dir: Path, workers: int,
                        operators: Sequence[str] | None = None,
                        plant_seeds: int = 0,
                        speeds_m_s: Sequence[float] = ()) -> dict[str, Any]:
    """Run section 5: the preset on ``experiments`` beside the compare runs, the closed-loop
    check (``operators``, default all), the response tables and the figure, and (with
    ``plant_seeds``) the preset in the robustness study's plant family at ``speeds_m_s``."""
    jobs = [GridJob("fai-hsmc", DeskSetup(experiment=e, course="paper", sensors="ideal"),
                    preset=PRESET, label=f"fai-hsmc {PRESET}") for e in experiments]
    versus = [_row(f"fai-hsmc {PRESET}", r) for r in run_grid(jobs, workers, None)]
    versus += [_row(f"{r.job.controller} {r.job.label}", r) for r in compare_results]
    robustness = None
    if plant_seeds > 0 and speeds_m_s:
        from sim_bridge.desk.grid import Gains
        from sim_bridge.studies.robustness import run_robustness

        robustness = run_robustness(("fai-hsmc",), speeds_m_s, plant_seeds, families=("plant",),
                                    workers=workers, gains={"fai-hsmc": Gains(
                                        PRESET, (), f"preset {PRESET}")})
    return {"stiffness": sf.response_document(), "held": sf.held_document(),
            "robustness": robustness,
            "check": sf.run_check(experiments, workers=workers,
                                  operators=operators or sf.CHECK_OPERATORS),
            "versus": versus, "figure": str(sf.plot_responses(figures_dir / FIGURE))}


def _f(value: float | None, digits: int = 2) -> str:
    return "n.c." if value is None else f"{value:.{digits}f}"


def versus_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """The preset beside every compared controller, per experiment."""
    head = ["controller (gains)", "exp", "t_r s", "e_x RMSE st1 m", "e_phi max st1 rad",
            "e_x max st2 m", "e_x RMSE st2 m", "recovered", "tau TV N m/s"]
    body = [[r["label"], str(r["experiment"]), "lost" if r["lost"] else _f(r["t_r_s"]),
             _f(r["ex1_rmse_m"], 3), _f(r["ephi1_max_rad"], 3), _f(r["ex2_max_m"], 3),
             _f(r["ex2_rmse_m"], 3), ",".join(r["recovered"]) or "none", _f(r["tau_tv"], 1)]
            for r in sorted(rows, key=lambda r: (r["experiment"], r["label"]))]
    return render_table(head, body)


def verdict(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """Plain statements: the preset against the alpha = 1 default and the baselines."""
    mine = [r for r in rows if r["label"].endswith(PRESET)]
    out = []
    converged = [r for r in mine if r["t_r_s"] is not None and not r["lost"]]
    out.append(f"`--preset {PRESET}` (alpha < 1, d-alpha second layer) converges in stage 1 "
               f"of {len(converged)} of {len(mine)} experiments.")
    by_exp: dict[int, list[Mapping[str, Any]]] = {}
    for r in rows:
        by_exp.setdefault(r["experiment"], []).append(r)
    for r in mine:
        others = [o for o in by_exp[r["experiment"]] if o is not r]
        default = next((o for o in others if o["label"].startswith("fai-hsmc")), None)
        parts = []
        for key, name, unit in (("t_r_s", "t_r", "s"), ("ex2_max_m", "stage-2 e_x max", "m"),
                                ("ex1_rmse_m", "stage-1 e_x RMSE", "m")):
            if default is not None and r[key] is not None and default[key] is not None:
                parts.append(f"{name} {r[key]:.3g} {unit} against {default[key]:.3g} at "
                             f"alpha = 1")
            valid = [o for o in others if o[key] is not None and not o["lost"]]
            if r[key] is not None and valid:
                best = min(valid, key=lambda o: o[key])
                if best[key] < r[key]:
                    parts.append(f"best {name} {best[key]:.3g} {unit} ({best['label']})")
        recovered = f"recovers from {len(r['recovered'])} of 3 disturbances"
        if default is not None:
            recovered += f" (alpha = 1: {len(default['recovered'])})"
        out.append(f"Experiment {r['experiment']}: " + "; ".join(parts + [recovered]) + ".")
    return out


def fractional_markdown(doc: Mapping[str, Any], md_dir: Path) -> str:
    """Section 5 as markdown."""
    import os

    figure = os.path.relpath(doc["figure"], md_dir).replace(os.sep, "/")
    return "\n\n".join([
        "## 5. F-AIHSMC as a fractional controller (issue 15)",
        "Derivation and stability argument: `docs/fractional.md`. The paper's second layer "
        "`S = c1 S1' + c2 S2'` has, from `e` to `S_i'`, the transfer "
        "`s^(1+a) + 2k s + k^2 s^(1-a)` (ideal), which tends to 0 at low frequency for "
        "`a < 1`; the `d-alpha` layer `S = c1 D^a S1 + c2 D^a S2` keeps `k^2` (the same law "
        "at `a = 1`). Figure: `|H| / k^2` per operator (k = the paper's k1).",
        f"![fractional-layer]({figure})",
        "Stiffness kept, `|H| / k^2` at three frequencies (1 = alpha = 1's position "
        "stiffness):\n\n```text\n" + sf.response_table(doc["stiffness"]) + "\n```",
        "Held error: the second-layer signal `/ k^2` after a unit position error held from "
        "t = 0, computed with the streaming operators (1 = remembered, 0 = forgotten):"
        "\n\n```text\n" + sf.held_table(doc["held"]) + "\n```",
        "Closed-loop check: the paper's gains (alpha = 0.65) with each second layer and "
        "operator, accurate long-memory ones included (desk, paper course, ideal sensing):"
        "\n\n```text\n" + sf.check_table(doc["check"]) + "\n```",
        f"The `{PRESET}` preset beside every compared controller:\n\n"
        + "\n".join(f"- {line}" for line in verdict(doc["versus"]))
        + "\n\n```text\n" + versus_table(doc["versus"]) + "\n```",
        *_robustness_section(doc),
        *_band_section(doc),
    ])


def _robustness_section(doc: Mapping[str, Any]) -> list[str]:
    if not doc.get("robustness"):
        return []
    from sim_bridge.studies.robustness import robustness_tables

    return [f"The `{PRESET}` preset in the robustness study's plant family (the same samples "
            "as section 4; its `fai-hsmc` rows there are the alpha = 1 default):\n\n"
            "```text\n" + robustness_tables(doc["robustness"]) + "\n```"]


def _band_section(doc: Mapping[str, Any]) -> list[str]:
    if "band" not in doc:
        return []
    from results_generator.band import band_findings, band_table

    return ["### 5b. Stage-1 t_r against the convergence definition\n\n"
            "The paper does not define convergence. Stage-1 t_r of the compare runs for each "
            "band and hold time (raw e_x; the findings also try the paper's Savitzky-Golay "
            "smoothing), beside the published t_r:\n\n"
            + "\n".join(f"- {line}" for line in band_findings(doc["band"])),
            "```text\n" + band_table(doc["band"]) + "\n```"]
