"""Settings, health flags and snapshots of the CAN drive client (:mod:`.can_drive`).

Positions and velocities are the drive's own encoder estimates, motor side, in turns and
turns/s (``*_rad`` properties convert with 2 pi). On the robot the long-axis drive's encoder
measures the RELATIVE angle ``theta + phi`` between shell axle and pendulum (docs/paper.md
section 1); the mounting sign, offset and gear ratio are the estimator's business, not this
driver's. Times are the injected ``time_fn`` clock (``time.monotonic`` by default) at receipt.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntFlag
from typing import NamedTuple

from onboard.protocols.odrive_can import MAX_NODE_ID, AxisError, AxisState, ProcedureResult
from onboard.support.errors import ConfigError

TURN_RAD = 2.0 * math.pi
DEFAULT_CONTROL_PERIOD_S = 1.0 / 500.0
DEFAULT_HEARTBEAT_TIMEOUT_S = 0.3  # ODrive sends a heartbeat every 100 ms by default
DEFAULT_ENCODER_TIMEOUT_S = 3 * DEFAULT_CONTROL_PERIOD_S
DEFAULT_ENCODER_LATE_S = 0.01  # an encoder frame this long after its predecessor is late
DEFAULT_TORQUE_LIMIT_NM = 8.0  # motor torque limit (docs/paper.md, plant parameters)
DEFAULT_SEND_TIMEOUT_S = 0.01
_KNOWN_AXIS_ERRORS = sum(AxisError)


class DriveFault(IntFlag):
    """Why a drive is not healthy (``DriveSnapshot.faults``); NONE = healthy."""

    NONE = 0
    HEARTBEAT_TIMEOUT = 0x1  # no heartbeat within heartbeat_timeout_s (or never)
    ENCODER_TIMEOUT = 0x2  # no encoder estimate within encoder_timeout_s (or never)
    AXIS_ERROR = 0x4  # the last heartbeat reported axis_error != 0
    SEND_FAILED = 0x8  # the last command to this node could not be sent
    BUS_OFF = 0x10  # the CAN controller is bus-off (error frame or bus.state): no frame flows


@dataclass(frozen=True, slots=True)
class DriveClientConfig:
    """Limits and timeouts of a :class:`~onboard.drivers.can_drive.CanDriveClient`."""

    nodes: tuple[int, ...] = (0, 1)
    torque_limit_nm: float = DEFAULT_TORQUE_LIMIT_NM
    heartbeat_timeout_s: float = DEFAULT_HEARTBEAT_TIMEOUT_S
    encoder_timeout_s: float = DEFAULT_ENCODER_TIMEOUT_S
    send_timeout_s: float = DEFAULT_SEND_TIMEOUT_S
    rate_window_s: float = 1.0
    encoder_late_s: float = DEFAULT_ENCODER_LATE_S

    def __post_init__(self) -> None:
        if len(set(self.nodes)) != len(self.nodes):
            raise ConfigError(f"drive nodes {self.nodes!r} must be distinct")
        for node in self.nodes:
            if isinstance(node, bool) or not isinstance(node, int) or not 0 <= node <= MAX_NODE_ID:
                raise ConfigError(f"drive node id {node!r} must be an integer in 0..63")
        for name in ("torque_limit_nm", "heartbeat_timeout_s", "encoder_timeout_s",
                     "send_timeout_s", "rate_window_s", "encoder_late_s"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ConfigError(f"drive client {name} must be a positive number, not {value!r}")

    @classmethod
    def for_rate(cls, nodes: tuple[int, ...], rate_hz: float, periods: float = 3.0,
                 **kwargs: float) -> DriveClientConfig:
        """Settings whose encoder timeout is ``periods`` control periods at ``rate_hz``."""
        return cls(nodes=nodes, encoder_timeout_s=periods / rate_hz, **kwargs)


class DriveSnapshot(NamedTuple):
    """Latest values of one drive node, taken at ``time_s`` (a consistent, immutable copy).

    ``found``: any valid frame was ever received from the node. ``None`` fields: never received.
    ``encoder_bus_time_s`` is the bus backend's own frame timestamp (kernel time on socketcan).
    ``encoder_stamp_s`` is when the last encoder frame reached the interface, on the ``time_s``
    clock: its reception minus the wait the bus timestamp shows (the reception if none).
    A NamedTuple, not a frozen dataclass: built for every drive every tick, and a 26-field
    frozen dataclass costs ~6 us to construct against ~1 us for the tuple.
    """

    node_id: int
    time_s: float
    found: bool
    axis_state: AxisState | int | None
    axis_error: int
    procedure_result: ProcedureResult | int | None
    trajectory_done: bool
    pos_turns: float | None
    vel_turns_s: float | None
    encoder_rx_time_s: float | None
    encoder_bus_time_s: float | None
    heartbeat_rx_time_s: float | None
    bus_voltage_v: float | None
    bus_current_a: float | None
    bus_rx_time_s: float | None
    encoder_frames: int
    heartbeat_frames: int
    bus_frames: int
    malformed_frames: int
    send_errors: int
    torque_commands: int
    clamped_commands: int
    last_torque_nm: float | None
    encoder_hz: float
    heartbeat_hz: float
    faults: DriveFault
    late_frames: int = 0
    """Encoder estimates received more than ``encoder_late_s`` after the previous one."""
    encoder_stamp_s: float | None = None

    @property
    def healthy(self) -> bool:
        """No fault: fresh heartbeat and encoder, no axis error, last send succeeded."""
        return self.faults == DriveFault.NONE

    @property
    def pos_rad(self) -> float | None:
        """Encoder position [rad] (motor side)."""
        return None if self.pos_turns is None else self.pos_turns * TURN_RAD

    @property
    def vel_rad_s(self) -> float | None:
        """Encoder velocity [rad/s] (motor side)."""
        return None if self.vel_turns_s is None else self.vel_turns_s * TURN_RAD

    @property
    def axis_state_name(self) -> str | None:
        """``"IDLE"``, ``"CLOSED_LOOP_CONTROL"``... (the number as text when unknown)."""
        state = self.axis_state
        if state is None:
            return None
        return state.name if isinstance(state, AxisState) else str(state)

    @property
    def axis_error_names(self) -> list[str]:
        """Names of the set :class:`AxisError` bits (``0x...`` for unknown bits)."""
        names = [e.name or "" for e in AxisError if e and self.axis_error & e]
        unknown = self.axis_error & ~_KNOWN_AXIS_ERRORS
        return names + ([f"0x{unknown:X}"] if unknown else [])


@dataclass(frozen=True, slots=True)
class DriveBusStats:
    """Bus-wide counters of a drive client."""

    frames: int  # every frame received
    unknown_frames: int  # extended/FD ids, command ids the codec does not know
    malformed_frames: int  # known command, bad length or non-finite value
    error_frames: int
    ignored_frames: int  # valid frames the client does not use (remote requests, commands)
    other_nodes: frozenset[int]  # nodes heard from (heartbeats) that are not configured
    send_errors: int
    receive_errors: int
    last_error: str | None
    bus_stamped_frames: int = 0  # encoder frames stamped by the interface's own timestamp
