"""A serial port read by one thread: the common part of the IMU and RTK readers.

The port is a pyserial port (``serial.Serial`` or anything :func:`serial.serial_for_url`
returns) opened with a read timeout; the reader thread reads whatever has arrived, stamps it
with the injected clock and hands it to the subclass's :meth:`SerialReader._on_bytes` under the
reader's lock. Read errors (device unplugged, pty closed) are counted, never raised; the thread
retries after a short pause until :meth:`SerialReader.close`.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import threading
import time
from collections.abc import Callable
from types import TracebackType
from typing import Protocol, Self

import serial

from onboard.support.errors import DeviceError

LOG = logging.getLogger(__name__)

DEFAULT_READ_TIMEOUT_S = 0.05  # also bounds close() latency
ERROR_BACKOFF_S = 0.1
MAX_READ_BYTES = 65536


class SerialPort(Protocol):
    """The part of a pyserial port the readers use."""

    @property
    def in_waiting(self) -> int: ...

    def read(self, size: int = 1) -> bytes: ...

    def write(self, data: bytes) -> int | None: ...

    def close(self) -> None: ...


def open_serial(port: str, baud: int, label: str,
                timeout_s: float = DEFAULT_READ_TIMEOUT_S) -> serial.SerialBase:
    """Open ``port`` (a device path or a pyserial URL) at ``baud``, exclusively (an advisory
    lock, as pyserial's ``exclusive=True``: a second reader of the same port, e.g. ``probe``
    beside ``run``, would steal bytes from the first); raise :class:`DeviceError`
    ``"<label> serial port <port> cannot be opened: <reason>; ..."`` when it cannot be."""
    try:
        return serial.serial_for_url(port, baudrate=baud, timeout=timeout_s, exclusive=True)
    except (serial.SerialException, OSError, ValueError) as exc:
        code = getattr(exc, "errno", None)
        reason = os.strerror(code) if isinstance(code, int) and code > 0 else str(exc)
        hint = "check the cable and the configured port"
        if code == errno.EACCES:
            hint = "add this user to the 'dialout' group or fix the device permissions"
        elif code in (errno.EAGAIN, errno.EWOULDBLOCK):
            reason = "held by another process"
            hint = "stop it first (spherepilot-onboard run? fuser " + port + ")"
        raise DeviceError(f"{label} serial port {port} cannot be opened: {reason}; {hint}") \
            from exc


class SerialReader:
    """Base class: a reader thread over ``port``; subclasses implement :meth:`_on_bytes`.

    ``label`` names the device in errors and thread names; ``name`` is the port's path.
    """

    def __init__(self, port: SerialPort, *, name: str, label: str,
                 time_fn: Callable[[], float] = time.monotonic) -> None:
        self.port = port
        self.name = name
        self.label = label
        self._time = time_fn
        self._lock = threading.Condition()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._read_errors = 0
        self._bytes = 0
        self._last_error: str | None = None

    def start(self) -> Self:
        """Start the reader thread (idempotent)."""
        if self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, daemon=True,
                                            name=f"{self.label} {self.name}")
            self._thread.start()
        return self

    def close(self, timeout_s: float = 2.0) -> None:
        """Stop the thread and close the port (idempotent)."""
        self._stop.set()
        cancel = getattr(self.port, "cancel_read", None)
        if cancel is not None:
            with contextlib.suppress(Exception):
                cancel()
        thread, self._thread = self._thread, None
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout_s)
        with contextlib.suppress(Exception):
            self.port.close()
        with self._lock:
            self._lock.notify_all()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def fileno(self) -> int:
        """The port's descriptor, for the loop's poller (AttributeError / OSError: none)."""
        fileno = getattr(self.port, "fileno", None)
        if fileno is None:
            raise AttributeError(f"{self.label} port {self.name} has no file descriptor")
        return int(fileno())

    def read_ready(self) -> bool:
        """Read what has arrived without blocking and handle it (the loop's poller calls it
        when the descriptor is readable); False (counted) when the read fails or the
        descriptor is readable with nothing to read (device gone, pty closed)."""
        try:
            if getattr(self.port, "timeout", 0) != 0:
                # pyserial's read(n) waits up to the port timeout for all n bytes, and a pty's
                # in_waiting may promise more than one read returns (126-130 ms ticks seen):
                # timeout 0 is its non-blocking mode, read() returns what is there
                self.port.timeout = 0  # type: ignore[attr-defined]
            data = self.port.read(MAX_READ_BYTES)
        except Exception as exc:  # noqa: BLE001 - pyserial raises many kinds; never die
            self._count_error(f"read failed: {exc}")
            return False
        if not data:
            self._count_error("readable but no data (device closed?)")
            return False
        now = self._time()
        with self._lock:
            self._bytes += len(data)
            self._on_bytes(data, now)
        return True

    def _count_error(self, text: str) -> None:
        with self._lock:
            self._read_errors += 1
            self._last_error = text
            first = self._read_errors == 1
        LOG.log(logging.WARNING if first else logging.DEBUG, "%s %s: %s", self.label,
                self.name, text)

    def _run(self) -> None:
        port = self.port
        while not self._stop.is_set():
            try:
                waiting = port.in_waiting
                data = port.read(min(waiting, MAX_READ_BYTES) if waiting > 0 else 1)
                if data and waiting == 0 and (more := port.in_waiting) > 0:
                    data += port.read(min(more, MAX_READ_BYTES))
            except Exception as exc:  # noqa: BLE001 - pyserial raises many kinds; never die
                if self._stop.is_set():
                    break
                with self._lock:
                    self._read_errors += 1
                    self._last_error = f"read failed: {exc}"
                    first = self._read_errors == 1
                LOG.log(logging.WARNING if first else logging.DEBUG,
                        "%s %s: read failed: %s", self.label, self.name, exc)
                self._stop.wait(ERROR_BACKOFF_S)
                continue
            if data:
                now = self._time()
                with self._lock:
                    self._bytes += len(data)
                    self._on_bytes(data, now)

    def _on_bytes(self, data: bytes, now_s: float) -> None:
        """Consume bytes received at ``now_s`` (called with the lock held)."""
        raise NotImplementedError
