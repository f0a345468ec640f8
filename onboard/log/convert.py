"""``.splog`` -> CSV (one header line of column names, one line per row, shortest exact floats:
``nan``, ``inf`` and ``-inf`` as Python writes them)."""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from onboard.log.reader import LogReader


@dataclass(frozen=True, slots=True)
class CsvReport:
    """What :func:`to_csv` wrote and what it found."""

    out: str
    rows: int
    columns: int
    blocks_ok: int
    torn_tail: bool
    damage: str | None


def to_csv(path: str | Path, out: str | Path | None = None) -> CsvReport:
    """Convert log ``path`` to CSV ``out`` (default: ``path`` with ``.csv``; ``"-"`` = stdout).
    The file appears whole or not at all (written to a temp name, then renamed); a torn tail is
    reported, not an error. Raises LogFormatError for an unreadable log."""
    reader = LogReader(path)
    target = Path(path).with_suffix(".csv") if out is None else out
    if str(target) == "-":
        _write_rows(reader, sys.stdout)
    else:
        target = Path(target)
        tmp = target.with_name(f".{target.name}.tmp")
        try:
            with tmp.open("w", encoding="utf-8", newline="") as handle:
                _write_rows(reader, handle)
            os.replace(tmp, target)
        finally:
            tmp.unlink(missing_ok=True)
    return CsvReport(
        str(target), reader.rows, len(reader.columns), reader.blocks_ok, reader.torn_tail,
        reader.damage,
    )


def _write_rows(reader: LogReader, handle: TextIO) -> None:
    handle.write(",".join(_quote(c.name) for c in reader.columns) + "\n")
    for block in reader.iter_blocks():
        handle.writelines(",".join(map(repr, row)) + "\n" for row in block.T.tolist())


def _quote(name: str) -> str:
    """A CSV field (RFC 4180 quoting when needed)."""
    if any(ch in name for ch in ',"\r\n'):
        return '"' + name.replace('"', '""') + '"'
    return name
