"""The ``docs/results.md`` generator on a tiny study: links, command, generated numbers."""

from __future__ import annotations

import re
from pathlib import Path

from sim_bridge.results import Outputs, Size, load_data, run_all, save_data
from sim_bridge.results_text import COMMAND, results_markdown


def test_a_tiny_run_gives_a_document_with_its_figures_and_its_numbers(tmp_path: Path) -> None:
    size = Size(plant_seeds=1, noise_seeds=0, speeds_m_s=(3.0,), experiments=(1,),
                variants=("sign",))
    out = Outputs(tmp_path / "docs" / "results.md", tmp_path / "docs" / "figures",
                  tmp_path / "no-gains")
    data = run_all(size, out, workers=1)
    data["workers"] = 1
    text = results_markdown(data, out.markdown.parent)
    assert COMMAND in text.splitlines()[2]
    links = re.findall(r"!\[[^]]*\]\(([^)]+)\)", text)
    assert sorted(Path(link).name for link in links) == [
        "ablate-exp1.png", "compare-exp1.png", "robustness-speed.png"]
    assert all((out.markdown.parent / link).is_file() for link in links)
    fai = next(r["ours"] for r in data["compare"]["rows"] if r["controller"] == "fai-hsmc")
    t_r = fai["stage1"]["t_r_s"]
    assert f"F-AIHSMC stage 1: t_r {t_r:.3g} s (paper 7.21)" in text
    assert "Robustness, plant family (1 samples per cell)" in text
    assert "## 4. Robustness" in text and "noise family" not in text.split("## 4.")[1]
    save_data(data, tmp_path / "results.json")  # --render-only gives the same document
    assert results_markdown(load_data(tmp_path / "results.json"), out.markdown.parent) == text
