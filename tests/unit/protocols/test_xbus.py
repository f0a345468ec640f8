"""Xsens Xbus framing and MTData2: round trips, resynchronisation, malformed input."""

from __future__ import annotations

import math
import struct

from hypothesis import given, settings
from hypothesis import strategies as st

from onboard.protocols import xbus
from onboard.protocols.errors import EncodeError

F32 = st.floats(width=32, allow_nan=False, allow_infinity=False)
# Euler angles travel as float32 degrees: draw those, so the round trip is exact.
RAD = st.floats(-720, 720, width=32).map(math.radians)


def _opt(strategy: st.SearchStrategy) -> st.SearchStrategy:
    return st.none() | strategy


SAMPLES = st.builds(
    xbus.ImuSample,
    packet_counter=_opt(st.integers(0, 0xFFFF)),
    sample_time_us=_opt(st.integers(0, 0xFFFF_FFFF).map(lambda t: t * 100)),
    quaternion=_opt(st.builds(xbus.Quaternion, F32, F32, F32, F32)),
    euler=_opt(st.builds(xbus.EulerAngles, RAD, RAD, RAD)),
    acceleration_m_s2=_opt(st.builds(xbus.Vector3, F32, F32, F32)),
    rate_of_turn_rad_s=_opt(st.builds(xbus.Vector3, F32, F32, F32)),
    status_word=_opt(st.integers(0, 0xFFFF_FFFF)),
)
# garbage that holds no preamble, so it can never start a (false) frame
GARBAGE = st.binary(max_size=40).map(lambda b: b.replace(b"\xfa", b"\x00"))


def _frame(mid: int, payload: bytes) -> bytes:
    return xbus.encode_frame(mid, payload)


def _item(xdi: int, value: bytes) -> bytes:
    return struct.pack(">HB", xdi, len(value)) + value


@settings(max_examples=200)
@given(sample=SAMPLES)
def test_mtdata2_round_trips_in_si_units(sample: xbus.ImuSample) -> None:
    frame = xbus.encode_mtdata2(sample)
    assert frame[0] == xbus.PREAMBLE and frame[1] == xbus.BID_MASTER and frame[2] == 0x36
    assert sum(frame[1:]) % 256 == 0
    deframer = xbus.XbusDeframer()
    assert deframer.feed(frame) == [sample]
    assert deframer.stats.samples == 1 and deframer.stats.garbage_bytes == 0


def test_device_units_are_converted_in_one_place() -> None:
    # given an MTData2 payload written the way the device writes it (degrees, 10 kHz ticks)
    payload = (
        _item(0x1020, struct.pack(">H", 7)) + _item(0x1060, struct.pack(">I", 12345))
        + _item(0x2030, struct.pack(">3f", 0.0, -90.0, 180.0))
        + _item(0x4020, struct.pack(">3f", 0.0, 0.0, 9.5))
        + _item(0x8020, struct.pack(">3f", 0.5, 0.0, 0.0)) + _item(0xE020, struct.pack(">I", 3))
    )
    sample = xbus.decode_mtdata2(payload)
    assert sample is not None
    assert sample.packet_counter == 7 and sample.sample_time_us == 1_234_500
    assert sample.euler == xbus.EulerAngles(0.0, -math.pi / 2, math.pi)
    assert sample.acceleration_m_s2 == xbus.Vector3(0.0, 0.0, 9.5)
    assert sample.rate_of_turn_rad_s == xbus.Vector3(0.5, 0.0, 0.0) and sample.status_word == 3
    assert sample.quaternion is None


def test_float64_items_are_decoded_too() -> None:
    payload = _item(0x2013, struct.pack(">4d", 1.0, 0.0, 0.0, 0.1)) + _item(
        0x4023, struct.pack(">3d", 0.1, 0.2, 9.81))
    sample = xbus.decode_mtdata2(payload)
    assert sample == xbus.ImuSample(quaternion=xbus.Quaternion(1.0, 0.0, 0.0, 0.1),
                                    acceleration_m_s2=xbus.Vector3(0.1, 0.2, 9.81))


