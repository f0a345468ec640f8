"""Bad gain overrides and gains files through the real ``spherepilot-sim`` (issue 20): exit
status 2, ONE line on stderr naming the setting, the value and the allowed range, no traceback,
nothing on stdout; for every command that takes ``--set`` or a gains file."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

BAD_FILE = 'controller = "fai-hsmc"\n[gains]\nk1 = [1]\n'
NEGATIVE_FILE = 'controller = "fai-hsmc"\n[gains]\nk1 = -5\n'


def sim(*args: str) -> subprocess.CompletedProcess[str]:
    """``spherepilot-sim ARGS`` as installed (the module when the script is not on PATH)."""
    script = Path(sys.executable).with_name("spherepilot-sim")
    command = [str(script)] if script.exists() else (
        [found] if (found := shutil.which("spherepilot-sim")) else
        [sys.executable, "-m", "sim_bridge.cli"])
    return subprocess.run([*command, *args], capture_output=True, text=True, timeout=120,
                          check=False)


def assert_one_line_refusal(done: subprocess.CompletedProcess[str], *expected: str) -> None:
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr and done.stdout == ""
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    for text in expected:
        assert text in lines[0]


@pytest.mark.parametrize(("args", "expected"), [
    (["--set", "k1=abc"], ("k1 = 'abc'", "[0.01, 20] 1/s", "FAI_K1")),
    (["--set", "k1=-5"], ("k1 = -5", "[0.01, 20] 1/s")),
    (["--controller", "pid", "--set", "kx_per_s=nan"], ("kx_per_s = nan", "[0, 10] 1/s")),
    (["--controller", "ahsmc", "--set", "gamma_per_s2=1e400"], ("gamma_per_s2 = inf", "[0, 20]")),
    (["--set", "fractional=foo"], ("fractional = 'foo'", "cfe, oustaloup, gl")),
    (["--set", "fractional_options={ cfe_order = 0 }"], ("cfe_order = 0", "[1, 10]")),
    (["--controller", "hsmc", "--set", "k1=1"], ("unknown hsmc setting", "valid: c1_per_s")),
])
def test_given_a_bad_set_then_exit_2_with_one_line(args: list[str],
                                                     expected: tuple[str, ...]) -> None:
    assert_one_line_refusal(sim("experiment", *args), *expected)


def test_given_a_bad_gains_file_then_every_command_refuses_it_in_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "fai-hsmc.toml"
    bad.write_text(BAD_FILE, encoding="utf-8")
    expected = (f"gains file {bad}", "k1 = (1,): must be a number in [0.01, 20] 1/s")
    assert_one_line_refusal(sim("experiment", "--gains", str(bad)), *expected)
    assert_one_line_refusal(sim("tune", "--convert", str(bad), "--out-parm",
                                str(tmp_path / "x.parm")), *expected)
    assert not (tmp_path / "x.parm").exists()
    bad.write_text(NEGATIVE_FILE, encoding="utf-8")
    expected = (f"gains file {bad}", "k1 = -5: must be a number in [0.01, 20] 1/s")
    assert_one_line_refusal(sim("ablate", "--gains", str(bad), "--exp", "1", "--workers", "1"),
                            *expected)
    assert_one_line_refusal(sim("compare", "--gains-dir", str(tmp_path), "--exp", "1",
                                "--controllers", "fai-hsmc", "--workers", "1"), *expected)
