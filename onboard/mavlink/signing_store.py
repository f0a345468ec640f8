"""The signing timestamp, persisted across restarts of the onboard service.

MAVLink 2 receivers refuse a signed frame whose timestamp is not newer than the last one they
accepted from that stream (link id, sysid, compid). A robot without a battery-backed clock may
boot with its clock behind; if it then signed with the wall clock, every ground station that
heard it before would refuse it as a replay. So the service keeps its last timestamp in a
small text file in the state directory (``$XDG_STATE_HOME/spherepilot/signing-timestamp``),
written atomically every :data:`SAVE_EVERY_S` and at shutdown, and starts from
``max(persisted + MARGIN_TICKS, wall clock)``: the margin covers everything signed between the
last periodic save and a crash (power cut). It must stay well below the one minute by which a
receiver lets a NEW stream lag behind its own timestamp: after a restart every ground station
is a new stream, and the vehicle (which adopts the newest timestamp it accepts) must not start
so far ahead that a ground station with a correct clock looks like a replay.
"""

from __future__ import annotations

import logging
import threading
from pathlib import Path

from onboard.mavlink.signing import TICKS_PER_S
from onboard.support.fileio import write_atomically

log = logging.getLogger(__name__)

SAVE_EVERY_S = 10.0
MARGIN_TICKS = 2 * int(SAVE_EVERY_S) * TICKS_PER_S
"""Added to the persisted timestamp at start (20 s: two save periods; 40 s of the receivers'
60 s new-stream tolerance remain for clock skew between the robot and a ground station)."""
MAX_TIMESTAMP = (1 << 48) - 1  # the wire field is 48 bits
FILE_NAME = "signing-timestamp"


class TimestampStore:
    """``load()`` the persisted timestamp (0 when there is none or it is unreadable: the wall
    clock then decides) and ``save(ticks)`` it atomically; never raises (logs once)."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._lock = threading.Lock()
        self._warned = False
        self.saved = 0  # the last value written (or loaded)

    def load(self) -> int:
        """The persisted timestamp in 10 us ticks since 2015 (0 if absent or damaged)."""
        try:
            text = self.path.read_text(encoding="ascii").strip()
        except FileNotFoundError:
            return 0
        except (OSError, UnicodeDecodeError) as exc:
            log.warning("signing timestamp %s cannot be read (%s): using the clock", self.path,
                        exc)
            return 0
        try:
            value = int(text)
        except ValueError:
            log.warning("signing timestamp %s is damaged (%r): using the clock", self.path,
                        text[:40])
            return 0
        if not 0 <= value <= MAX_TIMESTAMP:
            log.warning("signing timestamp %s out of range: using the clock", self.path)
            return 0
        self.saved = value
        return value

    def initial(self, wall_ticks_now: int) -> int:
        """Where to start signing: max(persisted + margin, wall clock), within 48 bits."""
        persisted = self.load()
        start = max(persisted + MARGIN_TICKS if persisted else 0, wall_ticks_now)
        return min(start, MAX_TIMESTAMP)

    def save(self, ticks: int) -> bool:
        """Write ``ticks`` (only when it went up); False if the file could not be written."""
        with self._lock:
            if ticks <= self.saved:
                return True
            try:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                write_atomically(self.path, f"{int(ticks)}\n")
            except OSError as exc:
                if not self._warned:
                    self._warned = True
                    log.warning("signing timestamp not saved to %s: %s", self.path, exc)
                return False
            self.saved = ticks
            return True
