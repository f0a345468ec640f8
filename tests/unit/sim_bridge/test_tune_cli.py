"""``spherepilot-sim tune``: usage errors, the JSON document, and the gains file read back by
``experiment --gains``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sim_bridge.cli import main


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["--controller", "bogus"], "invalid choice"),
        (["--controller", "hsmc", "--budget", "0"], "--budget"),
        (["--controller", "hsmc", "--budget", "-3"], "--budget"),
        (["--controller", "hsmc", "--budget", "many"], "--budget"),
        (["--budget", "5"], "--controller"),
        (["--controller", "hsmc", "--workers", "0"], "--workers"),
        (["--controller", "hsmc", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"],
         "not both"),
        (["--convert", "x.toml"], "--out-parm"),
    ],
)
def test_bad_usage_is_one_line_and_exit_2(
    argv: list[str], fragment: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as info:
        code = main(["tune", *argv])
        raise SystemExit(code)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and fragment in err


def test_the_tuned_gains_file_reruns_in_experiment_with_the_same_indicators(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, parm = tmp_path / "hsmc.toml", tmp_path / "hsmc.parm"
    code = main(["tune", "--controller", "hsmc", "--budget", "2", "--workers", "2", "--seed",
                 "1", "--out", str(out), "--out-parm", str(parm), "--json"])
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    assert {"controller", "budget", "evaluations", "seed", "best_cost", "best", "baseline_cost",
            "indicators", "wall_s"} <= set(doc)
    assert doc["evaluations"] == doc["budget"] == 2 and doc["best_cost"] <= doc["baseline_cost"]
    text = out.read_text(encoding="utf-8")
    assert text.startswith("# tuned by spherepilot-sim tune") and "seed 1" in text
    assert main(["experiment", "--controller", "hsmc", "--gains", str(out), "--exp", "1",
                 "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    tuned = doc["indicators"]["1"]
    assert report["stage1"]["t_r_s"] == tuned["t_r_s"]
    assert report["stage2"]["ex_rmse_m"] == tuned["ex_rmse2_m"]
    assert report["tau_tv_nm_per_s"] == tuned["tau_tv_nm_per_s"]
    lines = [ln.split() for ln in parm.read_text().splitlines() if not ln.startswith("#")]
    assert dict((n, float(v)) for n, v in lines)["CTL_TYPE"] == 2.0
    assert main(["tune", "--convert", str(out), "--out-parm", str(tmp_path / "again.parm")]) == 0
    assert (tmp_path / "again.parm").read_text().splitlines()[1:] == \
        parm.read_text().splitlines()[3:]


def test_converting_a_gains_file_for_another_controller_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    gains = tmp_path / "pid.toml"
    gains.write_text('controller = "pid"\n[gains]\nkx_per_s = 2.0\n', encoding="utf-8")
    code = main(["tune", "--controller", "hsmc", "--convert", str(gains),
                 "--out-parm", str(tmp_path / "p.parm")])
    assert code == 2 and "is for pid" in capsys.readouterr().err
