"""A pseudo-terminal serial port written by an emulator (Linux/macOS ``os.openpty``).

The reader opens :attr:`PtyPort.path` (``/dev/pts/N``) like any serial device; the emulator
writes the master side. The slave is put in raw mode and kept open here, so its settings
survive a reader closing and reopening it, and the master never sees EIO/hang-up.

A pty does not pace output to a baud rate, so the emulator writes each message when simulated
time reaches it. Writes never block: what the kernel does not take (about 18 KB queue when
nobody reads) waits in a bounded backlog of whole messages; when the backlog exceeds
``max_backlog_bytes`` the OLDEST unstarted messages are dropped and counted, so a reader that
comes back gets recent data, and the byte stream stays frame-aligned (a started message is
always finished). A reader that reopens the port may still find up to the kernel queue of old
bytes (flush the input buffer on open, as for a real UART).

Bytes written to the master are not readable at once: the kernel hands them to the slave's
line discipline from a worker thread, which a loaded machine runs hundreds of ms late (p99
0.5 s against 19 ms for a socket pair, measured at load 11 on 2 cores). In lockstep that would
lose the IMU for whole seconds of simulated time, so :meth:`PtyPort.await_readable` waits until
what was written since :meth:`PtyPort.mark` is readable (``FIONREAD`` on the slave held here).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import select
import struct
import termios
import time
import tty
from collections import deque
from dataclasses import dataclass

LDISC_CAPACITY_BYTES = 4095  # the most FIONREAD shows: N_TTY's read buffer, less one
_SETTLE_POLL_S = 50e-6
_SETTLE_WAIT_S = 0.01


@dataclass(slots=True)
class PtyStats:
    """Byte and message counters of one port."""

    messages: int = 0
    written_bytes: int = 0
    dropped_messages: int = 0
    dropped_bytes: int = 0
    read_bytes: int = 0  # bytes the reader wrote to us
    late_deliveries: int = 0  # await_readable gave up before the bytes were readable


class PtyPort:
    """The master side of a raw pty; ``write_message(bytes)`` queues and flushes."""

    def __init__(self, name: str, max_backlog_bytes: int = 32 * 1024) -> None:
        self.name = name
        self.max_backlog_bytes = max_backlog_bytes
        self.stats = PtyStats()
        self._backlog: deque[bytes] = deque()
        self._backlog_bytes = 0
        self._head_sent = 0  # bytes of _backlog[0] already written
        master, slave = os.openpty()
        try:
            tty.setraw(slave)
            flags = fcntl.fcntl(master, fcntl.F_GETFL)
            fcntl.fcntl(master, fcntl.F_SETFL, flags | os.O_NONBLOCK)
            self.path = os.ttyname(slave)
        except BaseException:
            os.close(master)
            os.close(slave)
            raise
        self._master: int | None = master
        self._slave: int | None = slave
        self._mark = (0, 0)  # (readable bytes, written bytes) at mark()

    @property
    def master_fd(self) -> int:
        """File descriptor of the master side (for poll/select)."""
        if self._master is None:
            raise ValueError(f"{self.name} pty is closed")
        return self._master

    @property
    def backlog_bytes(self) -> int:
        """Bytes waiting to be written."""
        return self._backlog_bytes - self._head_sent

    def write_message(self, data: bytes) -> None:
        """Queue one message and write as much of the backlog as the pty takes now."""
        if self._master is None or not data:
            return
        self.stats.messages += 1
        self._backlog.append(data)
        self._backlog_bytes += len(data)
        self._trim()
        self.flush()

    def flush(self) -> None:
        """Write the backlog until the kernel queue is full (never blocks)."""
        if self._master is None:
            return
        backlog = self._backlog
        while backlog:
            head = backlog[0]
            try:
                n = os.write(self._master, memoryview(head)[self._head_sent:])
            except BlockingIOError:
                return
            except OSError as exc:  # EIO: no slave (cannot happen while we hold it)
                if exc.errno != errno.EIO:
                    raise
                return
            self.stats.written_bytes += n
            self._head_sent += n
            if self._head_sent < len(head):
                return
            backlog.popleft()
            self._backlog_bytes -= len(head)
            self._head_sent = 0

    def readable_bytes(self) -> int:
        """Bytes a reader of the slave can read now (``FIONREAD``; 0 once closed)."""
        if self._slave is None:
            return 0
        try:
            raw = fcntl.ioctl(self._slave, termios.FIONREAD, b"\0\0\0\0")
        except OSError:
            return 0
        return int(struct.unpack("i", raw)[0])

    def mark(self) -> None:
        """Remember what is readable and written now, for :meth:`await_readable`."""
        self._mark = (self.readable_bytes(), self.stats.written_bytes)

    def await_readable(self, deadline_s: float) -> bool:
        """Wait until ``deadline_s`` (``time.monotonic``) for the bytes written since
        :meth:`mark` to be readable: readable bytes grown by as many, or to the line
        discipline's capacity (a reader that far behind is served in order anyway), or shrunk
        (a reader took some: it is awake). For a reader that does not read while it waits, as a
        lockstep client waits for its step; False (counted) at the deadline."""
        readable_at_mark, written_at_mark = self._mark
        written = self.stats.written_bytes - written_at_mark
        if written <= 0:
            return True
        target = min(readable_at_mark + written, LDISC_CAPACITY_BYTES)
        while True:
            readable = self.readable_bytes()
            if readable >= target or readable < readable_at_mark:
                return True
            left = deadline_s - time.monotonic()
            if left <= 0.0:
                self.stats.late_deliveries += 1
                return False
            if readable == 0 and self._slave is not None:  # woken when the first bytes land
                select.select([self._slave], [], [], min(left, _SETTLE_WAIT_S))
            else:
                time.sleep(_SETTLE_POLL_S)

    def _trim(self) -> None:
        backlog = self._backlog
        while self._backlog_bytes > self.max_backlog_bytes and len(backlog) > 1:
            if self._head_sent:  # keep the started message: drop the one after it
                victim = backlog[1]
                del backlog[1]
            else:
                victim = backlog.popleft()
            self._backlog_bytes -= len(victim)
            self.stats.dropped_messages += 1
            self.stats.dropped_bytes += len(victim)

    def read_input(self, max_bytes: int = 4096) -> bytes:
        """What the reader wrote to the port since the last call (b"" if nothing)."""
        if self._master is None:
            return b""
        try:
            data = os.read(self._master, max_bytes)
        except (BlockingIOError, OSError):
            return b""
        self.stats.read_bytes += len(data)
        return data

    def close(self) -> None:
        """Close both sides (the device node disappears); idempotent."""
        for fd in (self._master, self._slave):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master = self._slave = None
        self._backlog.clear()
        self._backlog_bytes = self._head_sent = 0
