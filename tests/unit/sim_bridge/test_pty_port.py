"""The emulators' pseudo-terminal: raw bytes out, never blocks, bounded backlog, reopen."""

from __future__ import annotations

import os
import termios
import time
from collections.abc import Iterator

import pytest

from sim_bridge.emulators.pty import PtyPort


@pytest.fixture
def port() -> Iterator[PtyPort]:
    p = PtyPort("test", max_backlog_bytes=4096)
    yield p
    p.close()


def open_reader(path: str) -> int:
    return os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)


def read_all(fd: int, settle_s: float = 0.05) -> bytes:
    out = bytearray()
    deadline = time.monotonic() + settle_s
    while time.monotonic() < deadline:
        try:
            chunk = os.read(fd, 65536)
        except BlockingIOError:
            time.sleep(0.005)
            continue
        out += chunk
    return bytes(out)


def test_given_a_reader_then_bytes_arrive_unchanged(port: PtyPort) -> None:
    assert port.path.startswith("/dev/")
    fd = open_reader(port.path)
    try:
        data = bytes(range(256)) * 4  # raw mode: no CR/LF translation, no echo, no signals
        port.write_message(data)
        assert read_all(fd) == data
        assert port.read_input() == b""  # nothing echoed back
        os.write(fd, b"\xfa\xff\x30\x00\xd1")
        time.sleep(0.01)
        assert port.read_input() == b"\xfa\xff\x30\x00\xd1"
    finally:
        os.close(fd)


def test_given_nobody_reads_then_writes_never_block_and_old_messages_are_dropped(
        port: PtyPort) -> None:
    message = b"M" * 99 + b"\n"
    t0 = time.monotonic()
    for _ in range(2000):  # 200 kB, far beyond the kernel queue and the backlog
        port.write_message(message)
    assert time.monotonic() - t0 < 2.0
    assert port.backlog_bytes <= 4096 + len(message)
    assert port.stats.dropped_messages > 0
    assert port.stats.written_bytes + port.stats.dropped_bytes + port.backlog_bytes == 200_000


def test_given_a_reader_that_reopens_then_it_gets_whole_recent_messages(port: PtyPort) -> None:
    fd = open_reader(port.path)
    port.write_message(b"first\n")
    assert read_all(fd) == b"first\n"
    os.close(fd)
    for i in range(3000):  # while nobody has it open
        port.write_message(b"old %06d\n" % i)
    fd = open_reader(port.path)
    try:
        termios.tcflush(fd, termios.TCIFLUSH)  # what a careful driver does on open
        port.flush()
        stale = read_all(fd)
        port.write_message(b"fresh\n")
        got = stale + read_all(fd)
        lines = got.split(b"\n")
        assert lines[-2] == b"fresh" and lines[-1] == b""
        # the flush may cut the message the kernel held half-written: only the first line
        whole = lines[1:-2]
        assert all(line.startswith(b"old ") and len(line) == 10 for line in whole)
        numbers = [int(line[4:]) for line in whole]
        assert numbers == sorted(numbers) and (not numbers or numbers[-1] == 2999)
    finally:
        os.close(fd)


def test_close_is_idempotent_and_stops_writing() -> None:
    p = PtyPort("x")
    p.close()
    p.close()
    p.write_message(b"ignored")
    assert p.stats.messages == 0
    with pytest.raises(ValueError):
        _ = p.master_fd


def test_given_a_step_of_writes_then_await_readable_returns_once_a_reader_can_read_them(
        port: PtyPort) -> None:
    fd = open_reader(port.path)
    try:
        for step in range(50):  # a lockstep client that reads only after its step's frame
            port.mark()
            message = bytes([step]) * 88
            port.write_message(message)
            assert port.await_readable(time.monotonic() + 1.0)
            # then the step's bytes are readable now, without waiting for the kernel's worker
            assert os.read(fd, 65536) == message
        assert port.stats.late_deliveries == 0
    finally:
        os.close(fd)


def test_given_nobody_reads_then_await_readable_does_not_wait_once_the_queue_is_full(
        port: PtyPort) -> None:
    for _ in range(200):  # 20 kB: the line discipline is full, the rest waits in the kernel
        port.mark()
        port.write_message(b"N" * 100)
        port.await_readable(time.monotonic() + 0.5)
    began = time.monotonic()
    port.mark()
    port.write_message(b"N" * 100)
    assert port.await_readable(time.monotonic() + 0.5)
    assert time.monotonic() - began < 0.25
    assert port.readable_bytes() == 4095
