"""Live samples for the browser's charts: one row per LOCAL_POSITION_NED of the vehicle, with
the newest pendulum angle (ATTITUDE pitch) and controller internals (NAMED_VALUE_FLOAT
``x_ref_m``, ``v_ref_m_s``, ``phi_ref``, ``tau_nm``) beside it."""

from __future__ import annotations

import math
import threading
from collections import deque
from typing import Any

from ground.mavlink.link import Link
from ground.mavlink.mavtypes import Message

BUFFER_SAMPLES = 3000  # a minute at 50 Hz
SAMPLE_FIELDS = ("seq", "t_s", "x_m", "x_ref_m", "v_m_s", "v_ref_m_s", "phi_rad",
                 "phi_ref_rad", "tau_nm")
_NAMED = {"x_ref_m": "x_ref_m", "v_ref_m_s": "v_ref_m_s", "phi_ref": "phi_ref_rad",
          "tau_nm": "tau_nm"}


def _number(value: float) -> float | None:
    return value if math.isfinite(value) else None


class LiveRecorder:
    """A :class:`~ground.mavlink.link.Link` listener keeping the last ``BUFFER_SAMPLES`` rows
    (``SAMPLE_FIELDS``; ``t_s`` is the vehicle's time since boot); thread-safe."""

    def __init__(self, link: Link, maxlen: int = BUFFER_SAMPLES) -> None:
        self._link = link
        self._rows: deque[tuple[float | None, ...]] = deque(maxlen=maxlen)
        self._latest: dict[str, float | None] = dict.fromkeys(
            ("phi_rad", *_NAMED.values()))
        self._seq = 0
        self._lock = threading.Lock()

    def __call__(self, msg: Message, sent: bool) -> None:
        if sent or not self._link.from_vehicle(msg):
            return
        mtype = msg.get_type()
        with self._lock:
            if mtype == "ATTITUDE":
                self._latest["phi_rad"] = _number(float(msg.pitch))
            elif mtype == "NAMED_VALUE_FLOAT" and str(msg.name) in _NAMED:
                self._latest[_NAMED[str(msg.name)]] = _number(float(msg.value))
            elif mtype == "LOCAL_POSITION_NED":
                self._seq += 1
                latest = self._latest
                self._rows.append((self._seq, float(msg.time_boot_ms) / 1000.0,
                                   _number(float(msg.x)), latest["x_ref_m"],
                                   _number(float(msg.vx)), latest["v_ref_m_s"],
                                   latest["phi_rad"], latest["phi_ref_rad"], latest["tau_nm"]))

    @property
    def last_seq(self) -> int:
        with self._lock:
            return self._seq

    def since(self, seq: int) -> dict[str, Any]:
        """Rows newer than ``seq`` as columns (``{"seq": [...], "t_s": [...], ...}``)."""
        with self._lock:
            rows = [r for r in self._rows if r[0] is not None and r[0] > seq]
        return {name: [r[i] for r in rows] for i, name in enumerate(SAMPLE_FIELDS)}