def test_counters_wrap_like_the_device() -> None:
    wrapped = xbus.ImuSample(packet_counter=65537, sample_time_us=(1 << 32) * 100)
    frame = xbus.encode_mtdata2(wrapped)
    assert xbus.XbusDeframer().feed(frame) == [xbus.ImuSample(packet_counter=1, sample_time_us=0)]


@settings(max_examples=100)
@given(
    samples=st.lists(SAMPLES, min_size=1, max_size=6),
    garbage=st.lists(GARBAGE, min_size=7, max_size=7),
    cuts=st.lists(st.integers(0, 2000), max_size=8),
)
def test_stream_with_garbage_and_any_chunking_yields_every_sample(
    samples: list[xbus.ImuSample], garbage: list[bytes], cuts: list[int]
) -> None:
    # given frames separated by garbage and delivered in arbitrary pieces
    framed = (g + xbus.encode_mtdata2(s) for g, s in zip(garbage, samples, strict=False))
    stream = b"".join(framed) + garbage[-1]
    deframer = xbus.XbusDeframer()
    out: list[object] = []
    last = 0
    for cut in sorted({min(c, len(stream)) for c in cuts} | {len(stream)}):
        out += deframer.feed(stream[last:cut])
        last = cut
    # then every sample comes out once, in order, and the garbage is counted
    assert out == samples
    skipped = sum(len(g) for g in garbage[: len(samples)]) + len(garbage[-1])
    assert deframer.stats.garbage_bytes == skipped


def test_bad_checksum_is_counted_and_the_next_frame_still_decodes() -> None:
    good = xbus.encode_mtdata2(xbus.ImuSample(packet_counter=1))
    bad = bytearray(good)
    bad[-2] ^= 0x01
    deframer = xbus.XbusDeframer()
    assert deframer.feed(bytes(bad) + good) == [xbus.ImuSample(packet_counter=1)]
    assert deframer.stats.checksum_errors == 1
    assert deframer.stats.garbage_bytes == len(bad)


def test_truncated_frame_followed_by_a_good_one_resynchronises() -> None:
    good = xbus.encode_mtdata2(xbus.ImuSample(packet_counter=2, status_word=1))
    deframer = xbus.XbusDeframer()
    # the cut frame swallows the start of the next; the checksum fails and the search resumes
    assert deframer.feed(good[:9] + good + good) == [xbus.ImuSample(2, status_word=1)] * 2
    assert deframer.stats.checksum_errors == 1


def test_extended_length_frames_round_trip() -> None:
    payload = bytes(range(256)) * 3
    frame = _frame(0x42, payload)
    assert frame[3] == 0xFF and frame[4:6] == (768).to_bytes(2, "big")
    assert xbus.XbusDeframer().feed(frame) == [xbus.XbusMessage(0xFF, 0x42, payload)]
    assert xbus.XbusDeframer().feed(_frame(0x3E, b"")) == [xbus.XbusMessage(0xFF, 0x3E, b"")]


def test_impossible_extended_lengths_are_length_errors() -> None:
    deframer = xbus.XbusDeframer(max_payload=1000)
    short_ext = bytes([0xFA, 0xFF, 0x36, 0xFF, 0x00, 0x10])  # 16 must use the short form
    too_long = bytes([0xFA, 0xFF, 0x36, 0xFF, 0x04, 0x00])  # 1024 > max_payload
    good = xbus.encode_mtdata2(xbus.ImuSample(packet_counter=3))
    assert deframer.feed(short_ext + too_long + good) == [xbus.ImuSample(packet_counter=3)]
    assert deframer.stats.length_errors == 2


