"""STATUSTEXT collection: MAVLink 2 chunk reassembly and a numbered, bounded history.

A text longer than 50 bytes arrives as chunks with the same non-zero ``id`` and ``chunk_seq``
0, 1, ...; a chunk shorter than 50 bytes (or an empty one) ends it. ``id`` 0 is a whole text.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

CHUNK_BYTES = 50
SEVERITY_WARNING = mavlink2.MAV_SEVERITY_WARNING
_MAX_PENDING = 16  # unfinished chunked texts kept at once


def severity_name(severity: int) -> str:
    """``WARNING`` for MAV_SEVERITY_WARNING, ``SEVERITY(9)`` for an unknown value."""
    entry = mavlink2.enums["MAV_SEVERITY"].get(int(severity))
    return entry.name.removeprefix("MAV_SEVERITY_") if entry else f"SEVERITY({severity})"


@dataclass(frozen=True, slots=True)
class StatusText:
    """One reassembled text; ``seq`` numbers texts in arrival order (1, 2, ...)."""

    seq: int
    time_s: float
    sysid: int
    compid: int
    severity: int
    text: str

    @property
    def severity_name(self) -> str:
        return severity_name(self.severity)

    def as_dict(self) -> dict[str, Any]:
        return {"severity": self.severity_name, "text": self.text,
                "sysid": self.sysid, "compid": self.compid}


class StatusTexts:
    """Reassembles STATUSTEXT messages and keeps the last ``maxlen`` texts (thread-safe)."""

    def __init__(self, maxlen: int = 200) -> None:
        self._texts: deque[StatusText] = deque(maxlen=maxlen)
        self._pending: dict[tuple[int, int, int], list[bytes]] = {}
        self._seq = 0
        self._lock = threading.Lock()

    @property
    def last_seq(self) -> int:
        """The ``seq`` of the newest text (0 before any): pass it to :meth:`since`."""
        with self._lock:
            return self._seq

    def add(self, msg: Any, time_s: float) -> StatusText | None:
        """Take one STATUSTEXT message; return the text it completes, if any."""
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        text_id, chunk = int(getattr(msg, "id", 0)), int(getattr(msg, "chunk_seq", 0))
        raw = getattr(msg, "_text_raw", None)
        data = bytes(raw) if isinstance(raw, bytes | bytearray) else str(msg.text).encode()
        part = data.split(b"\x00", 1)[0]
        with self._lock:
            if text_id == 0:
                return self._push(time_s, sysid, compid, int(msg.severity), part)
            key = (sysid, compid, text_id)
            if chunk == 0:
                self._pending.pop(key, None)
                self._pending[key] = []
                while len(self._pending) > _MAX_PENDING:
                    del self._pending[next(iter(self._pending))]
            parts = self._pending.get(key)
            if parts is None or chunk != len(parts):
                self._pending.pop(key, None)  # a chunk was lost: drop the text
                return None
            parts.append(part)
            if len(part) >= CHUNK_BYTES:
                return None  # more chunks follow
            del self._pending[key]
            return self._push(time_s, sysid, compid, int(msg.severity), b"".join(parts))

    def _push(self, time_s: float, sysid: int, compid: int, severity: int,
              data: bytes) -> StatusText:
        self._seq += 1
        text = data.decode("utf-8", errors="replace")
        entry = StatusText(self._seq, time_s, sysid, compid, severity, text)
        self._texts.append(entry)
        return entry

    def since(self, seq: int, *, sysid: int | None = None,
              max_severity: int | None = None) -> list[StatusText]:
        """Texts newer than ``seq`` (from ``sysid``, at least as severe as ``max_severity``:
        MAV_SEVERITY counts 0 EMERGENCY ... 7 DEBUG)."""
        with self._lock:
            return [t for t in self._texts if t.seq > seq
                    and (sysid is None or t.sysid == sysid)
                    and (max_severity is None or t.severity <= max_severity)]
