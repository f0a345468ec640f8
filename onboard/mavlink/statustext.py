"""STATUSTEXT: a bounded queue drained at a limited rate, so a flood cannot starve the link.

Texts longer than 50 bytes go out as MAVLink 2 chunks (same ``id``, ``chunk_seq`` 0, 1, ...;
a chunk shorter than 50 bytes ends the text), up to :data:`MAX_TEXT_BYTES`.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass

CHUNK_BYTES = 50
MAX_TEXT_BYTES = 150
SEVERITY_EMERGENCY = 0
SEVERITY_WARNING = 4
SEVERITY_INFO = 6
SEVERITY_DEBUG = 7


@dataclass(frozen=True, slots=True)
class Chunk:
    """One STATUSTEXT message's fields."""

    severity: int
    text: bytes
    id: int
    chunk_seq: int


def encode_text(text: str) -> bytes:
    """UTF-8, cut at :data:`MAX_TEXT_BYTES` without splitting a character."""
    data = " ".join(str(text).split()).encode("utf-8")
    if len(data) <= MAX_TEXT_BYTES:
        return data
    return data[:MAX_TEXT_BYTES].decode("utf-8", errors="ignore").encode("utf-8")


def chunks(severity: int, text: str, text_id: int) -> list[Chunk]:
    """The STATUSTEXT messages for one text (``id`` 0 when it fits in one message)."""
    data = encode_text(text)
    if len(data) <= CHUNK_BYTES:
        return [Chunk(severity, data, 0, 0)]
    parts = [data[i : i + CHUNK_BYTES] for i in range(0, len(data), CHUNK_BYTES)]
    if len(parts[-1]) == CHUNK_BYTES:
        parts.append(b"")  # an empty (all-NUL) chunk terminates a text of exactly 50*n bytes
    return [Chunk(severity, part, text_id, seq) for seq, part in enumerate(parts)]


class TokenBucket:
    """``rate_hz`` tokens per second, at most ``burst`` saved (not thread-safe by itself)."""

    def __init__(self, rate_hz: float, burst: float) -> None:
        self.rate_hz = rate_hz
        self.burst = burst
        self._tokens = burst
        self._t_s: float | None = None

    def take(self, now_s: float) -> bool:
        """Spend one token if there is one."""
        if self._t_s is not None:
            self._tokens = min(self.burst, self._tokens + (now_s - self._t_s) * self.rate_hz)
        self._t_s = now_s
        if self._tokens >= 1.0:
            self._tokens -= 1.0
            return True
        return False


class Throttle:
    """At most one event per ``period_s`` per key (for repeated refusals)."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self._last: dict[str, float] = {}
        self._lock = threading.Lock()

    def allow(self, key: str, now_s: float) -> bool:
        with self._lock:
            last = self._last.get(key)
            if last is not None and now_s - last < self.period_s:
                return False
            self._last[key] = now_s
            return True


class StatusTextQueue:
    """Thread-safe FIFO of texts; :meth:`pop_ready` releases them at ``rate_hz``."""

    def __init__(self, *, rate_hz: float = 10.0, burst: int = 10, maxlen: int = 64) -> None:
        self._queue: deque[tuple[int, str]] = deque()
        self._maxlen = maxlen
        self._bucket = TokenBucket(rate_hz, burst)
        self._lock = threading.Lock()
        self._next_id = 1
        self.dropped = 0

    def push(self, severity: int, text: str) -> None:
        """Queue a text. When full, the newest of the least important texts goes (counted):
        a flood keeps its first texts (usually the cause), and a more severe text still gets
        in."""
        severity = min(max(int(severity), SEVERITY_EMERGENCY), SEVERITY_DEBUG)
        with self._lock:
            if len(self._queue) >= self._maxlen:
                self.dropped += 1
                worst = max(range(len(self._queue)), key=lambda i: (self._queue[i][0], i))
                if self._queue[worst][0] <= severity:
                    return  # the new one is (one of) the least important
                del self._queue[worst]
            self._queue.append((severity, text))

    @property
    def rate_hz(self) -> float:
        return self._bucket.rate_hz

    def pending(self) -> int:
        with self._lock:
            return len(self._queue)

    def pop_ready(self, now_s: float) -> list[Chunk]:
        """The chunks of every text the rate allows now."""
        out: list[Chunk] = []
        with self._lock:
            while self._queue and self._bucket.take(now_s):
                severity, text = self._queue.popleft()
                out.extend(chunks(severity, text, self._next_id))
                if out[-1].id:
                    self._next_id = self._next_id % 0xFFFF + 1
        return out
