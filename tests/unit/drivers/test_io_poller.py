"""The loop's selector reader: a real vcan bus with a fake ODrive and a real pseudo-terminal,
read in the test's own thread (no reader thread), and bad descriptors that must not crash it."""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from typing import Any

import can
import pytest

from onboard.drivers import CanDriveClient, DriveClientConfig, ImuReader
from onboard.drivers.io_poller import ERROR_BACKOFF_S, FAILURES_BEFORE_REST, IoPoller
from onboard.protocols import odrive_can as oc
from onboard.protocols.xbus import EulerAngles, ImuSample, encode_mtdata2


def _sample(i: int) -> bytes:
    return encode_mtdata2(ImuSample(packet_counter=i, sample_time_us=2500 * i,
                                    euler=EulerAngles(0.0, 0.1, 0.0), status_word=3))


@pytest.mark.alone
def test_given_a_drive_and_an_imu_when_the_loop_waits_then_it_reads_both_without_threads(
        open_bus: Callable[[], Any], fake_drive: Callable[..., Any],
        make_pty: Callable[[], Any], stream: Callable[..., None]) -> None:
    fake_drive(node_id=0, encoder_period_s=0.002)
    pty = make_pty()
    stream(pty, _sample, 0.0025)
    drives = CanDriveClient(open_bus(), DriveClientConfig(nodes=(0,)))
    imu = ImuReader.open(pty.name, 921600, start=False)
    poller = IoPoller()
    threads = threading.active_count()
    try:
        assert poller.add(drives) and poller.add(imu)
        # when the loop spends 0.4 s waiting in the poller
        end = time.monotonic() + 0.4
        poller.wait_until(end)
        # then frames and samples were read as they came, by this thread alone
        assert time.monotonic() - end < 0.05
        snap = drives.snapshot(0)
        assert snap.encoder_frames > 100 and snap.late_frames < 5
        assert imu.snapshot().samples > 80
        assert threading.active_count() == threads
    finally:
        poller.close()
        imu.close()
        drives.close()


def test_given_a_closed_pty_then_the_poller_rests_it_and_keeps_time(
        make_pty: Callable[[], Any]) -> None:
    pty = make_pty()
    imu = ImuReader.open(pty.name, 921600, start=False)
    poller = IoPoller()
    try:
        assert poller.add(imu)
        os.close(pty.master)  # the device is gone: the descriptor reports readable, no data
        pty.master = -1
        began = time.monotonic()
        poller.wait_until(began + 0.3)
        assert time.monotonic() - began < 0.35
        rests = 0.3 / ERROR_BACKOFF_S + 1
        assert 1 <= poller.failures <= FAILURES_BEFORE_REST * rests  # rested, not spun on
        assert imu.snapshot().read_errors >= 1
    finally:
        poller.close()
        imu.close()


def test_given_a_bus_without_a_descriptor_then_it_is_not_added(recording_bus: Any) -> None:
    poller = IoPoller()
    assert not poller.add(CanDriveClient(recording_bus, DriveClientConfig(nodes=(0,))))
    assert poller.sources == 0
    poller.close()


def test_given_gaps_between_encoder_frames_then_late_ones_are_counted(
        recording_bus: Any, clock: Any) -> None:
    drives = CanDriveClient(recording_bus, DriveClientConfig(nodes=(0,), encoder_late_s=0.01),
                            time_fn=clock)
    arb, data = oc.encode(oc.GetEncoderEstimates(0.0, 0.0), 0)
    for gap_s in (0.0, 0.002, 0.002, 0.015, 0.002, 0.011):
        clock.advance(gap_s)
        drives.on_message_received(can.Message(arbitration_id=arb, data=data,
                                               is_extended_id=False))
    assert drives.snapshot(0).late_frames == 2
    assert drives.snapshot(0).encoder_frames == 6


class _FlakySource:
    """A readable descriptor whose reads fail on the given read numbers (1-based)."""

    def __init__(self, failing_reads: set[int]) -> None:
        self._r, self._w = os.pipe()
        os.write(self._w, b"x")  # always readable
        self.failing_reads = failing_reads
        self.reads = 0

    def fileno(self) -> int:
        return self._r

    def read_ready(self) -> bool:
        self.reads += 1
        return self.reads not in self.failing_reads

    def close(self) -> None:
        os.close(self._r)
        os.close(self._w)


def test_given_one_failed_read_between_good_ones_then_the_source_is_not_rested() -> None:
    source = _FlakySource(failing_reads={2, 5, 8})
    poller = IoPoller()
    try:
        assert poller.add(source)
        for _ in range(10):
            poller.drain()
        # then every drain read it: the isolated failures did not take it out for a rest
        assert source.reads == 10 and poller.failures == 3
    finally:
        poller.close()
        source.close()


def test_given_failed_reads_in_a_row_then_the_source_is_rested() -> None:
    source = _FlakySource(failing_reads=set(range(1, 100)))
    poller = IoPoller()
    try:
        assert poller.add(source)
        for _ in range(10):
            poller.drain()
        assert source.reads == FAILURES_BEFORE_REST  # then resting: not read again at once
        time.sleep(ERROR_BACKOFF_S * 1.5)
        poller.drain()
        assert source.reads == FAILURES_BEFORE_REST + 1  # and tried again after the rest
    finally:
        poller.close()
        source.close()
