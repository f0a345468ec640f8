"""MAVLink 2 message signing: what we accept, and the timestamp we sign with.

Outgoing messages are signed by pymavlink (``MAVLinkSigning``: SHA-256 of key + frame, 48-bit
timestamp in 10 us units since 2015-01-01). Incoming signatures are checked HERE, not by
pymavlink's ``check_signature``, for two reasons: pymavlink records a stream's timestamp BEFORE
it compares the signature (a forged frame with a far-future timestamp would lock the real GCS
out as "replay"), and it raises on rejection, so the message type of a refused message is lost.

pymavlink also only adds 1 to the timestamp per message sent, so after an hour at 100 msg/s it
is ~59 minutes behind the wall clock and a restarted GCS rejects our "new stream" as older
than a minute; :meth:`SigningState.floor` keeps our timestamp >= the wall clock, and the
service persists it (:mod:`onboard.mavlink.signing_store`) so that a restart on a robot whose
clock went back (no RTC) still signs with newer timestamps than before.

The key file is the raw 32-byte secret (``spherepilot-gcs keygen FILE`` writes one, mode 0600);
the same file goes to ``spherepilot-onboard run --signing-key`` and ``spherepilot-gcs
--signing-key``. MAVProxy derives its key from a passphrase (``signing setup PASSPHRASE`` uses
its SHA-256): ``spherepilot-gcs keygen FILE --from-passphrase`` (passphrase on stdin) writes that
same key, so MAVProxy and these programs share one vehicle.

Policy with a key: every command, PARAM_SET, mission upload, SET_MODE and setpoint must carry a
good, fresh signature. Unsigned HEARTBEATs only update the peer table (they never feed the GCS
failsafe). ``allow_unsigned_read`` additionally admits unsigned requests that only READ:
parameter and mission downloads, TIMESYNC, PING and the commands of
:data:`READ_ONLY_COMMANDS` (SET_MESSAGE_INTERVAL, REQUEST_MESSAGE, ...), so a ground station
without the key can watch but never arm, move or change anything.
"""

from __future__ import annotations

import contextlib
import enum
import hashlib
import hmac
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from onboard.support.errors import ConfigError

log = logging.getLogger(__name__)
EPOCH_2015_S = 1_420_070_400
TICKS_PER_S = 100_000  # the signing timestamp counts 10 us ticks
NEW_STREAM_TOLERANCE_TICKS = 60 * TICKS_PER_S  # a new stream may be at most 1 minute behind us
KEY_BYTES = 32
_SIGNATURE_BLOCK = 13  # link id (1) + timestamp (6) + signature (6)
_IFLAG_SIGNED = 0x01

READ_ONLY_TYPES = frozenset(
    {
        "PARAM_REQUEST_LIST",
        "PARAM_REQUEST_READ",
        "MISSION_REQUEST_LIST",
        "MISSION_REQUEST",
        "MISSION_REQUEST_INT",
        "MISSION_ACK",
        "TIMESYNC",
        "REQUEST_DATA_STREAM",
        "PING",
        "SYSTEM_TIME",
    }
)
"""Requests that change nothing on the vehicle (may be admitted unsigned, by configuration)."""
READ_ONLY_COMMANDS = frozenset({511, 512, 520})
"""MAV_CMD_SET_MESSAGE_INTERVAL, MAV_CMD_REQUEST_MESSAGE, MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
the COMMAND_LONG / COMMAND_INT that only select what telemetry is sent."""
COMMAND_TYPES = frozenset({"COMMAND_LONG", "COMMAND_INT"})


def wall_ticks(now_s: float) -> int:
    """The signing timestamp for UNIX time ``now_s``."""
    return max(0, int((now_s - EPOCH_2015_S) * TICKS_PER_S))


class Check(enum.Enum):
    """Outcome of checking one frame's signature."""

    UNSIGNED = "unsigned"
    GOOD = "good"
    BAD = "bad"  # wrong key or corrupted
    REPLAY = "replay"  # valid signature, timestamp not newer than the stream's last one


