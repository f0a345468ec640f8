"""Parameters: :class:`Param` declarations and the one :class:`ParamStore` they live in.

Parameters are declared next to the code they configure (``FAI_``, ``HSMC_``, ``EKF_``, ...),
registered into ONE store (built in the composition root) and served over the MAVLink parameter
protocol, where every value travels as REAL32. Values are held as Python floats (integer and enum
parameters hold whole numbers). ``set`` never raises for a bad value: it refuses it and says why.

Parameter files use MAVProxy's ``param save`` layout (pymavlink ``mavparm.py``): one
``"%-16.16s %f"`` line per parameter, sorted by name, ``#`` comments. A value that ``%f`` would
round is written with Python's shortest round-trip repr instead (``1e-07``), which MAVProxy's
``float()`` reads as well. ``load`` also reads Mission Planner's ``NAME,VALUE`` and
QGroundControl's tab-separated ``sysid compid NAME VALUE type`` lines, and ``0x`` hex values.
"""

from __future__ import annotations

import math
import numbers
import re
import struct
import threading
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import SupportsFloat

from onboard.support.errors import ConfigError
from onboard.support.fileio import write_atomically

NAME_MAX_CHARS = 16  # MAVLink param_id is char[16]
_NAME_RE = re.compile(r"[A-Z][A-Z0-9_]*")

Listener = Callable[[str, float], None]
Guard = Callable[["Param", float], str]


class UnknownParamError(ConfigError, KeyError):
    """A parameter name the store does not hold (a ``KeyError`` for mapping-style callers)."""

    def __str__(self) -> str:  # KeyError would quote the message
        return self.message


@dataclass(frozen=True, slots=True)
class Param:
    """One parameter: name (<= 16 chars of ``A-Z0-9_``, starts with a letter, no trailing ``_``),
    default and inclusive range ``[min, max]`` in SI ``units``, one-line ``doc``. ``integer``
    parameters (enums, counts) take whole numbers only; ``reboot_required`` ones take effect at
    the next start; ``structural`` ones swap the law a controller runs (``CTL_TYPE``, a variant)
    and a store's guard may refuse them (the vehicle does while armed). A bad declaration is a
    bug: ValueError at import time."""

    name: str
    default: float
    min: float
    max: float
    units: str
    doc: str
    integer: bool = False
    reboot_required: bool = False
    structural: bool = False

    def __post_init__(self) -> None:
        n = self.name
        if not (0 < len(n) <= NAME_MAX_CHARS and _NAME_RE.fullmatch(n) and not n.endswith("_")):
            raise ValueError(
                f"bad parameter name {n!r}: 1-{NAME_MAX_CHARS} chars of A-Z 0-9 _, starting with"
                " a letter, not ending with _"
            )
        for label in ("default", "min", "max"):
            value = getattr(self, label)
            if not isinstance(value, int | float) or not math.isfinite(value):
                raise ValueError(f"{n}: {label} must be a finite number, got {value!r}")
            if self.integer and value != int(value):
                raise ValueError(f"{n}: integer parameter with non-integer {label} {value!r}")
        if not self.min <= self.default <= self.max:
            raise ValueError(f"{n}: default {self.default} outside [{self.min}, {self.max}]")

    def check(self, value: SupportsFloat) -> str:
        """Why ``value`` is refused, or ``""`` when it is acceptable as is."""
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            return f"{self.name}: value must be a number, got {type(value).__name__}"
        value = float(value)
        if not math.isfinite(value):
            return f"{self.name}: value must be finite, got {value}"
        if not self.min <= value <= self.max:
            return f"{self.name}: {value:g} outside [{self.min:g}, {self.max:g}] {self.units}"
        if self.integer and value != int(value):
            return f"{self.name}: must be a whole number, got {value:g}"
        return ""


@dataclass(frozen=True, slots=True)
class SetResult:
    """Outcome of :meth:`ParamStore.set`: ``value`` is the value now in force (the old one when
    refused); ``reason`` says why it was refused, or notes a pending reboot."""

    accepted: bool
    value: float
    reason: str = ""
    reboot_required: bool = False


@dataclass(frozen=True, slots=True)
class LoadIssue:
    """A line of a parameter file that was not applied (unknown name or refused value)."""

    line: int
    name: str
    reason: str


@dataclass(frozen=True, slots=True)
class LoadReport:
    """What :meth:`ParamStore.load` did: names applied (valid, possibly unchanged), names whose
    value changed, unknown names and refused values (with their line numbers)."""

    path: str
    applied: tuple[str, ...]
    changed: tuple[str, ...]
    unknown: tuple[LoadIssue, ...]
    refused: tuple[LoadIssue, ...]

    @property
    def ok(self) -> bool:
        """True when every line was applied."""
        return not self.unknown and not self.refused

    def summary(self) -> str:
        """One line for a user."""
        text = (
            f"loaded {len(self.applied)} parameter(s) from {self.path} "
            f"({len(self.changed)} changed)"
        )
        if self.unknown:
            text += f"; unknown: {', '.join(i.name for i in self.unknown)}"
        if self.refused:
            text += f"; refused: {'; '.join(i.reason for i in self.refused)}"
        return text


