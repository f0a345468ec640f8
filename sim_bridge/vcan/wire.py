"""Wire format of the SpherePilot virtual CAN bus, and channel-string parsing.

Every record on the hub's TCP stream is a fixed little-endian struct ``<BBBBId8s`` (24 bytes):

====  ====  ===============================================================================
off   size  field
====  ====  ===============================================================================
0     1     kind: HELLO 1, WELCOME 2, FRAME 3, FRAME_FD 4, DROPPED 5
1     1     flags: EXT 0x01, RTR 0x02, ERR 0x04, BRS 0x08, ESI 0x10, ECHO 0x20 (set by the hub
            on the copy it returns to the sender); on HELLO: 0x01 = receive own messages
2     1     dlc: classic 0..8 (the requested length for RTR); FD: data length 0..64
3     1     protocol version on HELLO/WELCOME, else 0
4     4     arbitration id; HELLO/WELCOME: MAGIC; DROPPED: number of frames the hub dropped
8     8     sender's ``time.time()`` (float64), for diagnostics
16    8     data bytes 0..7, zero padded (HELLO: client name; WELCOME: client id, uint32)
====  ====  ===============================================================================

A FRAME_FD record carries 56 more data bytes after the 24 (80 bytes in all).
"""

from __future__ import annotations

import re
import struct
import time
import zlib

import can

REC = struct.Struct("<BBBBId8s")
REC_SIZE = REC.size  # 24
FD_SIZE = REC_SIZE + 56  # 80

HELLO, WELCOME, FRAME, FRAME_FD, DROPPED = 1, 2, 3, 4, 5
RECORD_SIZES = {HELLO: REC_SIZE, WELCOME: REC_SIZE, FRAME: REC_SIZE, FRAME_FD: FD_SIZE,
                DROPPED: REC_SIZE}

EXT, RTR, ERR, BRS, ESI, ECHO = 0x01, 0x02, 0x04, 0x08, 0x10, 0x20
HELLO_OWN = 0x01

MAGIC = 0x56435053  # b"SPCV" little-endian
VERSION = 1

LOOPBACK = "127.0.0.1"
DEFAULT_PORT = 29536
NAMED_PORT_BASE = 29537
NAMED_PORT_SPAN = 1000
INTERFACE_NAME = "spherepilot_vcan"

_FD_LENGTHS = frozenset((*range(9), 12, 16, 20, 24, 32, 48, 64))
_LOOPBACK_NAMES = frozenset(("127.0.0.1", "localhost"))
_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_.\-]*$")


class InvalidFrameError(can.CanOperationError, ValueError):
    """A message that cannot be put on this bus (bad id, dlc, data or flags)."""


def port_for_name(name: str) -> int:
    """Stable port of a named channel: CRC-32 of the name onto 29537..30536."""
    return NAMED_PORT_BASE + zlib.crc32(name.encode()) % NAMED_PORT_SPAN


def parse_channel(channel: object) -> tuple[str, int]:
    """Return the hub's (host, port) for a channel; raise ValueError if it is not one.

    Accepted: ``"127.0.0.1:PORT"``, ``"localhost:PORT"``, ``":PORT"``, ``"PORT"`` or an int
    (python-can turns ``CAN_CHANNEL=29536`` into one), ``None``/``""``/``"default"`` (port
    29536), or a name such as ``"vcan0"`` (see :func:`port_for_name`). Only loopback is allowed.
    """
    if channel is None or channel == "" or channel == "default":
        return LOOPBACK, DEFAULT_PORT
    if isinstance(channel, bool) or not isinstance(channel, int | str):
        raise ValueError(f"vcan channel must be 'host:port', a port or a name, not {channel!r}")
    text = str(channel).strip()
    if text.isdigit():
        return LOOPBACK, _check_port(int(text), channel)
    if ":" in text:
        host, _, port_text = text.rpartition(":")
        host = host.strip("[]") or LOOPBACK
        if host not in _LOOPBACK_NAMES:
            raise ValueError(
                f"vcan channel {channel!r}: the virtual bus is loopback only; use 127.0.0.1")
        if not port_text.isdigit():
            raise ValueError(f"vcan channel {channel!r}: port must be a number")
        return LOOPBACK, _check_port(int(port_text), channel)
    if text in _LOOPBACK_NAMES:
        return LOOPBACK, DEFAULT_PORT
    if _NAME_RE.match(text):
        return LOOPBACK, port_for_name(text)
    raise ValueError(f"vcan channel {channel!r} is neither 'host:port', a port nor a name")


