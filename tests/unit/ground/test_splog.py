"""The ground station's read-only ``.splog`` reader against files the onboard writer wrote
(the layout is defined once, in ``onboard/log/format.py``; this keeps the copy honest)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ground.runlog.splog import SplogError, read_splog
from onboard.log import LogReader, LogWriter

COLUMNS = [("t_s", "s"), ("x_m", "m"), ("phi_rad", "rad")]


def write_log(path: Path, rows: int, rows_per_block: int = 50) -> np.ndarray:
    data = np.column_stack([np.arange(rows) * 0.002, np.linspace(0, 9, rows),
                            np.sin(np.arange(rows) / 7.0)])
    with LogWriter(path, COLUMNS, rows_per_block=rows_per_block, on_full="wait",
                   meta={"rate_hz": 500.0, "seed": 3}) as log:
        for row in data:
            log.append(tuple(row))
    return data


def test_reads_what_the_onboard_writer_wrote(tmp_path: Path) -> None:
    # given a log of 7 blocks written by onboard.log
    data = write_log(tmp_path / "a.splog", 333)
    # when the ground reader reads it
    log = read_splog(tmp_path / "a.splog")
    # then every column, unit and the meta agree with the onboard reader
    want = LogReader(tmp_path / "a.splog").read()
    assert log.rows == 333 and log.damage is None
    for i, (name, unit) in enumerate(COLUMNS):
        np.testing.assert_array_equal(log.columns[name], want[name])
        np.testing.assert_array_equal(log.columns[name], data[:, i])
        assert log.units[name] == unit
    assert log.meta == {"rate_hz": 500.0, "seed": 3}


def test_a_torn_tail_keeps_the_whole_blocks_and_says_where(tmp_path: Path) -> None:
    path = tmp_path / "torn.splog"
    write_log(path, 200)
    size = path.stat().st_size
    path.write_bytes(path.read_bytes()[: size - 300])  # cut inside the last block
    log = read_splog(path)
    assert log.rows == 150 and log.damage is not None and "truncated" in log.damage
    assert log.rows == LogReader(path).rows


def test_a_flipped_bit_stops_at_that_block(tmp_path: Path) -> None:
    path = tmp_path / "flip.splog"
    write_log(path, 200)
    raw = bytearray(path.read_bytes())
    raw[-100] ^= 0x01
    path.write_bytes(bytes(raw))
    log = read_splog(path)
    assert log.rows == 150 and "CRC" in (log.damage or "")


@pytest.mark.parametrize("content, needle", [
    (None, "cannot read"),
    (b"", "too short"),
    (b"PK\x03\x04" + b"\0" * 40, "not a SpherePilot log"),
    (b"SPLOG01\n\x10\x00\x00\x00\x00\x00\x00\x00{}", "truncated"),
])
def test_unreadable_files_give_one_line(tmp_path: Path, content: bytes | None,
                                        needle: str) -> None:
    path = tmp_path / "bad.splog"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(SplogError) as err:
        read_splog(path)
    assert needle in str(err.value) and "\n" not in str(err.value)