@dataclass(frozen=True, slots=True)
class ParamDiff:
    """One difference: ``ours`` / ``theirs`` is None where the name is missing on that side."""

    name: str
    ours: float | None
    theirs: float | None


class ParamStore:
    """All parameters of one process, in a stable order (sorted by name: MAVLink param_index).

    Thread-safe: the MAVLink service and the loop may share it; listeners run in the caller's
    thread, inside the store's (re-entrant) lock, after the value is in force."""

    def __init__(self, params: Iterable[Param] = ()) -> None:
        self._lock = threading.RLock()
        self._params: dict[str, Param] = {}
        self._values: dict[str, float] = {}
        self._order: tuple[str, ...] = ()
        self._index: dict[str, int] = {}
        self._listeners: list[tuple[str, bool, Listener]] = []
        self._guards: list[Guard] = []
        self.register(params)

    # --- declaration ------------------------------------------------------------------------
    def register(self, params: Iterable[Param]) -> None:
        """Add ``params`` at their defaults; a name already registered (or repeated) is a
        ValueError and nothing is added."""
        params = list(params)
        with self._lock:
            seen: set[str] = set()
            for p in params:
                if p.name in self._params or p.name in seen:
                    raise ValueError(f"parameter {p.name} is registered twice")
                seen.add(p.name)
            for p in params:
                self._params[p.name] = p
                self._values[p.name] = float(p.default)
            self._order = tuple(sorted(self._params))
            self._index = {name: i for i, name in enumerate(self._order)}

    # --- access -----------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self._order)

    def __contains__(self, name: object) -> bool:
        return name in self._params

    def param(self, name: str) -> Param:
        """The declaration of ``name`` (UnknownParamError if none)."""
        try:
            return self._params[name]
        except KeyError:
            raise UnknownParamError(f"unknown parameter {name!r}") from None

    def get(self, name: str) -> float:
        """The value of ``name`` in force (UnknownParamError if none)."""
        try:
            return self._values[name]
        except KeyError:
            raise UnknownParamError(f"unknown parameter {name!r}") from None

    def names(self) -> tuple[str, ...]:
        """All names, sorted: the MAVLink ``param_index`` order (``param_count = len(store)``)."""
        return self._order

    def index(self, name: str) -> int:
        """Position of ``name`` in :meth:`names`."""
        try:
            return self._index[name]
        except KeyError:
            raise UnknownParamError(f"unknown parameter {name!r}") from None

    def items(self) -> list[tuple[Param, float]]:
        """``(declaration, value)`` pairs in :meth:`names` order."""
        with self._lock:
            return [(self._params[n], self._values[n]) for n in self._order]

    def as_dict(self) -> dict[str, float]:
        """``{name: value}`` in :meth:`names` order."""
        with self._lock:
            return {n: self._values[n] for n in self._order}

    # --- change -----------------------------------------------------------------------------
    def set(self, name: str, value: SupportsFloat) -> SetResult:
        """Set ``name`` to ``value`` unless it is unknown, non-finite, out of range or not whole
        for an integer parameter. A value beyond a bound by less than REAL32 rounding (what a
        GCS sends for the bound itself) is taken as the bound. Listeners hear only changes."""
        with self._lock:
            p = self._params.get(name)
            if p is None:
                return SetResult(False, math.nan, f"unknown parameter {name!r}")
            old = self._values[name]
            value = _snap_to_bounds(p, value)
            reason = p.check(value)
            if reason:
                return SetResult(False, old, reason)
            value = float(value)
            if value == old:
                return SetResult(True, old)
            for guard in self._guards:
                reason = guard(p, value)
                if reason:
                    return SetResult(False, old, reason)
            self._values[name] = value
            self._notify(name, value)
            if p.reboot_required:
                return SetResult(True, value, f"{name}: takes effect after a reboot", True)
            return SetResult(True, value)

    def reset_defaults(self) -> None:
        """Every parameter back to its default (listeners hear each change)."""
        with self._lock:
            for name in self._order:
                self.set(name, self._params[name].default)

    def add_guard(self, guard: Guard) -> None:
        """``guard(param, value)`` may refuse a valid change: it returns why, or ``""``."""
        with self._lock:
            self._guards.append(guard)

    def subscribe(self, key: str, callback: Listener) -> Callable[[], None]:
        """Call ``callback(name, value)`` after each change of parameter ``key``, or of every
        parameter starting with ``key`` when it ends with ``_`` or ``*`` (``"FAI_"``,
        ``"FAI_*"``; ``""`` or ``"*"`` = all). Returns a function that unsubscribes."""
        prefix = key.endswith(("_", "*")) or key == ""
        entry = (key.rstrip("*"), prefix, callback)
        with self._lock:
            self._listeners.append(entry)

        def unsubscribe() -> None:
            with self._lock:
                if entry in self._listeners:
                    self._listeners.remove(entry)

        return unsubscribe

    def _notify(self, name: str, value: float) -> None:
        """Run every matching listener; the first exception is re-raised after all ran."""
        error: BaseException | None = None
        for key, prefix, callback in list(self._listeners):
            if name.startswith(key) if prefix else name == key:
                try:
                    callback(name, value)
                except Exception as exc:  # a listener bug must not starve the others
                    error = error or exc
        if error is not None:
            raise error

    # --- files ------------------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        """Write every parameter to ``path`` atomically (temp file, fsync, rename) in MAVProxy's
        ``param save`` format; ConfigError if it cannot be written."""
        path = Path(path)
        text = "# SpherePilot parameters (MAVProxy format: NAME VALUE)\n" + "".join(
            f"{name:<16.16s} {format_value(value)}\n" for name, value in self.as_dict().items()
        )
        _write_atomic(path, text)

    def load(self, path: str | Path) -> LoadReport:
        """Apply the values of parameter file ``path``. Unknown names and refused values are
        reported, not fatal; an unreadable or malformed file raises ConfigError (naming the file
        and line) before anything is applied. A repeated name: the last line wins."""
        entries = read_param_file(path)
        applied: list[str] = []
        changed: list[str] = []
        unknown: list[LoadIssue] = []
        refused: list[LoadIssue] = []
        with self._lock:
            for line, name, value in entries:
                if name not in self._params:
                    unknown.append(LoadIssue(line, name, f"unknown parameter {name}"))
                    continue
                old = self._values[name]
                result = self.set(name, value)
                if not result.accepted:
                    refused.append(LoadIssue(line, name, f"line {line}: {result.reason}"))
                    continue
                if name not in applied:
                    applied.append(name)
                if result.value != old and name not in changed:
                    changed.append(name)
        return LoadReport(str(path), tuple(applied), tuple(changed), tuple(unknown), tuple(refused))

    def diff(self, other: ParamStore | Mapping[str, float] | str | Path) -> list[ParamDiff]:
        """Differences with another store, mapping or parameter file, sorted by name; values
        that round to the same REAL32 (the wire type) are equal."""
        if isinstance(other, ParamStore):
            theirs = other.as_dict()
        elif isinstance(other, str | Path):
            theirs = {name: value for _line, name, value in read_param_file(other)}
        else:
            theirs = dict(other)
        ours = self.as_dict()
        out = []
        for name in sorted(set(ours) | set(theirs)):
            a, b = ours.get(name), theirs.get(name)
            if a is None or b is None or not same_real32(a, b):
                out.append(ParamDiff(name, a, b))
        return out


# --- helpers (module-level, pure) ---------------------------------------------------------------
def format_value(value: float) -> str:
    """MAVProxy's ``%f`` where it is exact, else the shortest repr that reads back exactly."""
    text = f"{value:f}"
    return text if float(text) == value else repr(float(value))


