"""Parameter files: MAVProxy's ``param save`` layout, read and written; comparison.

Written: one ``"%-16.16s %s"`` line per parameter, sorted by name (MAVProxy ``mavparm.save``),
the value as ``%f`` when that is exact at REAL32 precision, else the shortest form that is.
Read: MAVProxy's ``NAME VALUE``, Mission Planner's ``NAME,VALUE`` and QGroundControl's
tab-separated ``sysid compid NAME VALUE type`` lines; ``#`` comments; ``0x`` hex values. A
name given twice keeps its last value, as MAVProxy does.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from ground.errors import InputError
from ground.mavlink.params_client import ID_CHARS, float32, same_value, shortest


def format_value(value: float) -> str:
    """``%f`` if it keeps the REAL32 value, else the shortest ``%g`` that does."""
    value = shortest(value)
    text = f"{value:f}"
    if not math.isfinite(value) or float32(float(text)) == float32(value):
        return text
    for digits in range(7, 18):
        text = f"{value:.{digits}g}"
        if float32(float(text)) == float32(value):
            return text
    return repr(value)


def write_params(path: str | Path, values: Mapping[str, float]) -> None:
    """Write ``values`` atomically (a crash leaves the old file or the new one)."""
    target = Path(path)
    body = "".join(f"{name:<16.16s} {format_value(v)}\n" for name, v in sorted(values.items()))
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent or ".")
    except OSError as exc:
        raise InputError(f"cannot write {path}: {exc.strerror}") from exc
    try:
        os.fchmod(fd, 0o644)
        with os.fdopen(fd, "w", encoding="ascii") as fh:
            fh.write(body)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise InputError(f"cannot write {path}: {exc.strerror}") from exc


def _number(text: str) -> float:
    try:
        return float(int(text, 16)) if text.lower().startswith(("0x", "-0x")) else float(text)
    except ValueError:
        raise ValueError(f"{text!r} is not a number") from None


def _fields(line: str) -> list[str]:
    if "\t" in line and len(line.split("\t")) == 5:  # QGroundControl: sysid compid NAME VALUE type
        return line.split("\t")[2:4]
    if "," in line:
        return [f.strip() for f in line.split(",")]
    return line.split()


def read_params(path: str | Path) -> dict[str, float]:
    """``{NAME: value}`` from a parameter file (InputError: missing file or a bad line)."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"parameter file {path} not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) else "not UTF-8 text"
        raise InputError(f"parameter file {path} cannot be read: {reason}") from exc
    values: dict[str, float] = {}
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        fields = _fields(line)
        if len(fields) != 2:
            raise InputError(f"{path} line {number}: expected 'NAME VALUE', got {raw.strip()!r}")
        name, value_text = fields[0].upper(), fields[1]
        if not 0 < len(name) <= ID_CHARS or not name.isascii():
            raise InputError(f"{path} line {number}: bad parameter name {fields[0]!r}")
        try:
            value = _number(value_text)
        except ValueError as exc:
            raise InputError(f"{path} line {number}: {exc}") from None
        if not math.isfinite(value):
            raise InputError(f"{path} line {number}: {name} value must be finite")
        values[name] = value
    return values


@dataclass(frozen=True, slots=True)
class ParamDiff:
    """File versus vehicle: values that differ, names the vehicle lacks, names the file lacks."""

    differ: tuple[tuple[str, float, float], ...]
    missing_on_vehicle: tuple[str, ...]
    not_in_file: tuple[str, ...]

    def as_dict(self) -> dict[str, object]:
        return {
            "differ": [{"name": n, "file": f, "vehicle": v} for n, f, v in self.differ],
            "missing_on_vehicle": list(self.missing_on_vehicle),
            "not_in_file": list(self.not_in_file),
        }


def diff(file_values: Mapping[str, float], vehicle_values: Mapping[str, float]) -> ParamDiff:
    """Compare at REAL32 precision (what the wire can tell apart)."""
    differ = tuple((n, file_values[n], vehicle_values[n]) for n in sorted(file_values)
                   if n in vehicle_values and not same_value(file_values[n], vehicle_values[n]))
    missing = tuple(sorted(n for n in file_values if n not in vehicle_values))
    extra = tuple(sorted(n for n in vehicle_values if n not in file_values))
    return ParamDiff(differ, missing, extra)
