"""``spherepilot-sim ablate``: one ingredient changed at a time against the base."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sim_bridge.cli import main
from sim_bridge.studies.ablate import VARIANTS, ablation_table, run_ablation, select_variants

PNG = b"\x89PNG\r\n\x1a\n"


def test_given_one_variant_then_base_and_variant_rows_with_deltas(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code = main(["ablate", "--exp", "1", "--variants", "adapt-off", "--json", "--workers", "1",
                 "--out", str(tmp_path)])
    out, err = capsys.readouterr()
    assert code == 0, err
    document = json.loads(out)
    base, variant = document["rows"]
    assert (base["variant"], variant["variant"]) == ("base", "adapt-off")
    assert variant["settings"] == {"adaptation": "off"} and variant["preset"] == "default"
    assert all(v == 0.0 for v in base["delta"].values() if v is not None)
    d = variant["report"]["stage1"]["ex_rmse_m"] - base["report"]["stage1"]["ex_rmse_m"]
    assert variant["delta"]["e_x RMSE 1"] == pytest.approx(d)
    assert isinstance(variant["converged"], bool) and isinstance(variant["lost"], bool)
    assert (tmp_path / "ablate-exp1.png").read_bytes()[:8] == PNG
    assert "adapt-off" in ablation_table(document)


def test_a_variant_equal_to_the_base_reuses_its_runs() -> None:
    results = run_ablation([2], select_variants(["alpha-1"]), workers=1)
    assert results["alpha-1"] is results["base"]  # one run per experiment, shared


def test_every_variant_names_a_known_setting_or_preset() -> None:
    from onboard.control.registry import make_controller

    assert len({v.name for v in VARIANTS}) == len(VARIANTS)
    for v in VARIANTS:
        make_controller("fai-hsmc", preset=v.preset or "default", settings=dict(v.settings))


def test_given_a_gains_file_of_another_controller_then_usage_error(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    gains = tmp_path / "hsmc.toml"
    gains.write_text('controller = "hsmc"\n', encoding="utf-8")
    assert main(["ablate", "--gains", str(gains), "--variants", "sign"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "not fai-hsmc" in err