def test_a_false_extended_header_delays_but_never_loses_frames() -> None:
    # given garbage that looks like the header of a 2048-byte frame, then real frames
    fake = bytes([0xFA, 0xFF, 0x36, 0xFF, 0x08, 0x00])
    good = xbus.encode_mtdata2(xbus.ImuSample(packet_counter=5))
    deframer = xbus.XbusDeframer()
    # then nothing comes out until the announced length has arrived (the checksum then fails)
    assert deframer.feed(fake + good * 10) == []
    assert len(good) * 10 < xbus.MAX_PAYLOAD
    out = deframer.feed(good * 250)
    assert out == [xbus.ImuSample(packet_counter=5)] * 260
    assert deframer.stats.checksum_errors == 1


def test_unknown_wrong_size_and_non_finite_items_are_counted_and_skipped() -> None:
    payload = (
        _item(0x1020, struct.pack(">H", 9))
        + _item(0x0810, struct.pack(">f", 25.0))  # Temperature: not decoded here
        + _item(0x2014, struct.pack(">4f", 1, 0, 0, 0))  # quaternion in NED: refused
        + _item(0x2011, bytes(12))  # fixed-point quaternion: refused
        + _item(0x4020, struct.pack(">2f", 1, 2))  # acceleration with 2 values
        + _item(0x8020, struct.pack(">3f", math.nan, 0, 0))  # NaN rate of turn
        + _item(0x2030, struct.pack(">3f", 0, math.inf, 0))  # infinite pitch
    )
    deframer = xbus.XbusDeframer()
    assert deframer.feed(_frame(0x36, payload)) == [xbus.ImuSample(packet_counter=9)]
    stats = deframer.stats
    assert (stats.unknown_items, stats.malformed_items, stats.invalid_values) == (3, 1, 2)


def test_items_overrunning_the_payload_drop_the_packet() -> None:
    deframer = xbus.XbusDeframer()
    overrun = _item(0x1020, struct.pack(">H", 1))[:-1] + b"\x00" + b"\x10\x20\x05\x00"
    dangling = _item(0x1020, struct.pack(">H", 1)) + b"\x10\x20"
    assert deframer.feed(_frame(0x36, overrun) + _frame(0x36, dangling)) == []
    assert deframer.stats.malformed_packets == 2 and deframer.stats.frames == 2


def test_frames_for_another_bus_id_are_garbage() -> None:
    other = xbus.encode_frame(0x36, b"", bus_id=0x01)
    deframer = xbus.XbusDeframer()
    assert deframer.feed(other) == [] and deframer.stats.garbage_bytes == len(other)


@settings(max_examples=200)
@given(noise=st.lists(st.binary(max_size=600), max_size=6))
def test_random_bytes_never_raise_and_the_buffer_stays_bounded(noise: list[bytes]) -> None:
    deframer = xbus.XbusDeframer(max_payload=300)
    for chunk in noise:
        for msg in deframer.feed(chunk):
            assert isinstance(msg, (xbus.ImuSample, xbus.XbusMessage))
        assert len(deframer._buf) <= 300 + 7


def test_a_megabyte_of_junk_is_skipped_without_growing_the_buffer() -> None:
    deframer = xbus.XbusDeframer()
    junk = bytes([0xFA, 0xFF, 0x36, 0xFE]) * 1000 + bytes(1_000_000)
    assert deframer.feed(junk) == []
    assert len(deframer._buf) <= xbus.MAX_PAYLOAD + 7
    good = xbus.encode_mtdata2(xbus.ImuSample(packet_counter=4))
    assert deframer.feed(good) == [xbus.ImuSample(packet_counter=4)]


def test_unencodable_samples_raise_encode_error() -> None:
    for bad in (xbus.ImuSample(packet_counter=-1), xbus.ImuSample(status_word=1 << 32),
                xbus.ImuSample(acceleration_m_s2=xbus.Vector3(1e39, 0, 0))):
        try:
            xbus.encode_mtdata2(bad)
        except EncodeError:
            continue
        raise AssertionError(f"{bad} encoded")
    try:
        xbus.encode_frame(0x36, bytes(xbus.MAX_PAYLOAD + 1))
    except EncodeError:
        return
    raise AssertionError("oversize frame encoded")
