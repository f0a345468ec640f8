""":class:`LogWriter`: cheap per-tick appends into a preallocated block, blocks written whole.

``append`` copies one row into a row-major numpy buffer (about a microsecond). A block is handed
off when it holds ``rows_per_block`` rows or its first row is ``flush_interval_s`` old (checked
on ``append``: the loop appends every tick). With ``background=True`` (the default) a writer
thread encodes, writes and (with ``fsync=True``) fsyncs the block, so the control loop never
waits for the disk, as ArduPilot's and PX4's loggers do; at most ``max_pending_blocks`` blocks
wait for it (memory stays bounded). When the disk falls further behind, ``on_full="drop"`` (for
a real-time loop) drops whole blocks and counts them in ``dropped_rows`` rather than stall the
loop; ``on_full="wait"`` (lockstep simulation, desk runs, tools: faster than real time, no
deadline) waits for the writer instead. I/O errors never raise from ``append``; they are kept
and raised by ``flush``/``close``.
"""

from __future__ import annotations

import os
import queue
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

import numpy as np

from onboard.log.format import (
    MAX_PAYLOAD_BYTES,
    Column,
    LogFormatError,
    encode_block,
    encode_header,
    make_columns,
)
from onboard.support.fileio import fsync_dir

_STOP = None


class LogWriter:
    """Writes a ``.splog`` file (format in :mod:`onboard.log.format`); a context manager."""

    def __init__(
        self,
        path: str | Path,
        columns: Sequence[tuple[str, str]] | Sequence[Column],
        *,
        rows_per_block: int = 250,
        flush_interval_s: float = 0.5,
        fsync: bool = False,
        background: bool = True,
        max_pending_blocks: int = 8,
        on_full: Literal["drop", "wait"] = "drop",
        meta: Mapping[str, Any] | None = None,
        overwrite: bool = False,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.path = Path(path)
        self.columns = make_columns(columns)
        n = len(self.columns)
        if rows_per_block < 1 or rows_per_block * n * 8 > MAX_PAYLOAD_BYTES:
            raise ValueError(f"rows_per_block must be in 1..{MAX_PAYLOAD_BYTES // (8 * n)}")
        if not flush_interval_s > 0.0 or max_pending_blocks < 1:
            raise ValueError("flush_interval_s must be > 0 and max_pending_blocks >= 1")
        if on_full not in ("drop", "wait"):
            raise ValueError(f"on_full must be 'drop' or 'wait', got {on_full!r}")
        self._wait_when_full = on_full == "wait"
        self._ncols, self._rows, self._interval = n, rows_per_block, flush_interval_s
        self._fsync, self._clock = fsync, clock
        header = encode_header(self.columns, rows_per_block, meta or {})
        try:
            self._fd = os.open(
                self.path,
                os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if overwrite else os.O_EXCL),
                0o644,
            )
        except OSError as exc:
            raise LogFormatError(f"cannot create log {self.path}: {exc.strerror or exc}") from exc
        self._closed = False
        self._error: OSError | None = None
        self.rows_written = 0
        self.blocks_written = 0
        self._dropped_full = 0  # counted by the appending thread
        self._dropped_io = 0  # counted by the writer
        if not self._write(header):
            os.close(self._fd)
            self._closed = True
            self._raise_error()
        if fsync:  # the new directory entry must survive a power cut too
            fsync_dir(self.path.parent)
        self._n = 0
        self._t0 = 0.0
        pool = max_pending_blocks + 1 if background else 1
        self._free: queue.SimpleQueue[np.ndarray] = queue.SimpleQueue()
        for _ in range(pool - 1):
            self._free.put(np.empty((rows_per_block, n)))
        self._buf = np.empty((rows_per_block, n))
        self._pending: queue.Queue[tuple[np.ndarray, int] | None] | None = None
        self._thread: threading.Thread | None = None
        if background:
            self._pending = queue.Queue()
            self._thread = threading.Thread(
                target=self._run, name=f"log-writer {self.path.name}", daemon=True
            )
            self._thread.start()

    # --- the hot path -----------------------------------------------------------------------
    def append(self, row: Sequence[float] | np.ndarray) -> None:
        """Add one row (one float per column, in schema order); ValueError on a wrong length."""
        if self._closed:
            raise ValueError(f"log {self.path} is closed")
        if len(row) != self._ncols:
            raise ValueError(f"row has {len(row)} values, the log has {self._ncols} columns")
        n = self._n
        self._buf[n] = row
        if n == 0:
            self._t0 = self._clock()
        self._n = n = n + 1
        if n == self._rows or self._clock() - self._t0 >= self._interval:
            self._hand_off()

    # --- blocks -----------------------------------------------------------------------------
    def flush(self) -> None:
        """Write the rows appended so far (a short block) and wait until every block is on
        disk (fsynced when ``fsync``); raises the first I/O error the writer met."""
        if self._closed:
            return
        if self._n:
            self._hand_off()
        if self._pending is not None:
            self._pending.join()
        self._raise_error()

    def close(self) -> None:
        """Flush, stop the writer thread and close the file (idempotent)."""
        if self._closed:
            return
        try:
            self.flush()
        finally:
            self._closed = True
            if self._pending is not None and self._thread is not None:
                self._pending.put(_STOP)
                self._thread.join()
            os.close(self._fd)
        self._raise_error()

    @property
    def dropped_rows(self) -> int:
        """Rows lost because the disk fell behind or failed (0 in a healthy run)."""
        return self._dropped_full + self._dropped_io

    @property
    def error(self) -> OSError | None:
        """The first I/O error met (later blocks were dropped), or None."""
        return self._error

    def __enter__(self) -> LogWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # --- internals --------------------------------------------------------------------------
    def _hand_off(self) -> None:
        buf, n = self._buf, self._n
        self._n = 0
        if self._pending is None:
            self._write_block(buf, n)
            return
        try:
            fresh = self._free.get(block=self._wait_when_full)
        except queue.Empty:  # the disk is max_pending_blocks behind: drop, never stall
            self._dropped_full += n
            return
        self._pending.put((buf, n))
        self._buf = fresh

    def _run(self) -> None:
        assert self._pending is not None
        while True:
            item = self._pending.get()
            try:
                if item is _STOP:
                    return
                buf, n = item
                self._write_block(buf, n)
                self._free.put(buf)
            finally:
                self._pending.task_done()

    def _write_block(self, buf: np.ndarray, n: int) -> None:
        if self._error is None and self._write(encode_block(buf[:n])):
            self.rows_written += n
            self.blocks_written += 1
        else:
            self._dropped_io += n

    def _write(self, data: bytes) -> bool:
        """One ``write`` call (a block is never interleaved); False after an I/O error."""
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(self._fd, view) :]
            if self._fsync:
                os.fsync(self._fd)
        except OSError as exc:
            self._error = self._error or exc
            return False
        return True

    def _raise_error(self) -> None:
        if self._error is not None:
            raise LogFormatError(
                f"cannot write log {self.path}: {self._error.strerror or self._error}"
            )