def same_real32(a: float, b: float) -> bool:
    """True when ``a`` and ``b`` are equal or round to the same float32."""
    if a == b:
        return True
    try:
        return struct.pack("<f", a) == struct.pack("<f", b)
    except OverflowError:
        return False


def read_param_file(path: str | Path) -> list[tuple[int, str, float]]:
    """``(line number, name, value)`` of each entry of a MAVProxy / Mission Planner / QGC
    parameter file; ConfigError naming the file and line for anything it cannot parse."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read parameter file {path}: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"parameter file {path} is not UTF-8 text: {exc.reason}") from exc
    entries = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        tokens = line.replace(",", " ").split()
        if len(tokens) == 5:  # QGroundControl: sysid compid name value type
            tokens = tokens[2:4]
        if len(tokens) != 2:
            raise ConfigError(
                f"parameter file {path} line {number}: expected 'NAME VALUE', got {raw.strip()!r}"
            )
        name, value_text = tokens
        try:
            if value_text.lower().startswith("0x"):
                value = float(int(value_text[2:], 16))
            else:
                value = float(value_text)
        except ValueError:
            raise ConfigError(
                f"parameter file {path} line {number}: {name} value {value_text!r} is not a number"
            ) from None
        entries.append((number, name, value))
    return entries


def _snap_to_bounds(p: Param, value: SupportsFloat) -> SupportsFloat:
    """``value`` replaced by the bound it passes by less than REAL32 rounding."""
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        number = float(value)
        if number > p.max and same_real32(number, p.max):
            return p.max
        if number < p.min and same_real32(number, p.min):
            return p.min
    return value


def _write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` so that a crash leaves the old file or the new one, whole."""
    try:
        write_atomically(path, text)
    except OSError as exc:
        raise ConfigError(f"cannot write parameter file {path}: {exc.strerror or exc}") from exc
