"""The onboard log (.splog): round trip, torn tails and damage, CSV export, cost and memory."""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
import tracemalloc
from pathlib import Path
from typing import Literal

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from onboard.log import LogFormatError, LogReader, LogWriter, to_csv
from onboard.log import __main__ as log_cli
from onboard.log import writer as writer_module
from onboard.log.format import BLOCK_HEADER, HEADER_PREFIX

COLS = [("t_s", "s"), ("x_m", "m"), ("tau_nm", "N.m")]
FIXTURE_OK = [HealthCheck.function_scoped_fixture]  # each example writes its own file name


def block_bytes(rows: int, cols: int) -> int:
    return BLOCK_HEADER.size + rows * cols * 8


def write_log(
    path: Path, data: np.ndarray, rows_per_block: int, *, background: bool,
    on_full: Literal["drop", "wait"] = "drop",
) -> None:
    columns = [(f"c{i}", "u") for i in range(data.shape[1])]
    with LogWriter(path, columns, rows_per_block=rows_per_block, background=background,
                   on_full=on_full) as log:
        for row in data:
            log.append(row)


def bits(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a, dtype="<f8").tobytes()


# --- round trip -----------------------------------------------------------------------------
@settings(max_examples=40, deadline=None, suppress_health_check=FIXTURE_OK)
@given(
    n_cols=st.integers(1, 6),
    n_rows=st.integers(0, 300),
    rows_per_block=st.integers(1, 64),
    background=st.booleans(),
    data=st.data(),
)
def test_round_trip_keeps_every_value_bit_for_bit(
    tmp_path: Path, n_cols: int, n_rows: int, rows_per_block: int, background: bool,
    data: st.DataObject,
) -> None:
    values = data.draw(st.lists(st.floats(allow_nan=True, allow_infinity=True),
                                min_size=n_rows * n_cols, max_size=n_rows * n_cols))
    table = np.array(values, dtype=float).reshape(n_rows, n_cols)
    path = tmp_path / f"rt-{n_cols}-{n_rows}-{rows_per_block}-{background}.splog"
    path.unlink(missing_ok=True)
    write_log(path, table, rows_per_block, background=background, on_full="wait")
    reader = LogReader(path)
    out = reader.read()
    assert list(out) == [f"c{i}" for i in range(n_cols)]
    for i in range(n_cols):
        assert bits(out[f"c{i}"]) == bits(table[:, i])
    assert reader.rows == n_rows and not reader.torn_tail and reader.damage is None
    assert reader.blocks_ok == math.ceil(n_rows / rows_per_block)


def test_header_keeps_schema_units_and_meta(tmp_path: Path) -> None:
    path = tmp_path / "m.splog"
    with LogWriter(path, COLS, meta={"controller": "fai-hsmc", "rate_hz": 500}) as log:
        log.append([0.0, 1.0, 2.0])
    reader = LogReader(path)
    assert [(c.name, c.unit) for c in reader.columns] == COLS
    assert reader.units["tau_nm"] == "N.m"
    assert reader.meta == {"controller": "fai-hsmc", "rate_hz": 500}


def test_given_bad_rows_or_schema_then_value_error(tmp_path: Path) -> None:
    with LogWriter(tmp_path / "a.splog", COLS) as log:
        with pytest.raises(ValueError, match="3 columns"):
            log.append([1.0, 2.0])
        with pytest.raises(ValueError):
            log.append([1.0, 2.0, 3.0, 4.0])
    with pytest.raises(ValueError, match="closed"):
        log.append([1.0, 2.0, 3.0])
    log.close()  # idempotent
    with pytest.raises(ValueError, match="duplicate"):
        LogWriter(tmp_path / "b.splog", [("a", ""), ("a", "")])
    with pytest.raises(ValueError, match="at least one"):
        LogWriter(tmp_path / "c.splog", [])
    with pytest.raises(LogFormatError, match="cannot create"):
        LogWriter(tmp_path / "a.splog", COLS)  # never overwrites a log by accident


# --- blocks and flushing --------------------------------------------------------------------
def test_blocks_are_written_when_full_or_old_whichever_first(tmp_path: Path) -> None:
    now = [0.0]
    path = tmp_path / "t.splog"
    log = LogWriter(path, COLS, rows_per_block=5, flush_interval_s=0.5, background=False,
                    clock=lambda: now[0])
    for _ in range(5):  # full
        log.append([now[0], 0.0, 0.0])
    assert log.blocks_written == 1
    for _ in range(3):  # 3 rows, 0.1 s apart: not yet old
        now[0] += 0.1
        log.append([now[0], 0.0, 0.0])
    assert log.blocks_written == 1
    now[0] += 0.35  # first row of this block is now 0.55 s old
    log.append([now[0], 0.0, 0.0])
    assert log.blocks_written == 2 and log.rows_written == 9
    log.append([now[0], 0.0, 0.0])
    log.flush()  # the short block reaches the disk
    assert LogReader(path).rows == 10
    log.close()


