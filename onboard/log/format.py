"""The ``.splog`` onboard log format: a self-describing header, then CRC-checked columnar blocks.

All integers are little-endian uint32, all samples little-endian IEEE float64::

    file    = header block*
    header  = "SPLOG01\\n" (8 bytes) | json_len u32 | json_crc32 u32 | json (UTF-8, json_len bytes)
    block   = "SPBK" (4 bytes) | payload_len u32 | row_count u32 | crc32 u32 | payload
    payload = column 0 (row_count float64) | column 1 | ... | column n-1     (schema order)

``json`` = ``{"format": "spherepilot-log", "version": 1, "columns": [{"name", "unit"}, ...],
"rows_per_block": N, "meta": {...}}``. A block's ``crc32`` covers ``payload_len``, ``row_count``
and the payload (zlib CRC-32, chained), so a flipped bit anywhere in a block (its magic aside,
which is checked by value) is detected; ``payload_len`` must equal ``row_count * n * 8`` and
``row_count`` lies in ``1..rows_per_block``, so a damaged length never makes a reader allocate or
seek beyond the file. The writer emits each block with one ``write`` call: a crash leaves whole
blocks and at most one torn block at the end.
"""

from __future__ import annotations

import json
import struct
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from onboard.support.errors import SpherePilotError

FILE_MAGIC = b"SPLOG01\n"
BLOCK_MAGIC = b"SPBK"
FORMAT_NAME = "spherepilot-log"
VERSION = 1
HEADER_PREFIX = struct.Struct("<8sII")  # magic, json_len, json_crc32
BLOCK_HEADER = struct.Struct("<4sIII")  # magic, payload_len, row_count, crc32
MAX_HEADER_JSON_BYTES = 1 << 20
MAX_PAYLOAD_BYTES = (1 << 32) - 1
SAMPLE = np.dtype("<f8")


class LogFormatError(SpherePilotError):
    """The file is not a readable SpherePilot log (missing, not a log, damaged header)."""


@dataclass(frozen=True, slots=True)
class Column:
    """One float64 column: ``name`` (unique, non-empty) and its SI ``unit`` ("" if none)."""

    name: str
    unit: str


def make_columns(columns: Sequence[tuple[str, str]] | Sequence[Column]) -> tuple[Column, ...]:
    """Validated schema: at least one column, unique non-empty string names (ValueError)."""
    out = tuple(c if isinstance(c, Column) else Column(*c) for c in columns)
    if not out:
        raise ValueError("a log needs at least one column")
    for c in out:
        if not isinstance(c.name, str) or not c.name or not isinstance(c.unit, str):
            raise ValueError(f"bad column {c!r}: name must be a non-empty string, unit a string")
    names = [c.name for c in out]
    if len(set(names)) != len(names):
        dupes = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"duplicate column name(s): {', '.join(dupes)}")
    return out


def encode_header(
    columns: Sequence[Column], rows_per_block: int, meta: Mapping[str, Any]
) -> bytes:
    """The file header bytes (schema as JSON with its CRC)."""
    doc = {
        "format": FORMAT_NAME,
        "version": VERSION,
        "columns": [{"name": c.name, "unit": c.unit} for c in columns],
        "rows_per_block": rows_per_block,
        "meta": dict(meta),
    }
    text = json.dumps(doc, separators=(",", ":"), allow_nan=False).encode("utf-8")
    if len(text) > MAX_HEADER_JSON_BYTES:
        raise ValueError(f"log header too large ({len(text)} bytes > {MAX_HEADER_JSON_BYTES})")
    return HEADER_PREFIX.pack(FILE_MAGIC, len(text), zlib.crc32(text)) + text


def decode_header(data: bytes, where: str) -> tuple[dict[str, Any], int]:
    """``(header document, header size in bytes)`` from the start of a file; LogFormatError
    naming ``where`` for anything wrong."""
    if len(data) < HEADER_PREFIX.size:
        raise LogFormatError(f"{where}: not a SpherePilot log (too short for a header)")
    magic, length, crc = HEADER_PREFIX.unpack_from(data)
    if magic != FILE_MAGIC:
        raise LogFormatError(f"{where}: not a SpherePilot log (bad magic {magic[:8]!r})")
    if length > MAX_HEADER_JSON_BYTES:
        raise LogFormatError(f"{where}: damaged log header (claims {length} bytes)")
    end = HEADER_PREFIX.size + length
    text = data[HEADER_PREFIX.size : end]
    if len(text) != length:
        raise LogFormatError(f"{where}: log header truncated ({len(text)} of {length} bytes)")
    if zlib.crc32(text) != crc:
        raise LogFormatError(f"{where}: damaged log header (CRC mismatch)")
    try:
        doc = json.loads(text.decode("utf-8"))
        if doc.get("format") != FORMAT_NAME:
            raise ValueError(f"format {doc.get('format')!r}")
        if doc.get("version") != VERSION:
            raise LogFormatError(
                f"{where}: log format version {doc.get('version')!r} is not supported "
                f"(this reader knows {VERSION}); upgrade spherepilot"
            )
        doc["columns"] = make_columns([(c["name"], c["unit"]) for c in doc["columns"]])
        rows = doc["rows_per_block"]
        if not isinstance(rows, int) or rows < 1:
            raise ValueError(f"rows_per_block {rows!r}")
    except LogFormatError:
        raise
    except (ValueError, TypeError, KeyError, AttributeError) as exc:
        raise LogFormatError(f"{where}: invalid log header ({exc})") from None
    return doc, end


def encode_block(rows: np.ndarray) -> bytes:
    """One block from a row-major ``(row_count, n_columns)`` float64 array."""
    payload = np.ascontiguousarray(rows.T, dtype=SAMPLE).tobytes()
    counts = struct.pack("<II", len(payload), rows.shape[0])
    crc = zlib.crc32(payload, zlib.crc32(counts))
    return BLOCK_MAGIC + counts + struct.pack("<I", crc) + payload


def block_crc(payload_len: int, row_count: int, payload: bytes) -> int:
    """The CRC a block with these fields must carry."""
    return zlib.crc32(payload, zlib.crc32(struct.pack("<II", payload_len, row_count)))
