"""``spherepilot-onboard`` usage and configuration errors: exit 2, one line on stderr."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from onboard.cli import main


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize("argv", [
    [], ["fly"], ["probe", "--seconds", "0"], ["probe", "--seconds", "nan"],
    ["probe", "--seconds", "x"], ["probe", "--bogus"],
])
def test_bad_usage_is_one_line_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]
                                      ) -> None:
    code, out, err = run(argv, capsys)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "error:" in err


def test_probe_without_devices(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(["probe", "--json"], capsys)
    assert code == 2
    assert err == ("spherepilot-onboard: error: no devices: give --config FILE (with a "
                   "[devices] table) or --sim-endpoints FILE\n")


def test_probe_bad_config(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "c.toml"
    path.write_text("[devices]\nbogus = 1\n")
    code, out, err = run(["probe", "--config", str(path), "--json"], capsys)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "unknown key devices.bogus" in err
    code, _, err = run(["probe", "--sim-endpoints", str(tmp_path / "none.json")], capsys)
    assert code == 2 and "cannot be read" in err and err.count("\n") == 1


def test_help_exits_0(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(["probe", "--help"], capsys)
    assert code == 0 and "--sim-endpoints" in out and "--seconds" in out


def test_console_script_entry_point(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "onboard", "probe"], capture_output=True,
                          text=True, timeout=60, cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1
