"""Telemetry logs (``.tlog``) in the format MAVProxy, QGroundControl and pymavlink tools read.

A tlog is a sequence of records, each an 8-byte BIG-endian count of microseconds since the Unix
epoch followed by exactly one raw MAVLink packet (v1 or v2, signature included). There is no
record length: a reader takes it from the packet header. As MAVProxy does, the two lowest bits of
the timestamp carry the link: 0-2 = received on link n, 3 = sent by us (pymavlink exposes them
as ``msg._link``), so one file holds BOTH directions and a 4 us timestamp granularity.

Durability: every record goes to the kernel with one ``write(2)`` on an ``O_APPEND`` descriptor
(no user-space buffer), so a ground station killed with SIGKILL loses nothing it had logged;
the file is ``fsync``-ed every ``fsync_interval_s`` by a background thread (when there is new
data) and on close, so a power cut loses at most that last interval. A crash can at worst leave
a torn last record, which :class:`TlogReader` skips.
"""

from __future__ import annotations

import contextlib
import os
import struct
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as dialect

SENT_LINK = 3
"""Link number of the packets we sent (MAVProxy's convention)."""
FSYNC_INTERVAL_S = 1.0
MAX_CLOCK_JUMP_S = 3 * 24 * 3600.0
"""A timestamp further than this from the previous good one marks garbage (as pymavlink)."""
_TS = struct.Struct(">Q")
_V1, _V2 = dialect.PROTOCOL_MARKER_V1, dialect.PROTOCOL_MARKER_V2
_SIGNED = dialect.MAVLINK_IFLAG_SIGNED
_SIGNATURE_LEN = dialect.MAVLINK_SIGNATURE_BLOCK_LEN

Message = Any
"""A pymavlink message; pymavlink's classes are not typed."""


def packet_length(buf: bytes | bytearray | memoryview, start: int = 0) -> int | None:
    """Length of the MAVLink packet starting at ``buf[start]`` according to its header
    (``None`` if the byte there is no MAVLink start marker or the header is cut short)."""
    if start >= len(buf):
        return None
    magic = buf[start]
    if magic == _V1:
        return 6 + buf[start + 1] + 2 if start + 1 < len(buf) else None
    if magic == _V2:
        if start + 2 >= len(buf):
            return None
        signed = _SIGNATURE_LEN if buf[start + 2] & _SIGNED else 0
        return 10 + buf[start + 1] + 2 + signed
    return None


def _timestamp_us(time_s: float, link: int) -> int:
    return (int(time_s * 1e6) & ~3) | link


class TlogWriter:
    """Appends timestamped packets to a tlog (created if missing, appended to otherwise).

    Thread-safe. ``clock`` gives the Unix time of a record when ``write`` is given none.
    ``fsync_interval_s <= 0`` disables the periodic fsync (close still syncs).
    """

    def __init__(self, path: str | Path, *, fsync_interval_s: float = FSYNC_INTERVAL_S,
                 clock: Callable[[], float] = time.time) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        flags = os.O_WRONLY | os.O_CREAT | os.O_APPEND | getattr(os, "O_CLOEXEC", 0)
        self._fd: int | None = os.open(self.path, flags, 0o644)
        self._clock = clock
        self._lock = threading.Lock()
        self._dirty = False
        self.records = 0
        self._stop = threading.Event()
        self._syncer: threading.Thread | None = None
        if fsync_interval_s > 0.0:
            self._syncer = threading.Thread(target=self._sync_loop, args=(fsync_interval_s,),
                                            name=f"tlog-fsync {self.path.name}", daemon=True)
            self._syncer.start()

    def write(self, packet: bytes | bytearray, *, sent: bool = False, link: int = 0,
              time_s: float | None = None) -> None:
        """Log one whole MAVLink packet; ``sent`` marks ours, else ``link`` (0-2) received it.

        Raises ``ValueError`` for anything but exactly one packet (a second packet in the same
        record would be read as a timestamp by every tlog reader) or a closed writer.
        """
        if not sent and not 0 <= link < SENT_LINK:
            raise ValueError(f"link must be 0-{SENT_LINK - 1} for received packets, got {link}")
        if packet_length(packet) != len(packet):
            raise ValueError(f"not exactly one MAVLink packet ({len(packet)} bytes)")
        stamp = self._clock() if time_s is None else time_s
        record = _TS.pack(_timestamp_us(stamp, SENT_LINK if sent else link)) + bytes(packet)
        with self._lock:
            if self._fd is None:
                raise ValueError(f"tlog {self.path} is closed")
            view = memoryview(record)
            while view:  # a regular file takes it whole; loop only for the pathological case
                view = view[os.write(self._fd, view):]
            self._dirty = True
            self.records += 1

    def write_message(self, msg: Message, *, sent: bool = False, link: int = 0,
                      time_s: float | None = None) -> None:
        """Log a pymavlink message as it went over the wire (``msg.get_msgbuf()``)."""
        self.write(bytes(msg.get_msgbuf()), sent=sent, link=link, time_s=time_s)

    def sync(self) -> None:
        """fsync what was written so far (a no-op when nothing is new)."""
        with self._lock:
            if self._fd is None or not self._dirty:
                return
            self._dirty = False
            fd = os.dup(self._fd)  # fsync outside the lock, on a descriptor close() cannot reuse
        try:
            os.fsync(fd)
        finally:
            os.close(fd)

    def _sync_loop(self, interval_s: float) -> None:
        while not self._stop.wait(interval_s):
            with contextlib.suppress(OSError):  # the next write or close reports a bad disk
                self.sync()

    def close(self) -> None:
        """Stop the syncer, fsync and close (idempotent)."""
        self._stop.set()
        if self._syncer is not None and self._syncer is not threading.current_thread():
            self._syncer.join()
        with self._lock:
            fd, self._fd = self._fd, None
        if fd is not None:
            try:
                os.fsync(fd)
            finally:
                os.close(fd)

    @property
    def closed(self) -> bool:
        return self._fd is None

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


