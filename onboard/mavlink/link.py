"""One MAVLink connection: a pymavlink transport, our own MAVLink 2 packer, a receive parser.

pymavlink's ``mavudp.recv_msg`` feeds each datagram into ONE long-lived parser buffer and
returns at most one message per call: a truncated frame (its length byte promises more bytes
than arrived) then waits for the rest and swallows the start of the NEXT datagram, and the
messages after the first one in a datagram are only returned on later calls. Here every UDP
datagram is parsed on its own: the parser is reset before and after, all messages in it are
returned, a damaged frame is re-scanned from its next byte (bounded), and whatever is left over
is dropped and counted. Stream transports (TCP, serial) keep one parser across reads.

``mavutil`` also picks MAVLink 1 or 2 from the process-wide ``MAVLINK20`` environment variable
and switches a process-global dialect on the first MAVLink 2 byte it sees; we never use its
packer or parser: each link packs with a MAVLink 2 ``common`` instance of its own.
"""

from __future__ import annotations

import contextlib
import select
import socket
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from onboard.support.errors import ConfigError, DeviceError

COMPONENT_ID = mavlink2.MAV_COMP_ID_AUTOPILOT1
MAX_RESYNCS_PER_DATAGRAM = 16
"""Re-scans of damaged frames inside one datagram (bounds the work a hostile datagram costs)."""
RECEIVE_BUFFER_BYTES = 1 << 21
_READ_BURST = 64  # datagrams read per wake-up before yielding
_URL_PREFIXES = ("udpin:", "udpout:", "udpbcast:", "udp:", "tcp:", "tcpin:")

Message = Any
"""A pymavlink message (``mavlink2.MAVLink_message``); pymavlink's classes are not typed."""


@dataclass(frozen=True, slots=True)
class ParseResult:
    """What one datagram (or one stream read) held."""

    messages: list[Message]
    bad_frames: int  # damaged frames, garbage runs and truncated leftovers
    unknown: int  # well-formed frames of a message id the dialect does not know


def new_parser() -> Any:
    """A MAVLink 2 (``common``) parser that accepts MAVLink 1 too and never raises on bad data."""
    parser = mavlink2.MAVLink(None, srcSystem=0, srcComponent=0)
    parser.robust_parsing = True
    return parser


def _reset(parser: Any) -> None:
    parser.buf = bytearray()
    parser.buf_index = 0
    parser.expected_length = mavlink2.HEADER_LEN_V1 + 2
    parser.have_prefix_error = False


def _drain(parser: Any, data: bytes, *, resync: bool) -> ParseResult:
    """Feed ``data`` and collect every message; ``resync`` re-scans damaged frames."""
    messages: list[Message] = []
    bad = unknown = resyncs = 0
    chunk: bytes = data
    while True:
        start = parser.buf_index
        m = parser.parse_char(chunk)
        chunk = b""
        if m is None:
            if resync and parser.buf_len() > 0 and resyncs < MAX_RESYNCS_PER_DATAGRAM:
                resyncs += 1  # truncated frame: a real one may start inside it
                bad += 1
                parser.buf_index = start + 1
                parser.expected_length = mavlink2.HEADER_LEN_V1 + 2
                continue
            if resync and parser.buf_len() > 0:
                bad += 1
            break
        if isinstance(m, mavlink2.MAVLink_bad_data):
            bad += 1
            frame_error = m.reason != "Bad prefix"
            if resync and frame_error and resyncs < MAX_RESYNCS_PER_DATAGRAM:
                resyncs += 1
                parser.buf_index = start + 1
                parser.expected_length = mavlink2.HEADER_LEN_V1 + 2
        elif isinstance(m, mavlink2.MAVLink_unknown):
            unknown += 1
        else:
            messages.append(m)
    return ParseResult(messages, bad, unknown)


def parse_datagram(parser: Any, data: bytes) -> ParseResult:
    """Every message in one datagram, with parse state cleared before and after."""
    _reset(parser)
    try:
        return _drain(parser, data, resync=True)
    finally:
        _reset(parser)


def parse_stream(parser: Any, data: bytes) -> ParseResult:
    """Messages completed by ``data`` on a byte stream (state kept for the next read)."""
    return _drain(parser, data, resync=False)


@dataclass(frozen=True, slots=True)
class Inbound:
    """A received message and where it came from. ``authenticated`` is True when signing is
    off or the message carried a valid signature."""

    msg: Message
    link: Link
    src_system: int
    src_component: int
    authenticated: bool


