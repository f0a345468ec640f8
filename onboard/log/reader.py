""":class:`LogReader`: reads a ``.splog`` file, stopping at the first damaged block.

A crash mid-write leaves a torn last block; a damaged disk may corrupt any byte. The reader
returns every complete, CRC-valid block before the first damage and reports the rest
(``torn_tail``, ``damage``) instead of raising; only a missing file or a damaged header (nothing
readable) raises :class:`~onboard.log.format.LogFormatError`. Reads are bounded by the file
size and ``rows_per_block``, never by a length field read from the file.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from onboard.log.format import (
    BLOCK_HEADER,
    BLOCK_MAGIC,
    HEADER_PREFIX,
    MAX_HEADER_JSON_BYTES,
    SAMPLE,
    Column,
    LogFormatError,
    block_crc,
    decode_header,
)


class LogReader:
    """A ``.splog`` file opened for reading; ``columns`` and ``meta`` come from its header."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            with self.path.open("rb") as f:
                head = f.read(HEADER_PREFIX.size + MAX_HEADER_JSON_BYTES)
                self._size = os.fstat(f.fileno()).st_size
        except OSError as exc:
            raise LogFormatError(f"cannot read log {self.path}: {exc.strerror or exc}") from exc
        doc, self._data_start = decode_header(head, str(self.path))
        self.columns: tuple[Column, ...] = doc["columns"]
        self.rows_per_block: int = doc["rows_per_block"]
        self.meta: dict[str, Any] = dict(doc.get("meta") or {})
        self._scanned = False
        self._blocks_ok = 0
        self._rows = 0
        self._damage: str | None = None
        self._good_bytes = self._data_start

    # --- reading ----------------------------------------------------------------------------
    def iter_blocks(self) -> Iterator[np.ndarray]:
        """Each valid block as a ``(n_columns, row_count)`` float64 array, in file order; stops
        at the first damage (then ``torn_tail`` is True). Memory: one block at a time."""
        blocks = rows = 0
        offset = self._data_start
        damage: str | None = None
        n = len(self.columns)
        try:
            with self.path.open("rb") as f:
                f.seek(offset)
                while True:
                    block, damage = _read_block(f, offset, self._size, n, self.rows_per_block)
                    if block is None:
                        break
                    blocks += 1
                    rows += block.shape[1]
                    offset = f.tell()
                    yield block
        except OSError as exc:
            damage = f"read error at byte {offset}: {exc.strerror or exc}"
        self._blocks_ok, self._rows, self._damage, self._good_bytes = blocks, rows, damage, offset
        self._scanned = True

    def read(self) -> dict[str, np.ndarray]:
        """Every column of every valid block, ``{name: float64 array}`` in schema order."""
        chunks = list(self.iter_blocks())
        data = np.concatenate(chunks, axis=1) if chunks else np.empty((len(self.columns), 0))
        return {c.name: data[i] for i, c in enumerate(self.columns)}

    # --- report (a validating scan runs on first use if nothing was read yet) ---------------
    @property
    def blocks_ok(self) -> int:
        """Complete, valid blocks before the first damage."""
        self._scan()
        return self._blocks_ok

    @property
    def rows(self) -> int:
        """Rows in those blocks."""
        self._scan()
        return self._rows

    @property
    def torn_tail(self) -> bool:
        """True when bytes after the last valid block could not be read as a block."""
        self._scan()
        return self._damage is not None

    @property
    def damage(self) -> str | None:
        """What was wrong where reading stopped (None for a clean file)."""
        self._scan()
        return self._damage

    @property
    def good_bytes(self) -> int:
        """File offset just after the last valid block (the length a repair would keep)."""
        self._scan()
        return self._good_bytes

    @property
    def units(self) -> dict[str, str]:
        """``{column name: unit}``."""
        return {c.name: c.unit for c in self.columns}

    def _scan(self) -> None:
        if not self._scanned:
            for _block in self.iter_blocks():
                pass


def _read_block(
    f: BinaryIO, offset: int, size: int, n_columns: int, max_rows: int
) -> tuple[np.ndarray | None, str | None]:
    """``(block, None)``, ``(None, None)`` at a clean end, or ``(None, what is wrong)``."""
    head = f.read(BLOCK_HEADER.size)
    if not head:
        return None, None
    if len(head) < BLOCK_HEADER.size:
        return None, f"truncated block header at byte {offset} ({len(head)} bytes)"
    magic, length, rows, crc = BLOCK_HEADER.unpack(head)
    if magic != BLOCK_MAGIC:
        return None, f"no block marker at byte {offset}"
    if not 1 <= rows <= max_rows or length != rows * n_columns * SAMPLE.itemsize:
        return None, f"damaged block header at byte {offset} ({rows} rows, {length} bytes)"
    if offset + BLOCK_HEADER.size + length > size:
        have = size - offset - BLOCK_HEADER.size
        return None, f"truncated block at byte {offset} ({have} of {length} bytes)"
    payload = f.read(length)
    if len(payload) != length:
        return None, f"truncated block at byte {offset} ({len(payload)} of {length} bytes)"
    if block_crc(length, rows, payload) != crc:
        return None, f"CRC mismatch in block at byte {offset}"
    return np.frombuffer(payload, dtype=SAMPLE).reshape(n_columns, rows).astype(float), None
