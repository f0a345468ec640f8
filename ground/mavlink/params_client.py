"""The MAVLink parameter protocol, client side: fetch all, read one, set one with echo check.

- ``fetch_all``: PARAM_REQUEST_LIST, then every index the listing missed is asked again with
  PARAM_REQUEST_READ (by index) once the PARAM_VALUEs pause for ``gap_s``; it gives up after
  ``timeout_s`` without progress. (A vehicle that never answered gets the list request again.)
- ``get``: PARAM_REQUEST_READ by name (``param_index`` -1), re-sent every ``retry_s``.
- ``set``: PARAM_SET with the type the vehicle reported (REAL32 when unknown), re-sent until
  the PARAM_VALUE echo comes; an echo with another value is a refusal, and the vehicle's
  STATUSTEXT says why (``PARAM_SET refused: ...``).

Ids are char[16]: a 16-character name travels without NUL. Values travel as float (C cast, as
ArduPilot and SpherePilot do); MAVLink carries neither units nor ranges.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ground.errors import InputError, NoReplyError, RefusedError
from ground.mavlink.link import Link
from ground.mavlink.mavtypes import Message, enum_name

ID_CHARS = 16
REAL32 = mavlink2.MAV_PARAM_TYPE_REAL32
GAP_S = 0.5
RETRY_S = 1.0
READ_BATCH = 20  # PARAM_REQUEST_READs sent per round for missing indexes
_INDEX_UNKNOWN = 0xFFFF  # param_index of an unsolicited PARAM_VALUE (ArduPilot: 65535)


def check_name(name: str) -> str:
    """``name`` as a param_id (1-16 printable ASCII characters, no spaces), else InputError."""
    if not 0 < len(name) <= ID_CHARS or not name.isascii() or not name.isprintable() or (
            " " in name):
        raise InputError(f"bad parameter name {name!r}: 1-{ID_CHARS} ASCII characters")
    return name


def float32(value: float) -> float:
    """``value`` as REAL32 carries it (non-finite and out-of-range values stay as they are)."""
    try:
        return float(struct.unpack("<f", struct.pack("<f", value))[0])
    except OverflowError:
        return value


def shortest(value: float) -> float:
    """The shortest decimal that is the same REAL32 (0.697, not 0.6970000267028809)."""
    if not math.isfinite(value):
        return value
    target = float32(value)
    for digits in range(1, 18):
        candidate = float(f"{value:.{digits}g}")
        if float32(candidate) == target:
            return candidate
    return value


def same_value(a: float, b: float) -> bool:
    """Whether two values are the same parameter value once sent as REAL32."""
    fa, fb = float32(a), float32(b)
    return fa == fb or math.isclose(fa, fb, rel_tol=1e-6, abs_tol=1e-9)


@dataclass(frozen=True, slots=True)
class ParamValue:
    """One PARAM_VALUE: ``index`` -1 when the vehicle did not say."""

    name: str
    value: float
    type: int
    index: int
    count: int

    @property
    def type_name(self) -> str:
        return enum_name("MAV_PARAM_TYPE", self.type, "MAV_PARAM_TYPE_")


def _param_value(msg: Message) -> ParamValue:
    index = int(msg.param_index)
    return ParamValue(str(msg.param_id)[:ID_CHARS], float(msg.param_value), int(msg.param_type),
                      -1 if index in (-1, _INDEX_UNKNOWN) else index, int(msg.param_count))


class ParamClient:
    """Parameter operations on ``link``'s vehicle; remembers the types it has seen."""

    def __init__(self, link: Link, *, timeout_s: float | None = None, gap_s: float = GAP_S,
                 retry_s: float = RETRY_S) -> None:
        self._link = link
        self._timeout_s = link.options.timeout_s if timeout_s is None else timeout_s
        self._gap_s = gap_s
        self._retry_s = retry_s
        self._types: dict[str, int] = {}

    def _is_value(self, msg: Message) -> bool:
        return msg.get_type() == "PARAM_VALUE" and self._link.from_vehicle(msg)

    def _take(self, msg: Message) -> ParamValue:
        value = _param_value(msg)
        self._types[value.name] = value.type
        return value

    # --- fetch all ---------------------------------------------------------------------------
    def fetch_all(self, progress: Callable[[int, int], None] | None = None
                  ) -> dict[str, ParamValue]:
        """Every parameter, by index order (NoReplyError when some stay missing)."""
        v = self._link.vehicle
        by_index: dict[int, ParamValue] = {}
        extra: dict[str, ParamValue] = {}
        count: int | None = None
        self._link.send(mavlink2.MAVLink_param_request_list_message(v.sysid, v.compid))
        progress_at = time.monotonic()
        while count is None or len(by_index) < count:
            msg = self._link.wait_for(self._is_value, self._gap_s)
            now = time.monotonic()
            if msg is not None:
                value = self._take(msg)
                count = value.count
                if 0 <= value.index < count:
                    if value.index not in by_index:
                        progress_at = now
                        if progress is not None:
                            progress(len(by_index) + 1, count)
                    by_index[value.index] = value
                else:
                    extra[value.name] = value
                continue
            if now - progress_at > self._timeout_s:
                raise NoReplyError(self._incomplete(by_index, count))
            if count is None:
                self._link.send(mavlink2.MAVLink_param_request_list_message(v.sysid, v.compid))
                continue
            missing = [i for i in range(count) if i not in by_index][:READ_BATCH]
            for index in missing:
                self._link.send(mavlink2.MAVLink_param_request_read_message(
                    v.sysid, v.compid, b"", index))
        values = {p.name: p for _i, p in sorted(by_index.items())}
        for name, p in extra.items():
            values.setdefault(name, p)
        return values

    def _incomplete(self, by_index: dict[int, ParamValue], count: int | None) -> str:
        if count is None:
            return f"no PARAM_VALUE from vehicle {self._link.vehicle.sysid} within " \
                   f"{self._timeout_s:g} s (parameter list request unanswered)"
        missing = [i for i in range(count) if i not in by_index]
        shown = ", ".join(str(i) for i in missing[:10]) + (" ..." if len(missing) > 10 else "")
        return f"parameter fetch incomplete: {len(by_index)} of {count} after " \
               f"{self._timeout_s:g} s without progress (missing indexes {shown})"

    # --- one parameter -----------------------------------------------------------------------
    def get(self, name: str, *, timeout_s: float | None = None) -> ParamValue:
        """The vehicle's value of ``name`` (NoReplyError: unknown name or no answer)."""
        check_name(name)
        v = self._link.vehicle
        timeout = self._timeout_s if timeout_s is None else timeout_s
        request = mavlink2.MAVLink_param_request_read_message(
            v.sysid, v.compid, name.encode("ascii"), -1)
        msg = self._exchange(request, name, timeout)
        if msg is None:
            raise NoReplyError(f"no value for {name} from vehicle {v.sysid} within "
                               f"{timeout:g} s: unknown parameter?")
        return self._take(msg)

    def lookup(self, name: str) -> ParamValue:
        """Like :meth:`get`, but after two unanswered reads the full list decides: a name the
        vehicle does not have is a RefusedError at once, not a time-out."""
        try:
            return self.get(name, timeout_s=min(self._timeout_s, 2 * self._retry_s))
        except NoReplyError:
            values = self.fetch_all()
        if name not in values:
            raise RefusedError(f"unknown parameter {name} (not among the vehicle's "
                               f"{len(values)} parameters)")
        return values[name]

    def set(self, name: str, value: float, param_type: int | None = None) -> ParamValue:
        """Set ``name`` and return the echo; RefusedError (with the vehicle's reason) when the
        echo holds another value, NoReplyError when no echo comes."""
        check_name(name)
        if not math.isfinite(value):
            raise InputError(f"{name}: the value must be a finite number, not {value}")
        v = self._link.vehicle
        kind = param_type if param_type is not None else self._types.get(name, REAL32)
        mark = self._link.texts.last_seq
        request = mavlink2.MAVLink_param_set_message(
            v.sysid, v.compid, name.encode("ascii"), float(value), kind)
        msg = self._exchange(request, name, self._timeout_s)
        if msg is None:
            hint = self._link.warning_hint(mark)
            raise NoReplyError(f"no PARAM_VALUE echo for {name} from vehicle {v.sysid} within "
                               f"{self._timeout_s:g} s{hint}")
        echo = self._take(msg)
        if not same_value(echo.value, value):
            texts = self._link.warnings_since(mark) or self._link.await_warnings(mark, 0.6)
            mine = [t.text for t in texts if name in t.text] or [t.text for t in texts]
            reason = "; ".join(mine) if mine else "the vehicle gave no reason"
            raise RefusedError(f"{name} not set to {value:g} (it stays {shortest(echo.value):g}): "
                               f"{reason}")
        return echo

    def _exchange(self, request: Message, name: str, timeout_s: float) -> Message | None:
        """Send ``request`` every ``retry_s`` until a PARAM_VALUE for ``name`` comes."""
        deadline = time.monotonic() + timeout_s
        while (remaining := deadline - time.monotonic()) > 0:
            self._link.send(request)
            msg = self._link.wait_for(
                lambda m: self._is_value(m) and str(m.param_id)[:ID_CHARS] == name,
                min(self._retry_s, remaining))
            if msg is not None:
                return msg
        return None