class Outbox(Protocol):
    """How services send: ``link=None`` means every link."""

    def send(self, msg: Message, link: Link | None = None) -> None: ...

    def statustext(self, severity: int, text: str) -> None: ...

    def wake(self) -> None: ...


def _enlarge_receive_buffer(sock: socket.socket) -> None:
    """Room for bursts (a mission upload, a flood) beyond Linux's ~256 small datagrams."""
    for option in (getattr(socket, "SO_RCVBUFFORCE", None), socket.SO_RCVBUF):
        if option is None:
            continue
        try:
            sock.setsockopt(socket.SOL_SOCKET, option, RECEIVE_BUFFER_BYTES)
            return
        except OSError:
            continue


class Link:
    """One endpoint URL: ``udpout:HOST:PORT`` (default), ``udpin:``, ``udpbcast:``, ``tcp:``,
    ``tcpin:`` or a serial device. Sending is NOT locked here (the endpoint holds the lock)."""

    def __init__(self, url: str, index: int, *, sysid: int, compid: int = COMPONENT_ID) -> None:
        self.url = url
        self.index = index
        if not (url.startswith(_URL_PREFIXES) or url.startswith("/dev/") or url.startswith("COM")):
            raise ConfigError(
                f"bad MAVLink endpoint {url!r}: use udpout:HOST:PORT, udpin:HOST:PORT, "
                "udpbcast:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or a serial device"
            )
        try:
            self.conn = mavutil.mavlink_connection(
                url, source_system=sysid, source_component=compid, autoreconnect=True
            )
        except ValueError as exc:
            raise ConfigError(f"bad MAVLink endpoint {url!r}: {exc}") from exc
        except OSError as exc:
            raise DeviceError(f"cannot open MAVLink endpoint {url}: {exc.strerror or exc}") from exc
        self.conn.mav = mavlink2.MAVLink(self.conn, srcSystem=sysid, srcComponent=compid)
        self.conn.WIRE_PROTOCOL_VERSION = "2.0"
        self.conn.first_byte = False  # never let mavutil switch the process-global dialect
        self.datagrams = isinstance(self.conn, mavutil.mavudp)
        if self.datagrams:
            _enlarge_receive_buffer(self.conn.port)
        self.parser = new_parser()

    @property
    def mav(self) -> Any:
        """The packer (sequence numbers, signing state) of this link."""
        return self.conn.mav

    def _fileno(self) -> int | None:
        port = getattr(self.conn, "port", None)
        if isinstance(port, socket.socket):
            return port.fileno()
        fd = getattr(self.conn, "fd", None)
        return fd if isinstance(fd, int) else None

    def read(self, timeout_s: float) -> list[bytes]:
        """Datagrams (or stream chunks) that arrived within ``timeout_s``; [] when none."""
        fd = self._fileno()
        if fd is None or fd < 0:
            select.select([], [], [], timeout_s)
            return []
        readable, _, _ = select.select([fd], [], [], timeout_s)
        if not readable:
            return []
        out: list[bytes] = []
        for _ in range(_READ_BURST):
            data = self.conn.recv() if self.datagrams else self.conn.recv(4096)
            if not data:
                break
            out.append(bytes(data))
            if not self.datagrams:
                break
        return out

    def parse(self, data: bytes) -> ParseResult:
        """Messages in one datagram (UDP) or one chunk (streams)."""
        if self.datagrams:
            return parse_datagram(self.parser, data)
        return parse_stream(self.parser, data)

    def send(self, msg: Message, timestamp_floor: Callable[[], int] | None = None) -> None:
        """Pack and write ``msg`` (signed when signing is set up; the signing timestamp is
        first raised to ``timestamp_floor()``)."""
        signing = self.conn.mav.signing
        if signing.sign_outgoing and timestamp_floor is not None:
            signing.timestamp = max(signing.timestamp, timestamp_floor())
        self.conn.mav.send(msg)

    def setup_signing(self, key: bytes, link_id: int, timestamp: int) -> None:
        """Sign everything this link sends (pymavlink packs the signature)."""
        signing = self.conn.mav.signing
        signing.secret_key = key
        signing.sign_outgoing = True
        signing.link_id = link_id & 0xFF
        signing.timestamp = timestamp
        signing.allow_unsigned_callback = None

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.conn.close()
