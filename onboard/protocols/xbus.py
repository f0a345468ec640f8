"""Xsens Xbus framing and MTData2 IMU samples, as pure byte codecs.

Reference: Xsens "MT Low Level Communication Protocol Documentation" (MT0101P). A frame is
``PRE 0xFA | BID | MID | LEN | [EXT_LEN hi lo] | DATA | CS``: LEN 0..254 is the data length,
LEN 0xFF announces a 2-byte big-endian extended length (255..2048 here), and the low byte of the
sum of every byte after the preamble, checksum included, is 0. Serial devices use BID 0xFF.

MTData2 (MID 0x36) data is a run of items ``XDI (u16) | size (u8) | value``, all big-endian.
The XDI's low two bits give the precision (0 float32, 1 fp12.20, 2 fp16.32, 3 float64) and bits
2..3 the orientation frame (0 ENU, 4 NED, 8 NWU). Decoded here: float32 and float64, orientation
in ENU only; every other item (other frames, fixed point, unknown ids) is counted and skipped.

Device units become SI in this one module (:func:`decode_mtdata2`, :func:`encode_mtdata2`):
EulerAngles degrees <-> rad, SampleTimeFine 10 kHz ticks <-> microseconds. Euler angles are
Xsens' roll (x), pitch (y), yaw (z), ZYX order; the quaternion is (w, x, y, z), sensor to ENU.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import IntEnum
from math import degrees, isfinite, radians
from typing import Any

from onboard.protocols.errors import EncodeError

PREAMBLE = 0xFA
BID_MASTER = 0xFF
EXT_LEN_CODE = 0xFF
MAX_SHORT_PAYLOAD = 254
MAX_PAYLOAD = 2048
SAMPLE_TIME_FINE_TICK_US = 100  # SampleTimeFine counts at 10 kHz
_TICKS_WRAP = 1 << 32
_COUNTER_WRAP = 1 << 16


class Mid(IntEnum):
    """Message ids used around measurement mode (MT0101P section 5)."""

    REQ_DID = 0x00
    DEVICE_ID = 0x01
    GOTO_MEASUREMENT = 0x10
    GOTO_CONFIG = 0x30
    MTDATA2 = 0x36
    WAKEUP = 0x3E
    ERROR = 0x42


class Xdi(IntEnum):
    """MTData2 data identifiers written by :func:`encode_mtdata2` (float32, ENU)."""

    PACKET_COUNTER = 0x1020
    SAMPLE_TIME_FINE = 0x1060
    QUATERNION = 0x2010
    EULER_ANGLES = 0x2030
    ACCELERATION = 0x4020
    RATE_OF_TURN = 0x8020
    STATUS_WORD = 0xE020


@dataclass(frozen=True, slots=True)
class Quaternion:
    """Orientation of the sensor frame in ENU, scalar first."""

    w: float
    x: float
    y: float
    z: float


@dataclass(frozen=True, slots=True)
class EulerAngles:
    """Xsens roll/pitch/yaw of the sensor frame in ENU (ZYX order) [rad]."""

    roll_rad: float
    pitch_rad: float
    yaw_rad: float


@dataclass(frozen=True, slots=True)
class Vector3:
    """A vector in the sensor frame (units in the owning field's name)."""

    x: float
    y: float
    z: float


@dataclass(frozen=True, slots=True)
class ImuSample:
    """One MTData2 packet in SI units; a field is None when the packet lacked that item (or it
    was invalid, e.g. NaN). Counters wrap as on the device (u16 / u32 ticks)."""

    packet_counter: int | None = None
    sample_time_us: int | None = None
    quaternion: Quaternion | None = None
    euler: EulerAngles | None = None
    acceleration_m_s2: Vector3 | None = None
    rate_of_turn_rad_s: Vector3 | None = None
    status_word: int | None = None


@dataclass(frozen=True, slots=True)
class XbusMessage:
    """A valid frame other than MTData2 (e.g. Error, WakeUp), undecoded."""

    bus_id: int
    mid: int
    payload: bytes


@dataclass(slots=True)
class XbusStats:
    """Running counters of a deframer (or of :func:`decode_mtdata2` calls)."""

    frames: int = 0  # frames with a valid checksum
    samples: int = 0  # MTData2 frames decoded into an ImuSample
    garbage_bytes: int = 0  # bytes skipped while hunting for a frame start
    checksum_errors: int = 0
    length_errors: int = 0  # extended length outside 255..max_payload
    unknown_items: int = 0  # MTData2 items not decoded here (skipped by their size)
    malformed_items: int = 0  # known item with the wrong size
    malformed_packets: int = 0  # MTData2 whose items overrun the payload (dropped)
    invalid_values: int = 0  # known item holding NaN/inf (field left None)


_ITEM_HDR = struct.Struct(">HB")
_U16 = struct.Struct(">H")
_U32 = struct.Struct(">I")
_F3 = struct.Struct(">3f")
_F4 = struct.Struct(">4f")
_D3 = struct.Struct(">3d")
_D4 = struct.Struct(">4d")


def _first(v: tuple[int, ...]) -> int:
    return v[0]


def _ticks_us(v: tuple[int, ...]) -> int:
    return v[0] * SAMPLE_TIME_FINE_TICK_US


# isfinite(sum(v)): False when some value is NaN or infinite. Exact for float32 items (their
# double sum cannot overflow); float64 items so large that their sum overflows are refused too.
def _quaternion(v: tuple[float, ...]) -> Quaternion | None:
    return Quaternion(*v) if isfinite(sum(v)) else None


def _euler(v: tuple[float, ...]) -> EulerAngles | None:
    return EulerAngles(radians(v[0]), radians(v[1]), radians(v[2])) if isfinite(sum(v)) else None


def _vector(v: tuple[float, ...]) -> Vector3 | None:
    return Vector3(*v) if isfinite(sum(v)) else None


# XDI -> (ImuSample field, value layout, converter; None from it = non-finite value).
# float64 variants are XDI | 0x3.
_ITEMS: dict[int, tuple[str, struct.Struct, Callable[[tuple[Any, ...]], object]]] = {
    0x1020: ("packet_counter", _U16, _first),
    0x1060: ("sample_time_us", _U32, _ticks_us),
    0x2010: ("quaternion", _F4, _quaternion),
    0x2013: ("quaternion", _D4, _quaternion),
    0x2030: ("euler", _F3, _euler),
    0x2033: ("euler", _D3, _euler),
    0x4020: ("acceleration_m_s2", _F3, _vector),
    0x4023: ("acceleration_m_s2", _D3, _vector),
    0x8020: ("rate_of_turn_rad_s", _F3, _vector),
    0x8023: ("rate_of_turn_rad_s", _D3, _vector),
    0xE020: ("status_word", _U32, _first),
}


def checksum(body: bytes | bytearray) -> int:
    """The CS byte that makes ``sum(body) + CS == 0 mod 256`` (``body`` = BID..DATA)."""
    return -sum(body) & 0xFF


def encode_frame(mid: int, payload: bytes = b"", bus_id: int = BID_MASTER) -> bytes:
    """A complete Xbus frame; extended length is used above 254 data bytes."""
    n = len(payload)
    if n > MAX_PAYLOAD or not (0 <= mid <= 0xFF and 0 <= bus_id <= 0xFF):
        raise EncodeError(f"Xbus frame mid={mid} bid={bus_id} with {n} data bytes not encodable")
    if n <= MAX_SHORT_PAYLOAD:
        body = bytes((bus_id, mid, n)) + payload
    else:
        body = bytes((bus_id, mid, EXT_LEN_CODE, n >> 8, n & 0xFF)) + payload
    return b"\xfa" + body + bytes((checksum(body),))


def encode_mtdata2(sample: ImuSample, bus_id: int = BID_MASTER) -> bytes:
    """The MTData2 frame (float32 items, ENU) carrying every non-None field of ``sample``.

    Counters wrap like the device's; NaN/inf are written as such (fault injection). Raises
    :class:`EncodeError` for negative counters, a status word beyond u32 or a float beyond
    float32 range.
    """
    parts: list[bytes] = []
    item = _ITEM_HDR.pack
    try:
        if sample.packet_counter is not None:
            parts += (item(Xdi.PACKET_COUNTER, 2), _U16.pack(_wrap(sample.packet_counter,
                                                                    _COUNTER_WRAP)))
        if sample.sample_time_us is not None:
            ticks = _wrap(round(sample.sample_time_us / SAMPLE_TIME_FINE_TICK_US), _TICKS_WRAP)
            parts += (item(Xdi.SAMPLE_TIME_FINE, 4), _U32.pack(ticks))
        if (q := sample.quaternion) is not None:
            parts += (item(Xdi.QUATERNION, 16), _F4.pack(q.w, q.x, q.y, q.z))
        if (e := sample.euler) is not None:
            parts += (item(Xdi.EULER_ANGLES, 12),
                      _F3.pack(degrees(e.roll_rad), degrees(e.pitch_rad), degrees(e.yaw_rad)))
        if (a := sample.acceleration_m_s2) is not None:
            parts += (item(Xdi.ACCELERATION, 12), _F3.pack(a.x, a.y, a.z))
        if (g := sample.rate_of_turn_rad_s) is not None:
            parts += (item(Xdi.RATE_OF_TURN, 12), _F3.pack(g.x, g.y, g.z))
        if sample.status_word is not None:
            parts += (item(Xdi.STATUS_WORD, 4), _U32.pack(sample.status_word))
    except (struct.error, OverflowError, TypeError) as exc:
        raise EncodeError(f"ImuSample cannot be encoded: {exc}") from exc
    return encode_frame(Mid.MTDATA2, b"".join(parts), bus_id)


def _wrap(value: int, modulus: int) -> int:
    if value < 0:
        raise EncodeError(f"negative counter {value}")
    return value % modulus


def decode_mtdata2(payload: bytes, stats: XbusStats | None = None) -> ImuSample | None:
    """The :class:`ImuSample` in an MTData2 data field, or None when the items overrun it.

    Never raises; unknown, wrong-size and non-finite items are counted in ``stats`` and skipped.
    """
    if stats is None:
        stats = XbusStats()
    fields: dict[str, object] = {}
    pos, n = 0, len(payload)
    unpack_hdr, items = _ITEM_HDR.unpack_from, _ITEMS
    while pos < n:
        if n - pos < 3:
            stats.malformed_packets += 1
            return None
        xdi, size = unpack_hdr(payload, pos)
        start, pos = pos + 3, pos + 3 + size
        if pos > n:
            stats.malformed_packets += 1
            return None
        spec = items.get(xdi)
        if spec is None:
            stats.unknown_items += 1
            continue
        name, layout, convert = spec
        if size != layout.size:
            stats.malformed_items += 1
            continue
        value = convert(layout.unpack_from(payload, start))
        if value is None:
            stats.invalid_values += 1
        else:
            fields[name] = value
    return ImuSample(**fields)  # type: ignore[arg-type]


@dataclass(slots=True)
class XbusDeframer:
    """Streaming Xbus deframer: ``feed(bytes)`` returns the complete frames seen so far, as
    :class:`ImuSample` (MTData2) or :class:`XbusMessage` (anything else).

    Resynchronises after garbage or a bad checksum by resuming the search one byte after the
    rejected preamble; never raises; keeps at most one partial frame (<= ``max_payload`` + 7
    bytes) between calls. Frames whose BID is not ``bus_id`` are treated as garbage.
    """

    max_payload: int = MAX_PAYLOAD
    bus_id: int = BID_MASTER
    stats: XbusStats = field(default_factory=XbusStats)
    _buf: bytearray = field(default_factory=bytearray, init=False, repr=False)

    def __post_init__(self) -> None:
        if not MAX_SHORT_PAYLOAD <= self.max_payload <= 0xFFFF:
            raise ValueError(f"max_payload must be in {MAX_SHORT_PAYLOAD}..65535")

    def feed(self, data: bytes | bytearray | memoryview) -> list[ImuSample | XbusMessage]:
        """Consume ``data``; return every frame it completed, in order."""
        buf, st = self._buf, self.stats
        buf += data
        out: list[ImuSample | XbusMessage] = []
        pos, n = 0, len(buf)
        while True:
            start = buf.find(PREAMBLE, pos)
            if start < 0:
                st.garbage_bytes += n - pos
                pos = n
                break
            st.garbage_bytes += start - pos
            pos = start
            if n - pos < 4:
                break
            if buf[pos + 1] != self.bus_id:
                st.garbage_bytes += 1
                pos += 1
                continue
            length, hdr = buf[pos + 3], 4
            if length == EXT_LEN_CODE:
                if n - pos < 6:
                    break
                length, hdr = buf[pos + 4] << 8 | buf[pos + 5], 6
                if not MAX_SHORT_PAYLOAD < length <= self.max_payload:
                    st.length_errors += 1
                    st.garbage_bytes += 1
                    pos += 1
                    continue
            end = pos + hdr + length + 1
            if end > n:
                break
            if sum(buf[pos + 1:end]) & 0xFF:
                st.checksum_errors += 1
                st.garbage_bytes += 1
                pos += 1
                continue
            st.frames += 1
            mid, payload = buf[pos + 2], bytes(buf[pos + hdr:end - 1])
            pos = end
            if mid == Mid.MTDATA2:
                sample = decode_mtdata2(payload, st)
                if sample is not None:
                    st.samples += 1
                    out.append(sample)
            else:
                out.append(XbusMessage(self.bus_id, mid, payload))
        del buf[:pos]
        return out

    def reset(self) -> None:
        """Drop any partial frame (e.g. after reopening the port); counters are kept."""
        self._buf.clear()
