"""Reading ``.splog`` files (the onboard log and the simulator's truth log) without ``onboard``.

The format is defined by ``onboard/log/format.py`` (the writer's side)::

    header = "SPLOG01\\n" | json_len u32 | json_crc32 u32 | json
    block  = "SPBK" | payload_len u32 | row_count u32 | crc32 u32 | payload (columns of float64)

The ground station may not import ``onboard`` (architecture rule 4), so this is a read-only
copy of the layout, kept honest by ``tests/unit/ground/test_splog.py``, which reads files the
onboard writer wrote. Like the onboard reader it keeps every valid block before the first
damage (a crash leaves a torn last block) and says what stopped it; a missing file, a file that
is not a log or a damaged header raises :class:`SplogError` with a one-line message.
"""

from __future__ import annotations

import json
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ground.runlog.errors import RunLogError

FILE_MAGIC = b"SPLOG01\n"
BLOCK_MAGIC = b"SPBK"
FORMAT_NAME = "spherepilot-log"
VERSION = 1
_PREFIX = struct.Struct("<8sII")
_BLOCK = struct.Struct("<4sIII")
_MAX_HEADER_BYTES = 1 << 20
_SAMPLE = np.dtype("<f8")


class SplogError(RunLogError):
    """The file cannot be read as a SpherePilot log (missing, not a log, damaged header)."""


@dataclass(frozen=True, slots=True)
class Splog:
    """A log's columns (``{name: float64 array}``), units, header ``meta`` and, if reading
    stopped before the end of the file, what was wrong there (``damage``)."""

    path: Path
    columns: dict[str, np.ndarray]
    units: dict[str, str]
    meta: dict[str, Any]
    damage: str | None

    @property
    def rows(self) -> int:
        """Rows read (every column has this many)."""
        return int(next(iter(self.columns.values())).size) if self.columns else 0


def _header(data: bytes, where: str) -> tuple[list[str], list[str], int, dict[str, Any], int]:
    """(names, units, rows_per_block, meta, header size)."""
    if len(data) < _PREFIX.size:
        raise SplogError(f"{where}: not a SpherePilot log (too short for a header)")
    magic, length, crc = _PREFIX.unpack_from(data)
    if magic != FILE_MAGIC:
        raise SplogError(f"{where}: not a SpherePilot log (no SPLOG01 header)")
    text = data[_PREFIX.size:_PREFIX.size + length]
    if length > _MAX_HEADER_BYTES or len(text) != length:
        raise SplogError(f"{where}: log header truncated or damaged")
    if zlib.crc32(text) != crc:
        raise SplogError(f"{where}: damaged log header (CRC mismatch)")
    try:
        doc = json.loads(text.decode("utf-8"))
        if doc.get("format") != FORMAT_NAME:
            raise ValueError(f"format {doc.get('format')!r}")
        if doc.get("version") != VERSION:
            raise SplogError(f"{where}: log format version {doc.get('version')!r} is not "
                             f"supported (this reader knows {VERSION}); upgrade spherepilot")
        names = [str(c["name"]) for c in doc["columns"]]
        units = [str(c["unit"]) for c in doc["columns"]]
        rows = doc["rows_per_block"]
        if not names or len(set(names)) != len(names) or not isinstance(rows, int) or rows < 1:
            raise ValueError("bad columns or rows_per_block")
        meta = dict(doc.get("meta") or {})
    except SplogError:
        raise
    except (ValueError, TypeError, KeyError, AttributeError) as exc:
        raise SplogError(f"{where}: invalid log header ({exc})") from None
    return names, units, rows, meta, _PREFIX.size + length


def read_splog(path: str | Path) -> Splog:
    """Every column of every valid block of ``path`` (SplogError if nothing is readable)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise SplogError(f"cannot read log {path}: {exc.strerror or exc}") from None
    names, units, max_rows, meta, offset = _header(data, str(path))
    n = len(names)
    chunks: list[np.ndarray] = []
    damage: str | None = None
    while offset < len(data):
        head = data[offset:offset + _BLOCK.size]
        if len(head) < _BLOCK.size:
            damage = f"truncated block header at byte {offset}"
            break
        magic, length, rows, crc = _BLOCK.unpack(head)
        if magic != BLOCK_MAGIC or not 1 <= rows <= max_rows or length != rows * n * 8:
            damage = f"damaged block header at byte {offset}"
            break
        payload = data[offset + _BLOCK.size:offset + _BLOCK.size + length]
        if len(payload) != length:
            damage = f"truncated block at byte {offset} ({len(payload)} of {length} bytes)"
            break
        if zlib.crc32(payload, zlib.crc32(struct.pack("<II", length, rows))) != crc:
            damage = f"CRC mismatch in block at byte {offset}"
            break
        chunks.append(np.frombuffer(payload, dtype=_SAMPLE).reshape(n, rows).astype(float))
        offset += _BLOCK.size + length
    table = np.concatenate(chunks, axis=1) if chunks else np.empty((n, 0))
    return Splog(path, {name: table[i] for i, name in enumerate(names)},
                 dict(zip(names, units, strict=True)), meta, damage)
