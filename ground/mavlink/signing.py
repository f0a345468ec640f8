"""The ground station's check of incoming MAVLink 2 signatures (instead of pymavlink's).

pymavlink's ``MAVLink.check_signature`` records a stream's timestamp BEFORE it compares the
signature and accepts any timestamp in the future: one forged frame (no key needed) or a
replayed recording stamped far ahead makes every later frame of the real stream "old", which
locks the station out of the vehicle until it restarts. This check, like the vehicle's
(``onboard/mavlink/signing.py``, which the ground station may not import), verifies the
signature first and only then judges the timestamp, per stream ``(link id, sysid, compid)``:

- strictly newer than the stream's last accepted timestamp (no replay within a stream);
- a new stream at most ``NEW_STREAM_BEHIND_S`` behind our own timestamp (pymavlink's rule);
- never more than ``future_s`` ahead of our wall clock (a frame stamped further ahead is
  refused and changes nothing, so it cannot lock the real stream out).

Only accepted frames move a stream's timestamp and our own (outgoing) timestamp.
"""

from __future__ import annotations

import enum
import hashlib
import hmac
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

SIGNING_EPOCH_S = 1_420_070_400  # MAVLink 2 signing timestamps: 10 us ticks since 2015-01-01
TICKS_PER_S = 100_000
NEW_STREAM_BEHIND_S = 60.0
DEFAULT_FUTURE_S = 60.0
_BLOCK = 13  # link id (1) + timestamp (6) + signature (6)
_MIN_SIGNED_FRAME = 10 + 2 + _BLOCK  # header + CRC + signature block


def signing_ticks(now_s: float) -> int:
    """The MAVLink 2 signing timestamp for UNIX time ``now_s``."""
    return max(0, int((now_s - SIGNING_EPOCH_S) * TICKS_PER_S))


class Verdict(enum.Enum):
    """Outcome of checking one signed frame."""

    GOOD = "good"
    BAD = "bad"  # wrong key, corrupted or too short
    REPLAY = "replay"  # not newer than its stream, or a new stream too far behind
    FUTURE = "future"  # stamped more than ``future_s`` ahead of our clock


@dataclass
class SignatureGuard:
    """Per-stream signature and timestamp check; ``counts`` has one counter per verdict.

    ``own_ticks`` is our outgoing timestamp (pymavlink's ``signing.timestamp``): a new stream
    is judged against it, and an accepted frame raises it, as the MAVLink signing spec says."""

    key: bytes
    future_s: float = DEFAULT_FUTURE_S
    wall_fn: Callable[[], float] = time.time
    streams: dict[tuple[int, int, int], int] = field(default_factory=dict)
    counts: dict[Verdict, int] = field(default_factory=lambda: dict.fromkeys(Verdict, 0))

    def check(self, frame: bytes | bytearray, src_system: int, src_component: int,
              own_ticks: int) -> Verdict:
        """The verdict on one raw signed frame (never raises)."""
        verdict = self._judge(bytes(frame), src_system, src_component, own_ticks)
        self.counts[verdict] += 1
        return verdict

    def _judge(self, frame: bytes, src_system: int, src_component: int,
               own_ticks: int) -> Verdict:
        if len(frame) < _MIN_SIGNED_FRAME:
            return Verdict.BAD
        expected = hashlib.sha256(self.key + frame[:-6]).digest()[:6]
        if not hmac.compare_digest(expected, frame[-6:]):
            return Verdict.BAD
        stamp = int.from_bytes(frame[-12:-6], "little")
        now = signing_ticks(self.wall_fn())
        if stamp > now + int(self.future_s * TICKS_PER_S):
            return Verdict.FUTURE
        stream = (frame[-_BLOCK], src_system, src_component)
        last = self.streams.get(stream)
        if last is not None and stamp <= last:
            return Verdict.REPLAY
        if last is None and stamp + int(NEW_STREAM_BEHIND_S * TICKS_PER_S) < max(own_ticks, now):
            return Verdict.REPLAY
        self.streams[stream] = stamp
        return Verdict.GOOD


class GuardedMAVLink(mavlink2.MAVLink):  # type: ignore[misc]
    """pymavlink's v2 ``ardupilotmega`` parser/packer with :class:`SignatureGuard` as its
    signature check (set ``guard`` when a key is configured)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.guard: SignatureGuard | None = None

    def check_signature(self, msgbuf: bytearray, srcSystem: int,  # noqa: N803 (pymavlink)
                        srcComponent: int) -> bool:  # noqa: N803
        guard = self.guard
        if guard is None:
            return bool(super().check_signature(msgbuf, srcSystem, srcComponent))
        verdict = guard.check(msgbuf, srcSystem, srcComponent, int(self.signing.timestamp))
        if verdict is not Verdict.GOOD:
            return False
        stamp = int.from_bytes(bytes(msgbuf[-12:-6]), "little")
        self.signing.timestamp = max(int(self.signing.timestamp), stamp)
        return True
