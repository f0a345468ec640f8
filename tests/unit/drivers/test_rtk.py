"""RTK reader over a pseudo-terminal the test writes NMEA into."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from onboard.drivers.rtk import RtkReader
from onboard.protocols.nmea import FixQuality, Gga, Gst, Vtg, encode
from onboard.support.errors import DeviceError

Wait = Callable[..., None]


def gga(t_s: float, quality: int = 4) -> bytes:
    return encode(Gga(utc_time_s=t_s, lat_deg=48.1173, lon_deg=-11.5167, fix_quality=quality,
                      satellites=12, hdop=0.8, altitude_msl_m=545.4, geoid_separation_m=46.9))


def epoch(t_s: float) -> bytes:
    return gga(t_s) + encode(Vtg(course_true_rad=math.radians(54.7), speed_m_s=1.5)) + encode(
        Gst(utc_time_s=t_s, range_rms_m=0.5, semi_major_m=0.02, semi_minor_m=0.01,
            orientation_rad=0.1, lat_sigma_m=0.012, lon_sigma_m=0.015, alt_sigma_m=0.03))


@pytest.fixture
def pty(make_pty: Callable[[], Any]) -> Any:
    return make_pty()


@pytest.fixture
def rtk(pty: Any, clock: Any) -> Iterator[RtkReader]:
    reader = RtkReader.open(pty.name, 115200, time_fn=clock, timeout_s=0.5)
    yield reader
    reader.close()


def test_fix_with_receive_and_utc_times(rtk: RtkReader, pty: Any, clock: Any,
                                        wait: Wait) -> None:
    pty.write(epoch(3600.5))
    wait(lambda: rtk.snapshot().sentences == 3)
    fix = rtk.latest()
    assert fix.fix_quality is FixQuality.RTK_FIXED and fix.sequence == 0
    assert fix.lat_deg == pytest.approx(48.1173) and fix.lon_deg == pytest.approx(-11.5167)
    assert fix.altitude_msl_m == pytest.approx(545.4)
    assert (fix.satellites, fix.hdop) == (12, 0.8)
    assert fix.utc_time_s == pytest.approx(3600.5)
    assert fix.gga_rx_time_s == clock.t_s and fix.gst_rx_time_s == clock.t_s
    assert fix.lat_sigma_m == pytest.approx(0.012) and fix.alt_sigma_m == pytest.approx(0.03)
    assert fix.lon_sigma_m == pytest.approx(0.015)
    assert fix.speed_m_s == pytest.approx(1.5)
    assert fix.course_true_rad == pytest.approx(math.radians(54.7))
    snap = rtk.snapshot()
    assert snap.found and snap.healthy and snap.checksum_errors == 0


def test_gga_rate_and_health(rtk: RtkReader, pty: Any, clock: Any, wait: Wait) -> None:
    for i in range(6):
        pty.write(epoch(10.0 + 0.05 * i))
        wait(lambda i=i: rtk.latest().sequence == i)
        clock.advance(0.05)
    clock.advance(-0.05)
    assert rtk.snapshot().rate_hz == pytest.approx(20.0)
    clock.advance(0.51)
    assert not rtk.snapshot().healthy


def test_checksum_errors_garbage_and_malformed(rtk: RtkReader, pty: Any, wait: Wait) -> None:
    bad_sum = bytearray(gga(1.0))
    bad_sum[-4:-2] = b"00" if bad_sum[-4:-2] != b"00" else b"11"
    malformed = b"$GPGGA,1x2345.00,4807.0,N*"
    malformed += b"%02X\r\n" % _xor(malformed[1:-1])
    pty.write(b"\x00\xffnoise\r\n" + bytes(bad_sum) + malformed + b"$GPGSA,A,3*%02X\r\n"
              % _xor(b"GPGSA,A,3") + gga(2.0, quality=5))
    wait(lambda: rtk.snapshot().sentences == 1)
    snap = rtk.snapshot()
    assert snap.checksum_errors == 1 and snap.malformed == 1 and snap.unsupported == 1
    assert snap.garbage_bytes > 0
    assert snap.fix.fix_quality is FixQuality.RTK_FLOAT


def _xor(body: bytes) -> int:
    out = 0
    for b in body:
        out ^= b
    return out


def test_missing_port_is_a_device_error_naming_it() -> None:
    with pytest.raises(DeviceError, match="^RTK serial port /dev/nope_rtk cannot be opened: "
                                          "No such file or directory"):
        RtkReader.open("/dev/nope_rtk", 115200)
