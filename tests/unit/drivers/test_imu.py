"""IMU reader over a pseudo-terminal the test writes Xbus bytes into."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from onboard.drivers.imu import ImuReader, pitch_rad
from onboard.protocols.xbus import EulerAngles, ImuSample, Quaternion, Vector3, encode_mtdata2
from onboard.support.errors import DeviceError

Wait = Callable[..., None]


def sample(counter: int, time_us: int, pitch: float = 0.1) -> ImuSample:
    return ImuSample(packet_counter=counter, sample_time_us=time_us,
                     euler=EulerAngles(0.01, pitch, -0.5),
                     acceleration_m_s2=Vector3(0.0, 0.0, 9.81),
                     rate_of_turn_rad_s=Vector3(0.0, 0.2, 0.0), status_word=3)


@pytest.fixture
def pty(make_pty: Callable[[], Any]) -> Any:
    return make_pty()


@pytest.fixture
def imu(pty: Any, clock: Any) -> Iterator[ImuReader]:
    reader = ImuReader.open(pty.name, 921600, time_fn=clock, timeout_s=0.05)
    yield reader
    reader.close()


def test_samples_with_host_and_device_times(imu: ImuReader, pty: Any, clock: Any,
                                            wait: Wait) -> None:
    # given three samples 2.5 ms apart on the device clock
    for i in range(3):
        pty.write(encode_mtdata2(sample(10 + i, 1_000_000 + 2500 * i, pitch=0.1 * i)))
        wait(lambda i=i: imu.snapshot().samples == i + 1)
        clock.advance(0.0025)
    # then the latest one is decoded in SI, with both clocks
    latest = imu.latest()
    assert latest is not None and latest.sequence == 2
    assert latest.sample.packet_counter == 12 and latest.sample.sample_time_us == 1_005_000
    assert latest.sample.euler is not None
    assert latest.sample.euler.pitch_rad == pytest.approx(0.2, abs=1e-6)
    assert latest.rx_time_s == pytest.approx(clock.t_s - 0.0025)
    assert latest.device_time_s == pytest.approx(0.005)  # since the first sample
    snap = imu.snapshot()
    assert snap.found and snap.pitch_rad == pytest.approx(0.2, abs=1e-6)
    assert snap.checksum_errors == snap.counter_gaps == snap.garbage_bytes == 0


def test_rate_and_health(imu: ImuReader, pty: Any, clock: Any, wait: Wait) -> None:
    for i in range(11):
        pty.write(encode_mtdata2(sample(i, 2500 * i)))
        wait(lambda i=i: imu.snapshot().samples == i + 1)
        clock.advance(0.0025)
    clock.advance(-0.0025)
    snap = imu.snapshot()
    assert snap.rate_hz == pytest.approx(400.0) and snap.healthy
    clock.advance(0.051)
    assert not imu.snapshot().healthy


def test_garbage_and_bad_checksums_are_survived(imu: ImuReader, pty: Any, wait: Wait) -> None:
    good = encode_mtdata2(sample(1, 100))
    corrupt = bytearray(encode_mtdata2(sample(2, 200)))
    corrupt[-1] ^= 0x55
    # garbage, a corrupted frame, a valid frame split across writes, more garbage
    pty.write(b"\x00\x13garbage\xfa\x01")
    pty.write(bytes(corrupt))
    pty.write(good[:7])
    pty.write(good[7:] + b"\xfa")
    wait(lambda: imu.snapshot().samples == 1)
    snap = imu.snapshot()
    assert snap.checksum_errors == 1 and snap.garbage_bytes > 9
    assert snap.latest is not None and snap.latest.sample.packet_counter == 1


def test_packet_counter_gaps_and_wraps(imu: ImuReader, pty: Any, wait: Wait) -> None:
    counters = [65534, 65535, 0, 1, 4, 5]  # wrap is not a gap; 1 -> 4 loses two samples
    for i, c in enumerate(counters):
        pty.write(encode_mtdata2(sample(c, 2500 * i)))
    wait(lambda: imu.snapshot().samples == len(counters))
    snap = imu.snapshot()
    assert (snap.counter_gaps, snap.lost_samples) == (1, 2)


def test_sample_time_fine_wrap_is_unwrapped(imu: ImuReader, pty: Any, wait: Wait) -> None:
    top_us = (1 << 32) * 100
    for i, t_us in enumerate((top_us - 5000, top_us - 2500, 0, 2500)):
        pty.write(encode_mtdata2(sample(i, t_us)))
    wait(lambda: imu.snapshot().samples == 4)
    latest = imu.latest()
    assert latest is not None and latest.device_time_s == pytest.approx(0.0075)


def test_wait_for_sample(imu: ImuReader, pty: Any) -> None:
    assert imu.wait_for_sample(0.05) is None
    pty.write(encode_mtdata2(sample(7, 0)))
    got = imu.wait_for_sample(2.0, after=-1)
    assert got is not None and got.sample.packet_counter == 7


def test_pitch_from_quaternion() -> None:
    half = 0.3 / 2
    q = Quaternion(math.cos(half), 0.0, math.sin(half), 0.0)  # 0.3 rad about y
    assert pitch_rad(ImuSample(quaternion=q)) == pytest.approx(0.3)
    assert pitch_rad(ImuSample()) is None


def test_missing_port_is_a_device_error_naming_it() -> None:
    with pytest.raises(DeviceError) as info:
        ImuReader.open("/dev/ttyUSB_spherepilot_missing", 921600)
    text = str(info.value)
    assert text.startswith("IMU serial port /dev/ttyUSB_spherepilot_missing cannot be opened: "
                           "No such file or directory")
    assert "\n" not in text


def test_closed_pty_is_survived(make_pty: Callable[[], Any], wait: Wait) -> None:
    import os

    p = make_pty()
    with ImuReader.open(p.name) as reader:
        os.close(p.master)  # the device goes away
        p.master = -1
        wait(lambda: reader.snapshot().read_errors >= 1)
        assert reader.snapshot().last_error is not None