def test_given_an_unflushed_writer_then_the_file_holds_the_blocks_before(tmp_path: Path) -> None:
    path = tmp_path / "live.splog"
    log = LogWriter(path, COLS, rows_per_block=10)
    for i in range(25):
        log.append([float(i), 0.0, 0.0])
    log._pending.join()  # type: ignore[union-attr]  # let the writer catch up (no flush)
    reader = LogReader(path)
    assert reader.rows == 20 and not reader.torn_tail
    np.testing.assert_array_equal(reader.read()["t_s"], np.arange(20.0))
    log.close()


# --- crashes and damage ---------------------------------------------------------------------
N_COLS, RPB, N_BLOCKS = 3, 7, 6
REFERENCE = np.arange(N_COLS * RPB * N_BLOCKS, dtype=float).reshape(-1, N_COLS) * 0.5


@pytest.fixture(scope="module")
def clean_log(tmp_path_factory: pytest.TempPathFactory) -> tuple[bytes, int]:
    path = tmp_path_factory.mktemp("clean") / "clean.splog"
    write_log(path, REFERENCE, RPB, background=False)
    raw = path.read_bytes()
    header_end = len(raw) - N_BLOCKS * block_bytes(RPB, N_COLS)
    assert header_end > HEADER_PREFIX.size
    return raw, header_end


def check_prefix(path: Path, complete_blocks: int, torn: bool) -> None:
    reader = LogReader(path)
    out = reader.read()
    assert reader.blocks_ok == complete_blocks
    assert reader.torn_tail is torn
    rows = complete_blocks * RPB
    for i in range(N_COLS):
        assert bits(out[f"c{i}"]) == bits(REFERENCE[:rows, i])


@settings(max_examples=80, deadline=None, suppress_health_check=FIXTURE_OK)
@given(cut=st.floats(0.0, 1.0))
def test_given_a_file_truncated_anywhere_after_the_header_then_the_complete_blocks_are_read(
    tmp_path: Path, clean_log: tuple[bytes, int], cut: float
) -> None:
    raw, header_end = clean_log
    offset = header_end + round(cut * (len(raw) - header_end))
    path = tmp_path / "cut.splog"
    path.write_bytes(raw[:offset])
    size = block_bytes(RPB, N_COLS)
    complete, rest = divmod(offset - header_end, size)
    check_prefix(path, complete, torn=rest != 0)


