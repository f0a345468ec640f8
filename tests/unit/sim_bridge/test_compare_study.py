"""``spherepilot-sim compare``: the JSON schema, the figures, Table 5's arithmetic, the text."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from paper.tables import paper_results
from sim_bridge.cli import main
from sim_bridge.studies.improvement import improvement, improvement_table

INDICATOR_KEYS = {"experiment", "controller", "speed_mps", "source", "band", "stage1", "stage2",
                  "converged", "tau_max_nm", "tau_tv_nm_per_s", "sim_s", "wall_s", "gains"}
IMPROVEMENT_KEYS = {"experiment", "baseline", "stage", "indicator", "feature", "ours_fai",
                    "ours_baseline", "ours_pct", "paper_fai", "paper_baseline", "paper_pct"}
PNG = b"\x89PNG\r\n\x1a\n"


def run_cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    try:
        code = main(list(argv))
    except SystemExit as exc:  # argparse usage errors
        code = int(exc.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def grid(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path]:
    out = tmp_path_factory.mktemp("figs")
    done = subprocess.run(
        [sys.executable, "-m", "sim_bridge.cli", "compare", "--exp", "1", "--controllers",
         "fai-hsmc", "hsmc", "pid", "--json", "--out", str(out), "--workers", "2"],
        capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout), out


def test_given_json_then_rows_and_improvement_only(grid: tuple[dict, Path]) -> None:
    document, _ = grid
    assert set(document) == {"rows", "improvement"}
    assert [(r["experiment"], r["controller"]) for r in document["rows"]] == [
        (1, "fai-hsmc"), (1, "hsmc"), (1, "pid")]
    for row in document["rows"]:
        assert set(row) == {"experiment", "controller", "ours", "paper"}
        assert set(row["ours"]) >= INDICATOR_KEYS
        assert row["ours"]["source"] == "desk" and row["ours"]["gains"] == "default"
    fai, hsmc, pid = (r["paper"] for r in document["rows"])
    assert fai["stage1"]["t_r_s"] == 7.21 and hsmc["stage1"]["t_r_s"] == 9.57
    assert set(fai) == {"stage1", "stage2"} and pid is None
    assert all(set(r) == IMPROVEMENT_KEYS for r in document["improvement"])
    versus_pid = [r for r in document["improvement"] if r["baseline"] == "pid"]
    assert versus_pid and all(r["paper_pct"] is None for r in versus_pid)


def test_given_out_then_one_png_per_experiment(grid: tuple[dict, Path]) -> None:
    _, out = grid
    assert [p.name for p in out.iterdir()] == ["compare-exp1.png"]
    assert (out / "compare-exp1.png").read_bytes()[:8] == PNG


def test_table5_is_baseline_minus_fai_over_baseline(grid: tuple[dict, Path]) -> None:
    document, _ = grid
    for row in document["improvement"]:
        f, b = row["ours_fai"], row["ours_baseline"]
        if f is None or b is None:
            assert row["ours_pct"] is None
        else:
            assert row["ours_pct"] == pytest.approx((b - f) / b * 100.0)
    rows = {(r["stage"], r["indicator"], r["feature"]): r for r in document["improvement"]
            if r["baseline"] == "hsmc"}
    # the paper's Table 5, stage 1, F-AIHSMC against HSMC in experiment 1
    for key, pct in {"t_r_s": 24.67, "ex_max_m": 18.43, "ex_rmse_m": 32.29,
                     "ephi_max_rad": 10.89, "ephi_rmse_rad": 29.92}.items():
        assert rows[("stage1", key, None)]["paper_pct"] == pytest.approx(pct, abs=0.011)


def test_improvement_table_has_ours_and_paper_lines() -> None:
    fai = {"experiment": 3, "controller": "fai-hsmc", **paper_results()[(3, "fai-hsmc")]}
    base = {"experiment": 3, "controller": "ahsmc", **paper_results()[(3, "ahsmc")]}
    fai["stage1"]["t_r_s"] = 9.0  # "ours": slower than the published 8.82 s
    rows = improvement([fai, base], paper_results())
    t_r = next(r for r in rows if r["stage"] == "stage1" and r["indicator"] == "t_r_s")
    assert t_r["ours_pct"] == pytest.approx((10.73 - 9.0) / 10.73 * 100.0)
    assert t_r["paper_pct"] == pytest.approx((10.73 - 8.82) / 10.73 * 100.0)
    text = improvement_table(rows)
    assert "↓17.80%" in text and "↓16.12%" in text  # paper's Table 5 value and ours
    assert text.count(" ours ") == 3 and text.count(" paper ") == 3


def test_given_text_output_then_table_2_and_5_analogues(capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    code, out, _ = run_cli(capsys, "compare", "--exp", "1", "--controllers", "hsmc",
                           "--workers", "1")
    assert code == 0
    assert "Table 2 analogue" in out and "9.57" in out  # HSMC's published stage-1 t_r
    assert "Table 5 analogue" in out and "nothing to compare" in out


def test_given_a_gains_dir_then_its_files_are_used(capsys: pytest.CaptureFixture[str],
                                                   tmp_path: Path) -> None:
    (tmp_path / "pid.toml").write_text('controller = "pid"\n[gains]\nkx_per_s = 1.0\n',
                                       encoding="utf-8")
    code, out, err = run_cli(capsys, "compare", "--exp", "2", "--controllers", "pid",
                             "--gains-dir", str(tmp_path), "--json", "--workers", "1")
    assert code == 0, err
    assert json.loads(out)["rows"][0]["ours"]["gains"] == str(tmp_path / "pid.toml")


@pytest.mark.parametrize(("argv", "message"), [
    (["compare", "--exp", "4"], "invalid choice: 4"),
    (["compare", "--controllers", "lqr"], "unknown controller 'lqr'"),
    (["compare", "--workers", "0"], "--workers must be at least 1"),
    (["compare", "--gains-dir", "/nonexistent/dir"], "no such directory"),
    (["ablate", "--variants", "nope"], "unknown variant 'nope'"),
    (["robustness", "--seeds", "0"], "--seeds must be at least 1"),
    (["robustness", "--speeds", "-3"], "outside (0, 10] m/s"),
    (["robustness", "--families", "wind"], "invalid choice: 'wind'"),
])
def test_bad_arguments_give_one_line_and_status_2(capsys: pytest.CaptureFixture[str],
                                                  argv: list[str], message: str) -> None:
    code, out, err = run_cli(capsys, *argv)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and message in err
