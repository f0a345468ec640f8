"""The MAVLink parameter protocol over the one ParamStore (every value travels as REAL32).

- PARAM_REQUEST_LIST: every parameter (``param_index``/``param_count``), paced in bursts so a
  long list does not flood the link; a new request from the same link restarts its listing.
- PARAM_REQUEST_READ: by ``param_id`` (``param_index`` = -1) or by index; unknown ones get no
  answer (the GCS times out, as the protocol says).
- PARAM_SET: validated by the store; the value in force (the unchanged one when refused) is
  broadcast as PARAM_VALUE, and a refusal also goes out as a STATUSTEXT saying why.
- Changes made elsewhere (loop, file load) are broadcast too.

``param_id`` is char[16], NUL-terminated only when shorter than 16: an id is read up to its
first NUL, and a 16-character name is sent without terminator.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from onboard.mavlink.link import Inbound, Link, Message, Outbox
from onboard.mavlink.statustext import SEVERITY_INFO, SEVERITY_WARNING, Throttle
from onboard.params import ParamStore

log = logging.getLogger(__name__)

REAL32 = mavlink2.MAV_PARAM_TYPE_REAL32
ID_CHARS = 16


def param_id(msg: Message) -> str:
    """The name in a PARAM_* message: up to the first NUL, at most 16 characters."""
    raw = getattr(msg, "_param_id_raw", None)
    if isinstance(raw, bytes | bytearray):
        text = bytes(raw).split(b"\x00", 1)[0].decode("ascii", errors="replace")
    else:
        text = str(msg.param_id).split("\x00", 1)[0]
    return text[:ID_CHARS]


def _real32(value: float) -> float:
    return min(max(value, -3.0e38), 3.0e38) if math.isfinite(value) else value


@dataclass(slots=True)
class _Listing:
    link: Link
    next_index: int
    next_time_s: float


class ParamsService:
    """Answers the parameter protocol; :meth:`poll` (scheduler thread) paces listings."""

    def __init__(
        self,
        store: ParamStore,
        outbox: Outbox,
        time_fn: Callable[[], float],
        *,
        burst: int = 20,
        period_s: float = 0.02,
    ) -> None:
        self._store = store
        self._outbox = outbox
        self._time_fn = time_fn
        self._burst = max(1, burst)
        self._period_s = period_s
        self._lock = threading.Lock()
        self._listings: dict[int, _Listing] = {}
        self._changed: dict[str, None] = {}  # ordered set of names changed elsewhere
        self._throttle = Throttle(1.0)
        self._unsubscribe: Callable[[], None] | None = None

    def start(self) -> None:
        """Listen to the store (changes made elsewhere are broadcast)."""
        if self._unsubscribe is None:
            self._unsubscribe = self._store.subscribe("", self._on_change)

    def close(self) -> None:
        """Stop listening to the store."""
        if self._unsubscribe is not None:
            self._unsubscribe()
            self._unsubscribe = None

    def handlers(self) -> dict[str, Callable[[Inbound], None]]:
        return {
            "PARAM_REQUEST_LIST": self.on_request_list,
            "PARAM_REQUEST_READ": self.on_request_read,
            "PARAM_SET": self.on_set,
        }

    def value_message(self, name: str) -> Message:
        """PARAM_VALUE for ``name`` with the value in force."""
        return mavlink2.MAVLink_param_value_message(
            name.encode("ascii"),
            _real32(self._store.get(name)),
            REAL32,
            len(self._store),
            self._store.index(name),
        )

    # --- handlers (receive threads) ----------------------------------------------------------
    def on_request_list(self, inbound: Inbound) -> None:
        with self._lock:
            self._listings[inbound.link.index] = _Listing(inbound.link, 0, self._time_fn())
        self._outbox.wake()

    def on_request_read(self, inbound: Inbound) -> None:
        msg = inbound.msg
        names = self._store.names()
        if msg.param_index == -1:
            name = param_id(msg)
            if name not in self._store:
                log.info("PARAM_REQUEST_READ for unknown parameter %r", name)
                return
        elif 0 <= msg.param_index < len(names):
            name = names[msg.param_index]
        else:
            log.info("PARAM_REQUEST_READ for index %d of %d", msg.param_index, len(names))
            return
        self._outbox.send(self.value_message(name), inbound.link)

    def on_set(self, inbound: Inbound) -> None:
        name = param_id(inbound.msg)
        if name not in self._store:
            if self._throttle.allow("unknown:" + name, self._time_fn()):
                self._outbox.statustext(SEVERITY_WARNING, f"PARAM_SET: unknown parameter {name}")
            return
        result = self._store.set(name, float(inbound.msg.param_value))
        with self._lock:
            self._changed.pop(name, None)  # answered right here
        self._outbox.send(self.value_message(name))
        if not result.accepted:
            self._outbox.statustext(SEVERITY_WARNING, f"PARAM_SET refused: {result.reason}")
        elif result.reason:
            self._outbox.statustext(SEVERITY_INFO, result.reason)

    def _on_change(self, name: str, _value: float) -> None:
        with self._lock:
            self._changed[name] = None
        self._outbox.wake()

    # --- scheduler ---------------------------------------------------------------------------
    def poll(self, now_s: float) -> float:
        """Send what is due; return when to be polled next."""
        with self._lock:
            changed = list(self._changed)[: self._burst]
            for name in changed:
                del self._changed[name]
        for name in changed:
            self._outbox.send(self.value_message(name))
        names = self._store.names()
        next_s = math.inf
        with self._lock:
            listings = list(self._listings.items())
        for key, listing in listings:
            if now_s >= listing.next_time_s:
                end = min(listing.next_index + self._burst, len(names))
                for i in range(listing.next_index, end):
                    self._outbox.send(self.value_message(names[i]), listing.link)
                listing.next_index = end
                listing.next_time_s = now_s + self._period_s
                if end >= len(names):
                    with self._lock:
                        if self._listings.get(key) is listing:
                            del self._listings[key]
                    continue
            next_s = min(next_s, listing.next_time_s)
        if self._changed:
            next_s = now_s
        return next_s