@settings(max_examples=80, deadline=None, suppress_health_check=FIXTURE_OK)
@given(where=st.floats(0.0, 1.0, exclude_max=True), flip=st.integers(1, 255))
def test_given_a_damaged_byte_then_the_blocks_before_it_are_read_and_the_damage_reported(
    tmp_path: Path, clean_log: tuple[bytes, int], where: float, flip: int
) -> None:
    raw, header_end = clean_log
    offset = header_end + int(where * (len(raw) - header_end))
    damaged = bytearray(raw)
    damaged[offset] ^= flip
    path = tmp_path / "flip.splog"
    path.write_bytes(bytes(damaged))
    check_prefix(path, (offset - header_end) // block_bytes(RPB, N_COLS), torn=True)
    assert LogReader(path).damage


def test_given_garbage_appended_then_it_is_a_torn_tail(
    tmp_path: Path, clean_log: tuple[bytes, int]
) -> None:
    path = tmp_path / "junk.splog"
    path.write_bytes(clean_log[0] + b"SPBK\xff\xff\xff\xff" + b"\x00" * 100)
    check_prefix(path, N_BLOCKS, torn=True)
    assert "damaged block header" in (LogReader(path).damage or "")


@pytest.mark.parametrize("offset", [0, 3, HEADER_PREFIX.size, HEADER_PREFIX.size + 5])
def test_given_a_damaged_or_truncated_header_then_a_one_line_error(
    tmp_path: Path, clean_log: tuple[bytes, int], offset: int
) -> None:
    raw = clean_log[0]
    flipped = bytearray(raw)
    flipped[offset] ^= 0x40
    for i, content in enumerate((bytes(flipped), raw[:offset])):
        path = tmp_path / f"h{i}.splog"
        path.write_bytes(content)
        with pytest.raises(LogFormatError) as info:
            LogReader(path)
        assert "\n" not in str(info.value) and str(path) in str(info.value)


def test_given_a_writer_killed_mid_run_then_the_reader_returns_whole_blocks(
    tmp_path: Path,
) -> None:
    path = tmp_path / "killed.splog"
    script = (
        "import sys, time\n"
        "from onboard.log import LogWriter\n"
        f"log = LogWriter({str(path)!r}, [('i', ''), ('x', 'm')], rows_per_block=10,"
        " on_full='wait')\n"
        "i = 0\n"
        "while True:\n"
        "    log.append((float(i), i * 0.5)); i += 1\n"
        "    if i == 205: print('ready', flush=True)\n"
        "    if i > 205: time.sleep(0.0002)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        time.sleep(0.05)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    reader = LogReader(path)
    out = reader.read()
    assert reader.rows >= 200 and reader.rows % 10 == 0
    np.testing.assert_array_equal(out["i"], np.arange(reader.rows, dtype=float))
    np.testing.assert_array_equal(out["x"], out["i"] * 0.5)


# --- disk trouble ---------------------------------------------------------------------------
def test_given_a_stalled_disk_then_append_drops_blocks_instead_of_waiting(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    gate = threading.Event()
    real = writer_module.encode_block

    def slow_encode(rows: np.ndarray) -> bytes:
        gate.wait(5.0)
        return real(rows)

    monkeypatch.setattr(writer_module, "encode_block", slow_encode)
    path = tmp_path / "stall.splog"
    log = LogWriter(path, COLS, rows_per_block=10, max_pending_blocks=2)
    start = time.perf_counter()
    for i in range(100):
        log.append([float(i), 0.0, 0.0])
    assert time.perf_counter() - start < 1.0  # never waited for the gate
    assert log.dropped_rows >= 60
    gate.set()
    log.close()
    assert LogReader(path).rows + log.dropped_rows == 100


def test_given_a_write_error_then_append_keeps_going_and_flush_reports_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "err.splog"
    log = LogWriter(path, COLS, rows_per_block=4, background=False)

    def full(fd: int, data: object) -> int:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(writer_module.os, "write", full)
    for i in range(10):
        log.append([float(i), 0.0, 0.0])  # never raises for I/O
    assert log.error is not None and log.dropped_rows == 8
    with pytest.raises(LogFormatError, match="No space left"):
        log.flush()
    monkeypatch.undo()
    with pytest.raises(LogFormatError):
        log.close()


# --- CSV ------------------------------------------------------------------------------------
def test_csv_conversion_round_trips_values_including_nan_and_inf(tmp_path: Path) -> None:
    path = tmp_path / "c.splog"
    rows = [[0.0, 1.25, -0.0], [0.002, math.nan, math.inf], [0.004, -math.inf, 1e-300]]
    with LogWriter(path, COLS) as log:
        for r in rows:
            log.append(r)
    report = to_csv(path)
    assert report.out == str(tmp_path / "c.csv") and report.rows == 3 and not report.torn_tail
    with open(report.out, newline="") as handle:
        table = list(csv.reader(handle))
    assert table[0] == ["t_s", "x_m", "tau_nm"]
    got = np.array([[float(v) for v in line] for line in table[1:]])
    assert bits(got) == bits(np.array(rows))


def test_cli_converts_reports_json_and_fails_cleanly_on_bad_input(
    tmp_path: Path, clean_log: tuple[bytes, int], capsys: pytest.CaptureFixture[str]
) -> None:
    raw, _ = clean_log
    torn = tmp_path / "torn.splog"
    torn.write_bytes(raw[:-5])
    out = tmp_path / "out.csv"
    assert log_cli.main([str(torn), "--out", str(out), "--json"]) == 0
    captured = capsys.readouterr()
    report = json.loads(captured.out)
    assert report["rows"] == (N_BLOCKS - 1) * RPB and report["torn_tail"] is True
    assert "warning" in captured.err and out.exists()
    assert len(out.read_text().splitlines()) == 1 + (N_BLOCKS - 1) * RPB
    not_a_log = tmp_path / "x.splog"
    not_a_log.write_text("hello")
    for bad in (str(not_a_log), str(tmp_path / "missing.splog")):
        assert log_cli.main([bad]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error:") and err.count("\n") == 1
    with pytest.raises(SystemExit) as info:
        log_cli.main([])
    assert info.value.code == 2


def test_python_dash_m_entry_point(tmp_path: Path, clean_log: tuple[bytes, int]) -> None:
    path = tmp_path / "e.splog"
    path.write_bytes(clean_log[0])
    done = subprocess.run([sys.executable, "-m", "onboard.log", str(path)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "e.csv").exists() and "wrote 42 rows x 3 columns" in done.stderr


# --- cost and memory ------------------------------------------------------------------------
def test_memory_stays_bounded_however_long_the_run(tmp_path: Path) -> None:
    n_cols, n_rows = 16, 40_000  # 5 MB of samples
    row = np.arange(n_cols, dtype=float)
    tracemalloc.start()
    try:
        with LogWriter(tmp_path / "mem.splog", [(f"c{i}", "") for i in range(n_cols)],
                       on_full="wait") as log:
            for _ in range(n_rows):
                log.append(row)
            _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    pool = (8 + 1) * 250 * n_cols * 8  # default max_pending_blocks + 1 buffers
    assert peak < pool + 1_000_000 < n_rows * n_cols * 8
    assert os.path.getsize(tmp_path / "mem.splog") > n_rows * n_cols * 8


def test_append_is_cheap(tmp_path: Path) -> None:
    row = [float(i) for i in range(24)]
    with LogWriter(tmp_path / "cost.splog", [(f"c{i}", "") for i in range(24)],
                   on_full="wait") as log:
        start = time.perf_counter()
        for _ in range(20_000):
            log.append(row)
        per_append_us = (time.perf_counter() - start) / 20_000 * 1e6
    assert per_append_us < 20.0  # ~2 us on a desktop; generous for slow CI machines
