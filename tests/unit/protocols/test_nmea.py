"""NMEA 0183 GGA/VTG/GST: generation vs the library parser, streaming, malformed input."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pynmeagps.nmeahelpers import calc_checksum

from onboard.protocols import nmea
from onboard.protocols.errors import EncodeError

TALKERS = st.sampled_from(("GP", "GN"))
TIMES = st.floats(0.0, 86399.994, allow_nan=False)
SIGMAS = st.none() | st.floats(0.0, 1000.0)
COURSES = st.none() | st.floats(0.0, 2 * math.pi, exclude_max=True)


@st.composite
def ggas(draw: st.DrawFn) -> nmea.Gga:
    quality = draw(st.sampled_from(list(nmea.FixQuality)))
    has_fix = quality != nmea.FixQuality.INVALID or draw(st.booleans())
    return nmea.Gga(
        utc_time_s=draw(st.none() | TIMES),
        lat_deg=draw(st.floats(-90, 90)) if has_fix else None,
        lon_deg=draw(st.floats(-180, 180)) if has_fix else None,
        fix_quality=quality,
        satellites=draw(st.none() | st.integers(0, 99)),
        hdop=draw(st.none() | st.floats(0.0, 99.9)),
        altitude_msl_m=draw(st.none() | st.floats(-400.0, 9000.0)),
        geoid_separation_m=draw(st.none() | st.floats(-120.0, 120.0)),
        dgps_age_s=draw(st.none() | st.floats(0.0, 999.0)),
        dgps_station=draw(st.none() | st.integers(0, 1023)),
        talker=draw(TALKERS),
    )


VTGS = st.builds(nmea.Vtg, course_true_rad=COURSES, speed_m_s=st.none() | st.floats(0.0, 100.0),
                 course_magnetic_rad=COURSES, mode=st.sampled_from(("A", "D", "E", "N", None)),
                 talker=TALKERS)
GSTS = st.builds(nmea.Gst, utc_time_s=st.none() | TIMES, range_rms_m=SIGMAS, semi_major_m=SIGMAS,
                 semi_minor_m=SIGMAS, orientation_rad=COURSES, lat_sigma_m=SIGMAS,
                 lon_sigma_m=SIGMAS, alt_sigma_m=SIGMAS, talker=TALKERS)


def _close(a: float | None, b: float | None, tol: float, period: float | None = None) -> bool:
    if a is None or b is None:
        return a is b
    d = abs(a - b)
    if period is not None:
        d = min(d, period - d)
    return d <= tol


def _sentence(body: str) -> bytes:
    return f"${body}*{calc_checksum(body)}\r\n".encode()


@settings(max_examples=150)
@given(msg=ggas())
def test_gga_round_trips_through_the_library_parser(msg: nmea.Gga) -> None:
    line = nmea.encode(msg)
    assert line.endswith(b"\r\n")
    assert line[-5:-2] == f"*{calc_checksum(line[1:-5].decode())}".encode()  # pynmeagps agrees
    got = nmea.parse_sentence(line)
    assert isinstance(got, nmea.Gga)
    assert (got.talker, got.fix_quality, got.satellites, got.dgps_station) == (
        msg.talker, msg.fix_quality, msg.satellites, msg.dgps_station)
    assert _close(got.utc_time_s, msg.utc_time_s, 0.0051, 86400.0)
    assert _close(got.lat_deg, msg.lat_deg, 2e-9) and _close(got.lon_deg, msg.lon_deg, 2e-9)
    assert _close(got.hdop, msg.hdop, 0.051) and _close(got.dgps_age_s, msg.dgps_age_s, 0.051)
    assert _close(got.altitude_msl_m, msg.altitude_msl_m, 5.1e-4)
    assert _close(got.geoid_separation_m, msg.geoid_separation_m, 5.1e-4)
    assert nmea.encode(got) == line  # generation is a fixed point: no drift on re-encoding


@settings(max_examples=100)
@given(msg=VTGS)
def test_vtg_round_trips(msg: nmea.Vtg) -> None:
    line = nmea.encode(msg)
    got = nmea.parse_sentence(line)
    assert isinstance(got, nmea.Vtg)
    assert got.mode == msg.mode and got.talker == msg.talker
    assert _close(got.course_true_rad, msg.course_true_rad, 1e-4, 2 * math.pi)
    assert _close(got.course_magnetic_rad, msg.course_magnetic_rad, 1e-4, 2 * math.pi)
    assert _close(got.speed_m_s, msg.speed_m_s, 2e-4)


@settings(max_examples=100)
@given(msg=GSTS)
def test_gst_round_trips(msg: nmea.Gst) -> None:
    got = nmea.parse_sentence(nmea.encode(msg))
    assert isinstance(got, nmea.Gst)
    assert _close(got.utc_time_s, msg.utc_time_s, 0.0051, 86400.0)
    for name in ("range_rms_m", "semi_major_m", "semi_minor_m", "lat_sigma_m", "lon_sigma_m",
                 "alt_sigma_m"):
        assert _close(getattr(got, name), getattr(msg, name), 5.1e-4), name
    assert _close(got.orientation_rad, msg.orientation_rad, 1e-3, 2 * math.pi)


def test_published_example_sentences_parse() -> None:
    gga = nmea.parse_sentence(
        b"$GPGGA,092750.000,5321.6802,N,00630.3372,W,1,8,1.03,61.7,M,55.2,M,,*76\r\n")
    assert isinstance(gga, nmea.Gga)
    assert gga.utc_time_s == 9 * 3600 + 27 * 60 + 50
    assert gga.lat_deg == pytest.approx(53 + 21.6802 / 60) and gga.lon_deg == pytest.approx(
        -(6 + 30.3372 / 60))
    assert gga.fix_quality is nmea.FixQuality.GPS and gga.dgps_age_s is None
    vtg = nmea.parse_sentence(b"$GPVTG,054.7,T,034.4,M,005.5,N,010.2,K*48")
    assert isinstance(vtg, nmea.Vtg) and vtg.mode is None  # pre-2.3: no mode field
    assert vtg.speed_m_s == pytest.approx(10.2 / 3.6)


def test_rtk_fix_and_no_fix_sentences() -> None:
    rtk = nmea.Gga(62894.0, 37.39109, -122.03782, nmea.FixQuality.RTK_FIXED, 14, 0.7, 15.2)
    assert nmea.encode(rtk).startswith(b"$GPGGA,172814.00,3723.4654000,N,12202.2692000,W,4,14,0.7")
    none = nmea.parse_sentence(b"$GPGGA,,,,,,0,,,,,,,,*66")
    assert none == nmea.Gga(None, None, None, nmea.FixQuality.INVALID)


@pytest.mark.parametrize(
    ("body", "reason"),
    [
        ("GPGGA,172814.00,3723.4655780,N,12202.2694720,W", nmea.ParseReason.MALFORMED),  # truncated
        ("GPGGA,1728x4.00,3723.46,N,12202.26,W,1,08,0.9,1.0,M,0.0,M,,", nmea.ParseReason.MALFORMED),
        ("GPGGA,172814.00,3723.46,N,12202.26,W,1,08,nan,1.0,M,0.0,M,,", nmea.ParseReason.MALFORMED),
        ("GPGGA,172814.00,3723.46,N,12202.26,W,1,08,0.9,inf,M,0.0,M,,", nmea.ParseReason.MALFORMED),
        ("GPGGA,172814.00,3763.46,N,12202.26,W,1,08,0.9,1.0,M,0.0,M,,", nmea.ParseReason.MALFORMED),
        ("GPGGA,172814.00,9123.46,N,12202.26,W,1,08,0.9,1.0,M,0.0,M,,", nmea.ParseReason.MALFORMED),
        ("GPGGA,172814.00,3723.46,X,12202.26,W,1,08,0.9,1.0,M,0.0,M,,", nmea.ParseReason.MALFORMED),
        ("GPGGA,172814.00,,,,,4,08,0.9,1.0,M,0.0,M,,", nmea.ParseReason.MALFORMED),  # fix, no pos
        ("GPGGA,172814.00,3723.46,N,12202.26,W,q,08,0.9,1.0,M,0.0,M,,", nmea.ParseReason.MALFORMED),
        ("GPGGA,235960.00,3723.46,N,12202.26,W,1,08,0.9,1.0,M,0.0,M,,", nmea.ParseReason.MALFORMED),
        ("GPVTG,54.7,T,,M,-5.5,N,-10.2,K,A", nmea.ParseReason.MALFORMED),  # negative speed
        ("GPVTG,400.0,T,,M,5.5,N,10.2,K,A", nmea.ParseReason.MALFORMED),
        ("GNGST,172814.00,0.006,nan,0.020,273.6,0.023,0.020,0.031", nmea.ParseReason.MALFORMED),
        ("GNGST,172814.00,0.006", nmea.ParseReason.MALFORMED),
        ("G1GGA,172814.00", nmea.ParseReason.MALFORMED),
        ("GPGSA,A,3,04,05,,09,12,,,24,,,,,2.5,1.3,2.1", nmea.ParseReason.UNSUPPORTED),
        ("PTNL,GGK,172814.00,071296,3723.46,N,12202.26,W,3,06,1.7,EHT-6.777,M",
         nmea.ParseReason.UNSUPPORTED),
    ],
)
def test_invalid_sentences_are_classified(body: str, reason: nmea.ParseReason) -> None:
    result = nmea.parse_sentence(_sentence(body))
    assert isinstance(result, nmea.ParseFailure) and result.reason is reason, result


def test_checksum_problems_are_checksum_failures() -> None:
    good = nmea.encode(nmea.Vtg(0.5, 1.0))
    wrong = good[:-4] + (b"00" if good[-4:-2] != b"00" else b"01") + b"\r\n"
    for line in (wrong, good[:-5] + b"\r\n", good[:-3] + b"\r\n"):
        result = nmea.parse_sentence(line)
        assert isinstance(result, nmea.ParseFailure)
        assert result.reason is nmea.ParseReason.CHECKSUM
    upper = next(s for v in range(100) if set((s := _sentence(f"GPVTG,{v}.0,T,,M,0.5,N,0.9,K,A"))
                 [-4:-2]) & set(b"ABCDEF"))  # a checksum with a hex letter
    lower = upper[:-4] + upper[-4:-2].lower() + b"\r\n"
    assert nmea.parse_sentence(lower) == nmea.parse_sentence(upper)
    non_ascii = b"$GPVTG,\xff*" + b"%02X" % nmea.checksum(b"GPVTG,\xff")
    assert nmea.parse_sentence(non_ascii).reason is nmea.ParseReason.MALFORMED  # type: ignore[union-attr]


def test_reader_splits_lines_skips_garbage_and_counts_everything() -> None:
    gga = nmea.Gga(3600.5, 48.0, 11.0, nmea.FixQuality.RTK_FLOAT, 10, 0.9, 500.0)
    vtg, gst = nmea.Vtg(0.1, 2.0), nmea.Gst(3600.5, 0.01, 0.02, 0.01, 0.5, 0.02, 0.01, 0.03)
    bad = bytearray(nmea.encode(gga))
    bad[10] ^= 0x01
    stream = (
        b"\x00\xffnoise" + nmea.encode(gga) + b"junk" + nmea.encode(vtg) + bytes(bad)
        + _sentence("GPZDA,172809.00,12,07,1996,00,00") + b"$GPGGA,1*00\n"
        + _sentence("GPGGA,172814.00,3723.46,N,12202.26,W,1,08,nan,1.0,M,0.0,M,,")
        + b"\r\n" + nmea.encode(gst)
    )
    reader = nmea.NmeaReader()
    out = [m for i in range(0, len(stream), 7) for m in reader.feed(stream[i:i + 7])]
    assert [type(m) for m in out] == [nmea.Gga, nmea.Vtg, nmea.Gst]
    assert out[0].fix_quality is nmea.FixQuality.RTK_FLOAT  # type: ignore[union-attr]
    s = reader.stats
    assert (s.sentences, s.checksum_errors, s.unsupported, s.malformed) == (3, 2, 1, 1)
    assert s.garbage_bytes == len(b"\x00\xffnoise") + len(b"junk")


def test_overlong_lines_are_dropped_and_the_reader_recovers() -> None:
    reader = nmea.NmeaReader(max_line=120)
    good = nmea.encode(nmea.Vtg(0.2, 1.5))
    assert reader.feed(b"$GPGGA," + b"9" * 500) == []
    assert reader.feed(b"9" * 500) == []
    assert len(reader._buf) <= 120
    assert reader.feed(b"99*00\r\n" + good) == [nmea.parse_sentence(good)]
    assert reader.feed(b"x" * 130 + b"\n" + good) == [nmea.parse_sentence(good)]
    assert reader.stats.overlong_lines == 2 and reader.stats.sentences == 2


@settings(max_examples=200)
@given(chunks=st.lists(st.binary(max_size=300) | st.sampled_from(
    [b"$GPGGA,", b"*", b"\r\n", b"$GPVTG,,T,,M,,N,,K,N*2C", b"nan,"]), max_size=12))
def test_reader_never_raises_on_any_bytes(chunks: list[bytes]) -> None:
    reader = nmea.NmeaReader(max_line=200)
    for chunk in chunks:
        for msg in reader.feed(chunk):
            assert isinstance(msg, (nmea.Gga, nmea.Vtg, nmea.Gst))
        assert len(reader._buf) <= 200


@pytest.mark.parametrize(
    "msg",
    [
        nmea.Gga(None, math.nan, 0.0, 1),
        nmea.Gga(None, 91.0, 0.0, 1),
        nmea.Gga(None, 10.0, None, 1),
        nmea.Gga(86400.0, None, None, 0),
        nmea.Gga(None, None, None, 10),
        nmea.Gga(None, None, None, 0, satellites=100),
        nmea.Gga(None, None, None, 0, talker="gp"),
        nmea.Vtg(0.0, -1.0),
        nmea.Vtg(math.inf, 1.0),
        nmea.Vtg(0.0, 1.0, mode="AA"),
        nmea.Gst(0.0, -0.1, 0, 0, 0, 0, 0, 0),
    ],
)
def test_unrepresentable_messages_raise_encode_error(msg: nmea.NmeaMessage) -> None:
    with pytest.raises(EncodeError):
        nmea.encode(msg)


def test_time_and_position_rounding_never_overflow_a_field() -> None:
    line = nmea.encode(nmea.Gga(86399.999, 59.99999999999, -0.0, 1))
    assert line.startswith(b"$GPGGA,000000.00,6000.0000000,N,00000.0000000,E,1,")
