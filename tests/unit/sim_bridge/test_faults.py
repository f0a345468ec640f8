"""Fault configuration: the TOML file, the command-line flags, and their merge."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from sim_bridge.service.faults import FaultConfigError, faults_from_flags, load_faults

EXAMPLE = """
[can]
rx_drop_rate = 0.01
tx_drop_rate = 0.02

[[imu.dropout]]
start_s = 5.0
end_s = 5.5

[[rtk.outage]]
start_s = 10.0
end_s = 12.0

[[rtk.fix]]
start_s = 3.0
end_s = 4.0
quality = 5

[[rtk.jump]]
at_s = 8.0
forward_m = 0.5

[[drive.reset]]
node = 1
at_s = 6.0
"""


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "faults.toml"
    p.write_text(text)
    return p


def test_the_documented_example_loads(tmp_path: Path) -> None:
    f = load_faults(write(tmp_path, EXAMPLE))
    assert (f.can_rx_drop_rate, f.can_tx_drop_rate) == (0.01, 0.02)
    assert f.imu_dropouts[0].start_s == 5.0 and f.rtk_outages[0].end_s == 12.0
    assert f.rtk_fixes[0].quality == 5 and math.isinf(f.rtk_jumps[0].duration_s)
    assert f.drive_resets[0].node == 1
    assert f.summary()["rtk_jumps"][0]["duration_s"] is None


@pytest.mark.parametrize("text, needle", [
    ("[cann]\n", "unknown section"),
    ("[can]\nrx_drop = 0.1\n", "unknown key"),
    ("[can]\nrx_drop_rate = 2.0\n", "not in 0..1"),
    ("[[rtk.fix]]\nstart_s = 1\nend_s = 2\nquality = 3\n", "quality"),
    ("[[imu.dropout]]\nstart_s = 2\nend_s = 1\n", "start < end"),
    ("[[rtk.bogus]]\n", "unknown table"),
    ("not toml", "not valid TOML"),
])
def test_bad_files_give_one_line_errors(tmp_path: Path, text: str, needle: str) -> None:
    with pytest.raises(FaultConfigError, match=needle) as info:
        load_faults(write(tmp_path, text))
    assert "\n" not in str(info.value)


def test_missing_file() -> None:
    with pytest.raises(FaultConfigError, match="cannot read"):
        load_faults("/nonexistent/faults.toml")


def test_flags_parse_and_merge_with_the_file(tmp_path: Path) -> None:
    flags = faults_from_flags(["1:2"], ["3:3.5"], ["4:6"], ["7:8:1"], ["9:0.3:1.5"], ["0@2.5"])
    assert flags.rtk_jumps[0].duration_s == 1.5 and flags.drive_resets[0].at_s == 2.5
    merged = load_faults(write(tmp_path, EXAMPLE)).plus(flags, rx_rate=0.5)
    assert merged.can_rx_drop_rate == 0.5 and merged.can_tx_drop_rate == 0.02
    assert len(merged.imu_dropouts) == 2 and len(merged.drive_resets) == 2


@pytest.mark.parametrize("args", [
    (["1"], [], [], [], [], []), ([], [], [], ["1:2:4.5"], [], []),
    ([], [], [], [], [], ["x@1"]), ([], [], [], [], ["1"], []), (["a:b"], [], [], [], [], []),
])
def test_bad_flags(args: tuple[list[str], ...]) -> None:
    with pytest.raises(FaultConfigError):
        faults_from_flags(*args)
