"""``spherepilot-sim experiment`` as a user runs it: a real process, its stdout and exit code."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

INDICATOR_KEYS = {
    "experiment", "controller", "speed_mps", "source", "band", "stage1", "stage2",
    "converged", "tau_max_nm", "tau_tv_nm_per_s", "sim_s", "wall_s",
}
STAGE_KEYS = {"t_r_s", "ex_max_m", "ex_rmse_m", "ephi_max_rad", "ephi_rmse_rad"}


def sim(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "sim_bridge.cli", *args],
        capture_output=True, text=True, timeout=120, check=False,
    )


def test_given_json_flag_then_one_document_with_the_interface_schema() -> None:
    done = sim("experiment", "--exp", "2", "--controller", "hsmc", "--course", "flat", "--json")
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert set(report) >= INDICATOR_KEYS
    assert set(report["stage1"]) == STAGE_KEYS
    assert set(report["stage2"]) == STAGE_KEYS
    assert report["experiment"] == 2 and report["speed_mps"] == 3.5
    assert report["band"] == {"eps_x_m": 0.05, "hold_s": 1.0}
    assert report["source"] == "desk"


def test_given_no_json_then_a_table_with_the_papers_values() -> None:
    done = sim("experiment", "--exp", "1", "--controller", "ahsmc", "--course", "flat")
    assert done.returncode == 0, done.stderr
    assert "paper" in done.stdout and "8.07" in done.stdout  # AHSMC's published t_r
    assert "band: |e_x| <= 0.05 m held for 1.0 s" in done.stdout


def test_given_a_gains_file_and_a_plot_then_both_are_used(tmp_path: Path) -> None:
    gains = tmp_path / "gains.toml"
    gains.write_text('controller = "pid"\n[gains]\nkx_per_s = 1.0\n', encoding="utf-8")
    plot = tmp_path / "run.png"
    done = sim("experiment", "--controller", "pid", "--course", "flat", "--gains", str(gains),
               "--plot", str(plot), "--json")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["preset"] == str(gains)
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--preset", "nonsense"], "unknown preset 'nonsense'"),
        (["--set", "k9=1"], "unknown fai-hsmc setting"),
        (["--gains", "/nonexistent/gains.toml"], "cannot read gains file"),
        (["--controller", "hsmc", "--fractional", "gl"], "fai-hsmc controller only"),
    ],
)
def test_given_bad_input_then_exit_2_with_one_line(args: list[str], message: str) -> None:
    done = sim("experiment", *args)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0]
    assert done.stdout == ""


def test_given_a_broken_gains_file_then_exit_2(tmp_path: Path) -> None:
    gains = tmp_path / "broken.toml"
    gains.write_text("controller = \n", encoding="utf-8")
    done = sim("experiment", "--gains", str(gains))
    assert done.returncode == 2 and "not valid TOML" in done.stderr