@dataclass(frozen=True, slots=True)
class SigningConfig:
    """``key``: the 32-byte secret. Unsigned HEARTBEATs (peer table only) and, when
    ``allow_unsigned_readonly``, unsigned read-only requests are admitted (they never arm, move
    or change anything); badly signed or replayed frames never are. ``initial_timestamp``
    (10 us ticks since 2015) restores a persisted timestamp."""

    key: bytes
    allow_unsigned_heartbeat: bool = True
    allow_unsigned_readonly: bool = False
    initial_timestamp: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.key, bytes | bytearray) or len(self.key) != KEY_BYTES:
            raise ValueError(f"the signing key must be exactly {KEY_BYTES} bytes")

    def admits_unsigned(self, msg_type: str, command: int | None = None) -> bool:
        """Whether an unsigned (not badly signed) ``msg_type`` is processed; ``command`` is
        the MAV_CMD of a COMMAND_LONG / COMMAND_INT."""
        if msg_type == "HEARTBEAT":
            return self.allow_unsigned_heartbeat
        if not self.allow_unsigned_readonly:
            return False
        if msg_type in COMMAND_TYPES:
            return command in READ_ONLY_COMMANDS
        return msg_type in READ_ONLY_TYPES


def read_key_file(path: str | Path) -> bytes:
    """The raw 32-byte key in ``path`` (ConfigError, one line, when unreadable or not 32 B)."""
    try:
        key = Path(path).read_bytes()
    except OSError as exc:
        raise ConfigError(f"signing key {path} cannot be read: {exc.strerror or exc}; "
                          "create one with 'spherepilot-gcs keygen FILE'") from exc
    if len(key) != KEY_BYTES:
        raise ConfigError(f"signing key {path} must hold exactly {KEY_BYTES} raw bytes, not "
                          f"{len(key)}; create one with 'spherepilot-gcs keygen FILE'")
    with contextlib.suppress(OSError):
        if Path(path).stat().st_mode & 0o077:
            log.warning("signing key %s is readable by other users: chmod 600 %s", path, path)
    return key


class SigningState:
    """Per-stream replay protection and our outgoing timestamp (thread-safe)."""

    def __init__(self, config: SigningConfig, wall_fn: Callable[[], float] = time.time) -> None:
        self.config = config
        self._key = bytes(config.key)
        self._wall_fn = wall_fn
        self._lock = threading.Lock()
        self._streams: dict[tuple[int, int, int], int] = {}
        self._timestamp = max(int(config.initial_timestamp), wall_ticks(wall_fn()))

    def floor(self) -> int:
        """The lowest timestamp we may sign with now: >= wall clock, >= anything accepted."""
        with self._lock:
            self._timestamp = max(self._timestamp, wall_ticks(self._wall_fn()))
            return self._timestamp

    @property
    def timestamp(self) -> int:
        """Current timestamp (persist it at shutdown; pass it back as ``initial_timestamp``)."""
        return self.floor()

    def check(self, frame: bytes | bytearray, src_system: int, src_component: int) -> Check:
        """Verify the signature of one raw frame (MAVLink 1 and unsigned v2 are UNSIGNED)."""
        if len(frame) < 10 + _SIGNATURE_BLOCK or frame[0] != 0xFD:
            return Check.UNSIGNED
        if not frame[2] & _IFLAG_SIGNED:
            return Check.UNSIGNED
        expected = hashlib.sha256(self._key + bytes(frame[:-6])).digest()[:6]
        if not hmac.compare_digest(expected, bytes(frame[-6:])):
            return Check.BAD
        link_id = frame[-_SIGNATURE_BLOCK]
        stamp = int.from_bytes(frame[-12:-6], "little")
        key = (link_id, src_system, src_component)
        with self._lock:
            last = self._streams.get(key)
            now = max(self._timestamp, wall_ticks(self._wall_fn()))
            if last is not None and stamp <= last:
                return Check.REPLAY
            if last is None and stamp + NEW_STREAM_TOLERANCE_TICKS < now:
                return Check.REPLAY
            self._streams[key] = stamp
            self._timestamp = max(now, stamp)
        return Check.GOOD
