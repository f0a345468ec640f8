"""The ``docs/results.md`` generator on a tiny study: links, command, generated numbers."""

from __future__ import annotations

import re
from pathlib import Path

from results_generator.generate import Outputs, Size, load_data, run_all, save_data
from results_generator.text import COMMAND, results_markdown


def test_a_tiny_run_gives_a_document_with_its_figures_and_its_numbers(tmp_path: Path) -> None:
    size = Size(plant_seeds=1, noise_seeds=0, combined_seeds=0, speeds_m_s=(3.0,),
                experiments=(1,), variants=("sign",), fractional_operators=("cfe-3",))
    out = Outputs(tmp_path / "docs" / "results.md", tmp_path / "docs" / "figures",
                  tmp_path / "no-gains")
    data = run_all(size, out, workers=1)
    data["workers"] = 1
    text = results_markdown(data, out.markdown.parent)
    assert COMMAND in text.splitlines()[2]
    links = re.findall(r"!\[[^]]*\]\(([^)]+)\)", text)
    assert sorted(Path(link).name for link in links) == [
        "ablate-exp1.png", "compare-exp1.png", "fractional-layer.png", "robustness-speed.png"]
    assert all((out.markdown.parent / link).is_file() for link in links)
    fai = next(r["ours"] for r in data["compare"]["rows"] if r["controller"] == "fai-hsmc")
    t_r = fai["stage1"]["t_r_s"]
    assert f"F-AIHSMC stage 1: t_r {t_r:.3g} s (paper 7.21)" in text
    assert "Robustness, plant family (1 samples per cell)" in text
    assert "## 4. Robustness" in text and "noise family" not in text.split("## 4.")[1]
    assert "## 0. Tuning" in text and "No tuned gains files." in text
    assert "## 5. F-AIHSMC as a fractional controller" in text and "d-alpha/cfe-3" in text
    assert "### 5b. Stage-1 t_r against the convergence definition" in text
    save_data(data, tmp_path / "results.json")  # --render-only gives the same document
    assert results_markdown(load_data(tmp_path / "results.json"), out.markdown.parent) == text


def test_the_tuning_section_names_costs_and_which_gains_are_the_default() -> None:
    from results_generator.tuning import tuning_findings, tuning_table

    runs = {"1": {"t_r_s": 8.3}, "2 perturbed #0": {"t_r_s": None, "lost": True}}
    tuned_runs = {"1": {"t_r_s": 7.1}, "2 perturbed #0": {"t_r_s": 7.9}}
    doc = {"rows": [{"controller": "fai-hsmc", "gains": "docs/gains/fai-hsmc.toml",
                     "start_preset": "paper-alpha1", "start": {"cost": 63.26, "runs": runs},
                     "tuned": {"cost": 21.5, "runs": tuned_runs}, "default_is": "tuned",
                     "default_cost": 21.5, "alpha": 1.0,
                     "record": {"evaluations": 200, "wall_s": 612.0}}]}
    table = tuning_table(doc)
    assert "63.26 -> 21.50" in table and "lost -> 7.90" in table and "= tuned" in table
    (line,) = tuning_findings(doc)
    assert line.startswith("F-AIHSMC: cost 63.26 with preset `paper-alpha1`, 21.50 tuned")
    assert "alpha = 1" in line and "IS this tuned set" in line
    assert tuning_table({"rows": []}) == "(no tuned gains files)"