def _check_port(port: int, channel: object) -> int:
    if not 0 < port < 65536:
        raise ValueError(f"vcan channel {channel!r}: port must be in 1..65535")
    return port


def encode_frame(msg: can.Message, allow_fd: bool) -> bytes:
    """Pack a python-can message as one record; raise InvalidFrameError if it is malformed."""
    if not isinstance(msg, can.Message):
        raise InvalidFrameError(f"expected a can.Message, got {type(msg).__name__}")
    can_id = msg.arbitration_id
    if msg.is_extended_id:
        if not 0 <= can_id <= 0x1FFFFFFF:
            raise InvalidFrameError(f"extended id 0x{can_id:X} out of range 0..0x1FFFFFFF")
    elif not 0 <= can_id <= 0x7FF:
        raise InvalidFrameError(
            f"standard id 0x{can_id:X} out of range 0..0x7FF (set is_extended_id=True?)")
    data = bytes(msg.data)
    flags = ((EXT if msg.is_extended_id else 0) | (RTR if msg.is_remote_frame else 0)
             | (ERR if msg.is_error_frame else 0))
    if msg.is_fd:
        if not allow_fd:
            raise InvalidFrameError("CAN FD frame on a classic CAN bus; open it with fd=True")
        if msg.is_remote_frame:
            raise InvalidFrameError("CAN FD has no remote frames")
        if len(data) not in _FD_LENGTHS:
            raise InvalidFrameError(f"CAN FD data length {len(data)} is not a valid FD length")
        flags |= (BRS if msg.bitrate_switch else 0) | (ESI if msg.error_state_indicator else 0)
        head = REC.pack(FRAME_FD, flags, len(data), 0, can_id, time.time(), data[:8])
        return head + data[8:].ljust(FD_SIZE - REC_SIZE, b"\0")
    if msg.bitrate_switch or msg.error_state_indicator:
        raise InvalidFrameError("bitrate_switch/error_state_indicator need a CAN FD frame")
    dlc = msg.dlc
    if not 0 <= dlc <= 8:
        raise InvalidFrameError(f"DLC {dlc} out of range 0..8 for classic CAN")
    if msg.is_remote_frame:
        if data:
            raise InvalidFrameError("a remote (RTR) frame carries no data; set only dlc")
    elif len(data) != dlc:
        raise InvalidFrameError(f"DLC {dlc} does not match {len(data)} data bytes")
    return REC.pack(FRAME, flags, dlc, 0, can_id, time.time(), data)


def decode_frame(record: bytes | bytearray, timestamp: float, channel: str) -> can.Message:
    """Unpack a FRAME or FRAME_FD record (as :func:`encode_frame` made it) into a message."""
    kind, flags, dlc, _v, can_id, _ts, data8 = REC.unpack_from(record)
    fd = kind == FRAME_FD
    if kind != FRAME and not fd:
        raise ValueError(f"record kind {kind} is not a frame")
    return can.Message(
        timestamp=timestamp, arbitration_id=can_id, is_extended_id=bool(flags & EXT),
        is_remote_frame=bool(flags & RTR), is_error_frame=bool(flags & ERR), dlc=dlc,
        data=bytes(record[16:16 + dlc]) if fd else data8[:dlc], is_fd=fd,
        bitrate_switch=bool(flags & BRS), error_state_indicator=bool(flags & ESI),
        is_rx=not flags & ECHO, channel=channel)


def control_record(kind: int, flags: int = 0, value: int = MAGIC, payload: bytes = b"") -> bytes:
    """Pack a HELLO, WELCOME or DROPPED record."""
    version = VERSION if kind in (HELLO, WELCOME) else 0
    return REC.pack(kind, flags, 0, version, value, time.time(), payload)
