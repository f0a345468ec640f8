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
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import tty
from collections import deque
from dataclasses import dataclass


@dataclass(slots=True)
class PtyStats:
    """Byte and message counters of one port."""

    messages: int = 0
    written_bytes: int = 0
    dropped_messages: int = 0
    dropped_bytes: int = 0
    read_bytes: int = 0  # bytes the reader wrote to us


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
