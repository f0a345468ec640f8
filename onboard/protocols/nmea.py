"""NMEA 0183 GGA, VTG and GST (as a Trimble BD982 outputs them): generation and parsing.

Reference: NMEA 0183 v4.10 sentence layouts (``$ttSSS,f1,...*HH<CR><LF>``, HH = XOR of every byte
between ``$`` and ``*``), Trimble BD9xx GGA/VTG/GST notes, pynmeagps documentation.

Parsing uses **pynmeagps** rather than pynmea2: it is actively maintained (pynmea2's last release
was 2023), pure Python with no dependencies, typed, and defines GGA/VTG/GST field by field.
It is lenient, so this module checks what it silently accepts: a non-empty field it could not
convert (it yields ``""``, e.g. a corrupt time), ``nan``/``inf`` numbers, hemisphere letters,
minutes >= 60, out-of-range latitude/longitude, and truncated sentences.

Generation is ours, so the layout (precision, padding) is fixed in one place: time
``hhmmss.ss``, latitude/longitude with 7 decimals of minutes (0.2 mm), HDOP 1 decimal, heights
and sigmas in mm. Units inside are SI: seconds since UTC midnight, metres, m/s, rad (courses and
the GST ellipse orientation, clockwise from true north); latitude/longitude in degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from datetime import time as dtime
from enum import Enum, IntEnum
from functools import reduce
from operator import xor

from pynmeagps import VALNONE
from pynmeagps import NMEAReader as _LibReader

from onboard.protocols.errors import EncodeError

SUPPORTED = frozenset({"GGA", "VTG", "GST"})
DEFAULT_MAX_LINE = 256  # bytes; NMEA says 82, high-precision receivers exceed it
_KNOT_M_S = 1852.0 / 3600.0
_MIN_UNITS = 10**7  # latitude/longitude minutes are written with 7 decimals


class FixQuality(IntEnum):
    """GGA fix quality indicator."""

    INVALID = 0
    GPS = 1
    DGPS = 2
    PPS = 3
    RTK_FIXED = 4
    RTK_FLOAT = 5
    DEAD_RECKONING = 6
    MANUAL = 7
    SIMULATION = 8


_QUALITIES = {m.value: m for m in FixQuality}


@dataclass(frozen=True, slots=True)
class Gga:
    """GGA: position fix. ``fix_quality`` is a :class:`FixQuality` (plain int if unknown)."""

    utc_time_s: float | None
    lat_deg: float | None
    lon_deg: float | None
    fix_quality: FixQuality | int
    satellites: int | None = None
    hdop: float | None = None
    altitude_msl_m: float | None = None
    geoid_separation_m: float | None = None
    dgps_age_s: float | None = None
    dgps_station: int | None = None
    talker: str = "GP"


@dataclass(frozen=True, slots=True)
class Vtg:
    """VTG: course and speed over ground. ``mode``: NMEA 2.3 mode letter (A, D, E, N...)."""

    course_true_rad: float | None
    speed_m_s: float | None
    course_magnetic_rad: float | None = None
    mode: str | None = "A"
    talker: str = "GP"


@dataclass(frozen=True, slots=True)
class Gst:
    """GST: pseudorange residual RMS and 1-sigma position error ellipse [m]."""

    utc_time_s: float | None
    range_rms_m: float | None
    semi_major_m: float | None
    semi_minor_m: float | None
    orientation_rad: float | None
    lat_sigma_m: float | None
    lon_sigma_m: float | None
    alt_sigma_m: float | None
    talker: str = "GP"


NmeaMessage = Gga | Vtg | Gst


class ParseReason(Enum):
    """Why :func:`parse_sentence` returned no message."""

    CHECKSUM = "checksum missing or wrong"
    MALFORMED = "not a well-formed sentence of its type"
    UNSUPPORTED = "valid sentence of a type not decoded here"


@dataclass(frozen=True, slots=True)
class ParseFailure:
    """A rejected sentence (a value, never raised)."""

    reason: ParseReason
    detail: str = ""


# ---------------------------------------------------------------------------------- generation


def checksum(body: bytes) -> int:
    """XOR of ``body`` (the bytes between ``$`` and ``*``)."""
    return reduce(xor, body, 0)


def encode(msg: NmeaMessage) -> bytes:
    """The sentence for ``msg``, ``$`` to ``<CR><LF>``, with its checksum.

    Raises :class:`EncodeError` for a non-finite or out-of-range value or a bad talker id.
    """
    if not (len(msg.talker) == 2 and msg.talker.isascii() and msg.talker.isupper()):
        raise EncodeError(f"talker {msg.talker!r} is not two upper-case letters")
    if isinstance(msg, Gga):
        fields = _gga_fields(msg)
    elif isinstance(msg, Vtg):
        fields = _vtg_fields(msg)
    elif isinstance(msg, Gst):
        fields = _gst_fields(msg)
    else:
        raise EncodeError(f"not an NMEA message: {type(msg).__name__}")
    body = ",".join((msg.talker + type(msg).__name__.upper(), *fields)).encode("ascii")
    return b"$%s*%02X\r\n" % (body, checksum(body))


def _gga_fields(m: Gga) -> list[str]:
    if (m.lat_deg is None) != (m.lon_deg is None):
        raise EncodeError("GGA needs both latitude and longitude, or neither")
    lat, ns = ("", "") if m.lat_deg is None else _dmm(m.lat_deg, 90.0, 2, "NS")
    lon, ew = ("", "") if m.lon_deg is None else _dmm(m.lon_deg, 180.0, 3, "EW")
    if not 0 <= m.fix_quality <= 9:
        raise EncodeError(f"fix quality {m.fix_quality} not in 0..9")
    return [
        _hhmmss(m.utc_time_s), lat, ns, lon, ew, str(int(m.fix_quality)),
        _int(m.satellites, 99, "02d"), _num(m.hdop, ".1f", 0.0),
        _num(m.altitude_msl_m, ".3f"), "M" if m.altitude_msl_m is not None else "",
        _num(m.geoid_separation_m, ".3f"), "M" if m.geoid_separation_m is not None else "",
        _num(m.dgps_age_s, ".1f", 0.0), _int(m.dgps_station, 1023, "04d"),
    ]


def _vtg_fields(m: Vtg) -> list[str]:
    if m.mode is not None and not (len(m.mode) == 1 and m.mode.isascii() and m.mode.isupper()):
        raise EncodeError(f"VTG mode {m.mode!r} is not one upper-case letter")
    speed = m.speed_m_s
    knots = None if speed is None else speed / _KNOT_M_S
    kmh = None if speed is None else speed * 3.6
    return [
        _course(m.course_true_rad), "T", _course(m.course_magnetic_rad), "M",
        _num(knots, ".3f", 0.0), "N", _num(kmh, ".3f", 0.0), "K", m.mode or "",
    ]


def _gst_fields(m: Gst) -> list[str]:
    return [
        _hhmmss(m.utc_time_s), _num(m.range_rms_m, ".3f", 0.0), _num(m.semi_major_m, ".3f", 0.0),
        _num(m.semi_minor_m, ".3f", 0.0), _course(m.orientation_rad, ".1f"),
        _num(m.lat_sigma_m, ".3f", 0.0), _num(m.lon_sigma_m, ".3f", 0.0),
        _num(m.alt_sigma_m, ".3f", 0.0),
    ]


def _finite(value: float) -> float:
    if not math.isfinite(value):
        raise EncodeError(f"{value!r} cannot be written in NMEA")
    return value


def _num(value: float | None, fmt: str, minimum: float = -math.inf) -> str:
    if value is None:
        return ""
    if _finite(value) < minimum:
        raise EncodeError(f"{value!r} below {minimum}")
    return format(value, fmt)


def _int(value: int | None, maximum: int, fmt: str) -> str:
    if value is None:
        return ""
    if not 0 <= value <= maximum:
        raise EncodeError(f"{value!r} not in 0..{maximum}")
    return format(value, fmt)


def _course(value_rad: float | None, fmt: str = ".2f") -> str:
    return "" if value_rad is None else format(math.degrees(_finite(value_rad)) % 360.0, fmt)


def _hhmmss(t_s: float | None) -> str:
    if t_s is None:
        return ""
    if not 0.0 <= _finite(t_s) < 86400.0:
        raise EncodeError(f"UTC time {t_s!r} s not within one day")
    cs = round(t_s * 100) % 8_640_000  # 23:59:59.996 rounds to 00:00:00.00
    h, cs = divmod(cs, 360_000)
    m, cs = divmod(cs, 6_000)
    return f"{h:02d}{m:02d}{cs // 100:02d}.{cs % 100:02d}"


def _dmm(deg: float, limit: float, width: int, hemis: str) -> tuple[str, str]:
    if not abs(_finite(deg)) <= limit:
        raise EncodeError(f"{deg!r} deg beyond +-{limit}")
    units = round(abs(deg) * 60.0 * _MIN_UNITS)  # integer arithmetic: no "60.0000000" minutes
    d, rem = divmod(units, 60 * _MIN_UNITS)
    text = f"{d:0{width}d}{rem // _MIN_UNITS:02d}.{rem % _MIN_UNITS:07d}"
    return text, hemis[1] if deg < 0 and units else hemis[0]  # never "0000.0000000,S"


# ------------------------------------------------------------------------------------- parsing


class _MalformedError(Exception):
    """Internal: a field failed validation (never leaves this module)."""


def parse_sentence(sentence: bytes) -> NmeaMessage | ParseFailure:
    """The typed message in one sentence (``$`` .. checksum, CR/LF optional); never raises."""
    s = sentence.rstrip(b"\r\n \t")
    star = s.rfind(b"*")
    if not s.startswith(b"$") or star < 0 or len(s) - star != 3:
        return ParseFailure(ParseReason.CHECKSUM, "no *HH checksum at the end")
    try:
        if int(s[star + 1:], 16) != checksum(s[1:star]):
            return ParseFailure(ParseReason.CHECKSUM)
        content = s[1:star].decode("ascii")
    except ValueError as exc:  # non-hex checksum or non-ASCII byte
        return ParseFailure(ParseReason.MALFORMED, str(exc))
    raw = content.split(",")
    head = raw[0]
    if head[:1] == "P" and head.isalnum() and head.isupper():  # proprietary ($PTNL,...)
        return ParseFailure(ParseReason.UNSUPPORTED, head)
    if len(head) != 5 or not head.isalpha() or not head.isupper():
        return ParseFailure(ParseReason.MALFORMED, f"bad address field {head!r}")
    kind = head[2:]
    if kind not in SUPPORTED:
        return ParseFailure(ParseReason.UNSUPPORTED, head)
    try:
        lib = _LibReader.parse(s, validate=VALNONE)  # checksum verified above
        if lib is None:
            raise _MalformedError("pynmeagps did not recognise it")
        if kind == "GGA":
            return _gga(lib, raw)
        if kind == "VTG":
            return _vtg(lib, raw)
        return _gst(lib, raw)
    except Exception as exc:  # noqa: BLE001 - third-party parser: nothing may escape a reader
        return ParseFailure(ParseReason.MALFORMED, f"{head}: {exc}")


def _get(lib: object, attr: str, raw: list[str], index: int) -> object | None:
    """The library's value of a field, None when empty; malformed when the library silently
    failed (non-empty raw text, empty value) or when the sentence is truncated."""
    if index >= len(raw):
        raise _MalformedError(f"truncated before field {index}")
    value = getattr(lib, attr, "")
    if raw[index] == "":
        return None
    if value == "":
        raise _MalformedError(f"field {index} {raw[index]!r} not a valid {attr}")
    return value


def _float(
    lib: object, attr: str, raw: list[str], index: int, lo: float, hi: float
) -> float | None:
    value = _get(lib, attr, raw, index)
    if value is None:
        return None
    if not isinstance(value, float) or not lo <= value <= hi:  # also rejects nan
        raise _MalformedError(f"{attr}={value!r} not a number in [{lo}, {hi}]")
    return value


def _letter(raw: list[str], index: int, allowed: str) -> str:
    if index >= len(raw) or raw[index] not in allowed.split(",") + [""]:
        raise _MalformedError(f"field {index} not one of {allowed}")
    return raw[index]


def _seconds(lib: object, raw: list[str], index: int) -> float | None:
    value = _get(lib, "time", raw, index)
    if value is None:
        return None
    if not isinstance(value, dtime):
        raise _MalformedError(f"time {value!r}")
    return value.hour * 3600 + value.minute * 60 + value.second + value.microsecond * 1e-6


def _angle(lib: object, attr: str, raw: list[str], index: int, limit: float) -> float | None:
    value = _float(lib, attr, raw, index, -limit, limit)
    if value is None:
        return None
    text = raw[index]
    dot = text.find(".")
    minutes = float(text[dot - 2:] if dot >= 0 else text[-2:])
    if minutes >= 60.0:
        raise _MalformedError(f"{attr} minutes {minutes} >= 60")
    return value


def _gga(lib: object, raw: list[str]) -> Gga:
    lat = _angle(lib, "lat", raw, 2, 90.0)
    ns = _letter(raw, 3, "N,S")
    lon = _angle(lib, "lon", raw, 4, 180.0)
    ew = _letter(raw, 5, "E,W")
    quality = _get(lib, "quality", raw, 6)
    if not isinstance(quality, int) or quality < 0:
        raise _MalformedError(f"fix quality {quality!r}")
    if (lat is None) != (lon is None) or (lat is not None and not (ns and ew)):
        raise _MalformedError("incomplete position")
    if lat is None and quality != FixQuality.INVALID:
        raise _MalformedError("fix without a position")
    sats = _get(lib, "numSV", raw, 7)
    station = _get(lib, "diffStation", raw, 14)
    for name, v, top in (("satellites", sats, 99), ("station", station, 1023)):
        if v is not None and not (isinstance(v, int) and 0 <= v <= top):
            raise _MalformedError(f"{name} {v!r}")
    alt = _float(lib, "alt", raw, 9, -1e5, 1e6)
    sep = _float(lib, "sep", raw, 11, -1e4, 1e4)
    _letter(raw, 10, "M")
    _letter(raw, 12, "M")
    return Gga(
        utc_time_s=_seconds(lib, raw, 1), lat_deg=lat, lon_deg=lon,
        fix_quality=_QUALITIES.get(quality, quality), satellites=sats,  # type: ignore[arg-type]
        hdop=_float(lib, "HDOP", raw, 8, 0.0, 1e4), altitude_msl_m=alt, geoid_separation_m=sep,
        dgps_age_s=_float(lib, "diffAge", raw, 13, 0.0, 1e6), dgps_station=station,  # type: ignore[arg-type]
        talker=raw[0][:2],
    )


def _rad(value: float | None) -> float | None:
    return None if value is None else math.radians(value)


def _vtg(lib: object, raw: list[str]) -> Vtg:
    for index, unit in ((2, "T"), (4, "M"), (6, "N"), (8, "K")):
        _letter(raw, index, unit)
    kmh = _float(lib, "sogk", raw, 7, 0.0, 1e5)
    knots = _float(lib, "sogn", raw, 5, 0.0, 1e5)
    speed = kmh / 3.6 if kmh is not None else None if knots is None else knots * _KNOT_M_S
    mode = raw[9] if len(raw) > 9 and raw[9] else None  # absent before NMEA 2.3
    if mode is not None and not (len(mode) == 1 and mode.isalpha()):
        raise _MalformedError(f"mode {mode!r}")
    return Vtg(
        course_true_rad=_rad(_float(lib, "cogt", raw, 1, 0.0, 360.0)), speed_m_s=speed,
        course_magnetic_rad=_rad(_float(lib, "cogm", raw, 3, 0.0, 360.0)), mode=mode,
        talker=raw[0][:2],
    )


def _gst(lib: object, raw: list[str]) -> Gst:
    def sigma(attr: str, index: int) -> float | None:
        return _float(lib, attr, raw, index, 0.0, 1e7)

    return Gst(
        utc_time_s=_seconds(lib, raw, 1), range_rms_m=sigma("rangeRms", 2),
        semi_major_m=sigma("stdMajor", 3), semi_minor_m=sigma("stdMinor", 4),
        orientation_rad=_rad(_float(lib, "orient", raw, 5, 0.0, 360.0)),
        lat_sigma_m=sigma("stdLat", 6), lon_sigma_m=sigma("stdLong", 7),
        alt_sigma_m=sigma("stdAlt", 8), talker=raw[0][:2],
    )


# ------------------------------------------------------------------------------------ streaming


@dataclass(slots=True)
class NmeaStats:
    """Running counters of an :class:`NmeaReader`."""

    sentences: int = 0  # decoded into a message
    checksum_errors: int = 0
    malformed: int = 0
    unsupported: int = 0  # valid sentences of other types (GSA, ZDA, proprietary...)
    garbage_bytes: int = 0  # bytes outside any sentence
    overlong_lines: int = 0  # lines longer than max_line (dropped)


@dataclass(slots=True)
class NmeaReader:
    """Streaming line splitter: ``feed(bytes)`` returns the GGA/VTG/GST messages completed so far.

    A sentence starts at the last ``$`` of its line (``$`` is reserved in NMEA, so anything
    before it is garbage) and ends at LF (CR optional). Never raises; holds at most
    ``max_line`` bytes between calls, dropping (and counting) longer lines.
    """

    max_line: int = DEFAULT_MAX_LINE
    stats: NmeaStats = field(default_factory=NmeaStats)
    _buf: bytearray = field(default_factory=bytearray, init=False, repr=False)
    _discarding: bool = field(default=False, init=False, repr=False)

    def feed(self, data: bytes | bytearray | memoryview) -> list[NmeaMessage]:
        """Consume ``data``; return every message it completed, in order."""
        buf, st = self._buf, self.stats
        buf += data
        out: list[NmeaMessage] = []
        start = 0
        while (nl := buf.find(b"\n", start)) >= 0:
            line = bytes(buf[start:nl])
            start = nl + 1
            if self._discarding:  # tail of an overlong line
                self._discarding = False
                st.garbage_bytes += len(line)
            elif len(line) > self.max_line:
                st.overlong_lines += 1
                st.garbage_bytes += len(line)
            else:
                self._line(line, out)
        del buf[:start]
        if len(buf) > self.max_line:
            if not self._discarding:
                st.overlong_lines += 1
                self._discarding = True
            st.garbage_bytes += len(buf)
            buf.clear()
        return out

    def _line(self, line: bytes, out: list[NmeaMessage]) -> None:
        st = self.stats
        dollar = line.rfind(b"$")
        if dollar < 0:
            st.garbage_bytes += len(line.strip())
            return
        st.garbage_bytes += dollar
        result = parse_sentence(line[dollar:])
        if isinstance(result, ParseFailure):
            if result.reason is ParseReason.CHECKSUM:
                st.checksum_errors += 1
            elif result.reason is ParseReason.UNSUPPORTED:
                st.unsupported += 1
            else:
                st.malformed += 1
        else:
            st.sentences += 1
            out.append(result)

    def reset(self) -> None:
        """Drop any partial line (e.g. after reopening the port); counters are kept."""
        self._buf.clear()
        self._discarding = False
