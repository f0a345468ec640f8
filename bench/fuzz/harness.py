"""What every target shares: an in-memory CAN bus, a silent serial port, the torque frames
sent, and the tally of one target's run."""

from __future__ import annotations

import struct
import time
import traceback
from dataclasses import dataclass, field

import can

from onboard.protocols import odrive_can as oc

TORQUE_CMD = int(oc.CmdId.SET_INPUT_TORQUE)
LIMIT_NM = 8.0  # the drive client's torque limit (DriveClientConfig default)


class MemoryBus(can.BusABC):
    """Keeps what the drive client sends; receives nothing (frames go in by the listener)."""

    def __init__(self) -> None:
        self.sent: list[can.Message] = []
        self.channel_info = "memory"
        super().__init__(channel="memory")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent.append(msg)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return None, False

    def take_torques_nm(self) -> list[float]:
        """The Set_Input_Torque values sent since the last call (then forgets everything)."""
        out = [struct.unpack_from("<f", bytes(m.data))[0] for m in self.sent
               if not m.is_remote_frame and m.arbitration_id & 0x1F == TORQUE_CMD]
        self.sent.clear()
        return out


class SilentPort:
    """A serial port with nothing to read: bytes go in through the reader's ``_on_bytes``."""

    in_waiting = 0

    def read(self, size: int = 1) -> bytes:
        time.sleep(0.01)
        return b""

    def write(self, data: bytes) -> int:
        return len(data)

    def close(self) -> None:
        pass


@dataclass
class Tally:
    """One target's counts: inputs tried, crashes (unexpected exceptions), violations (broken
    properties), refusals (the documented error), the largest |torque| commanded."""

    target: str
    inputs: int = 0
    crashes: int = 0
    violations: int = 0
    refusals: int = 0
    torque_max_nm: float = 0.0
    wall_s: float = 0.0
    first_failures: list[str] = field(default_factory=list)

    def crash(self, exc: BaseException) -> None:
        self.crashes += 1
        self._keep("".join(traceback.format_exception_only(type(exc), exc)).strip())

    def violation(self, what: str) -> None:
        self.violations += 1
        self._keep(what)

    def torques(self, values_nm: list[float]) -> None:
        """Account commanded torques: a non-finite or over-limit one is a violation."""
        for value in values_nm:
            if not abs(value) <= LIMIT_NM:  # also NaN
                self.violation(f"torque {value!r} N m outside +-{LIMIT_NM:g}")
            elif abs(value) > self.torque_max_nm:
                self.torque_max_nm = abs(value)

    def _keep(self, text: str) -> None:
        if len(self.first_failures) < 5:
            self.first_failures.append(text[:300])