@dataclass(frozen=True, slots=True)
class TlogRecord:
    """One record: Unix time (link bits removed), link (3 = sent by us), packet and message."""

    time_s: float
    link: int
    packet: bytes
    message: Message
    """The decoded pymavlink message (``MAVLink_unknown`` for an id the dialect lacks)."""

    @property
    def sent(self) -> bool:
        return self.link == SENT_LINK


class TlogReader:
    """Iterates the records of a tlog, decoded with pymavlink (``ardupilotmega`` dialect, a
    superset of ``common``). Signatures are not checked.

    Damaged data (bad start marker, bad CRC) is skipped byte by byte until the next valid
    record (known message, plausible timestamp), as pymavlink's robust parsing does. After
    iterating, ``skipped_bytes`` counts it and ``torn_tail`` tells whether the file ended
    inside a record (the usual trace of a killed writer).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.records = 0
        self.skipped_bytes = 0
        self.torn_tail = False

    def __iter__(self) -> Iterator[TlogRecord]:
        data = self.path.read_bytes()
        parser = dialect.MAVLink(None, srcSystem=0, srcComponent=0)
        self.records = self.skipped_bytes = 0
        self.torn_tail = False
        last_s: float | None = None
        pos, skipped_from = 0, None
        while pos < len(data):
            record = _record_at(data, pos, parser, last_s, resync=skipped_from is not None)
            if record is None:
                skipped_from = pos if skipped_from is None else skipped_from
                pos += 1
                continue
            if skipped_from is not None:
                self.skipped_bytes += pos - skipped_from
                skipped_from = None
            self.records += 1
            last_s = record.time_s
            pos += 8 + len(record.packet)
            yield record
        if skipped_from is not None:
            self.skipped_bytes += len(data) - skipped_from
            self.torn_tail = True

    def messages(self, *, include_sent: bool = False) -> Iterator[tuple[float, Message]]:
        """``(time_s, message)`` of the received (and optionally the sent) messages."""
        for record in self:
            if include_sent or not record.sent:
                yield record.time_s, record.message


def _record_at(data: bytes, pos: int, parser: Any, last_s: float | None, *,
               resync: bool) -> TlogRecord | None:
    """The valid record starting at ``data[pos]``, or ``None``. When resyncing after damage,
    also reject message ids the dialect lacks (their CRC cannot be checked) and timestamps
    far from the last good one (as pymavlink does)."""
    length = packet_length(data, pos + 8)
    end = pos + 8 + (length or 0)
    if length is None or end > len(data):
        return None
    stamp = _TS.unpack_from(data, pos)[0]
    time_s = (stamp & ~3) * 1e-6
    if resync and last_s is not None and abs(time_s - last_s) > MAX_CLOCK_JUMP_S:
        return None
    packet = data[pos + 8:end]
    try:
        msg = parser.decode(bytearray(packet))
    except (dialect.MAVError, struct.error, IndexError, ValueError):
        return None
    if resync and isinstance(msg, dialect.MAVLink_unknown):
        return None
    msg._timestamp = time_s
    return TlogRecord(time_s, stamp & 3, packet, msg)
