"""Which CAN bus the emulated drives live on, and how the simulator talks on it.

By default ``spherepilot-sim serve`` runs its own loopback hub (``spherepilot_vcan``) in its
process (:mod:`sim_bridge.vcan.local`). A :class:`SimCanBus` puts the drives on any python-can bus
instead: ``socketcan``/``vcan0`` (Linux vcan), ``socketcan``/``can1`` (a USB-CAN adapter on a
real bus, the robot's computer on the other end), ``spherepilot_vcan`` with the channel of a
hub started elsewhere, or python-can's in-process ``virtual`` bus. It is given by
``--can-interface NAME --can-channel CHANNEL [--can-bitrate BIT_S]`` or by the ``[can]`` table
of a simulator configuration file (``serve --config FILE``; the command line wins)::

    [can]
    interface = "socketcan"
    channel = "vcan0"
    bitrate = 1000000          # optional: for adapters whose bit rate python-can sets

On a shared bus the simulator hears only its drives' node ids (``can_filters``: in the kernel on
socketcan), never its own frames (``receive_own_messages=False``, as on every kernel bus), and
skips error frames (they carry no data). Lockstep needs neither an echo nor the hub: a step is
the Set_Input_Torque for node 0 read from the bus.
"""

from __future__ import annotations

import logging
import time
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can

from onboard.protocols.odrive_can import MAX_NODE_ID

LOG = logging.getLogger(__name__)
NODE_ID_MASK = MAX_NODE_ID << 5  # the node-id bits of a CANSimple arbitration id
SEND_TIMEOUT_S = 0.05
_CAN_KEYS = ("interface", "channel", "bitrate")


class SimCanConfigError(ValueError):
    """A bus choice that cannot be used (one-line message, exit status 2)."""


@dataclass(frozen=True, slots=True)
class SimCanBus:
    """A python-can bus for the emulated drives (bit rate in bit/s, None = the interface's)."""

    interface: str
    channel: str
    bitrate: int | None = None

    def __post_init__(self) -> None:
        if not self.interface or not self.channel:
            raise SimCanConfigError("a CAN bus needs both an interface and a channel "
                                    "(e.g. --can-interface socketcan --can-channel vcan0)")
        if self.bitrate is not None and not self.bitrate > 0:
            raise SimCanConfigError(f"CAN bit rate must be > 0, not {self.bitrate}")

    def endpoint(self) -> dict[str, Any]:
        """The ``can`` entry of the endpoints JSON."""
        out: dict[str, Any] = {"interface": self.interface, "channel": self.channel}
        if self.bitrate is not None:
            out["bitrate"] = self.bitrate
        return out


def bus_from_options(interface: str | None, channel: str | None, bitrate: int | None,
                     config_path: Path | None) -> SimCanBus | None:
    """The bus of the command line over the configuration file's ``[can]``; None = the hub."""
    table: dict[str, Any] = load_can_table(config_path) if config_path is not None else {}
    interface = interface if interface is not None else table.get("interface")
    channel = channel if channel is not None else table.get("channel")
    bitrate = bitrate if bitrate is not None else table.get("bitrate")
    if interface is None and channel is None:
        if bitrate is not None:
            raise SimCanConfigError("a CAN bit rate needs --can-interface and --can-channel")
        return None
    if interface is None:
        raise SimCanConfigError(f"CAN channel {channel!r} needs an interface too "
                                "(--can-interface NAME, e.g. socketcan)")
    if channel is None:
        raise SimCanConfigError(f"CAN interface {interface!r} needs a channel too "
                                "(--can-channel CHANNEL, e.g. vcan0)")
    return SimCanBus(str(interface), str(channel), bitrate)


def load_can_table(path: Path) -> dict[str, Any]:
    """The ``[can]`` table of a simulator configuration file, checked key by key."""
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise SimCanConfigError(f"cannot read configuration {path}: {exc.strerror}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SimCanConfigError(f"configuration {path} is not valid TOML: {exc}") from None
    unknown = set(doc) - {"can"}
    if unknown:
        raise SimCanConfigError(f"configuration {path}: unknown table(s) {sorted(unknown)}; "
                                "the simulator reads [can] only")
    table = doc.get("can", {})
    if not isinstance(table, dict):
        raise SimCanConfigError(f"configuration {path}: can must be a table")
    extra = set(table) - set(_CAN_KEYS)
    if extra:
        raise SimCanConfigError(f"configuration {path}: unknown key(s) in [can]: "
                                f"{sorted(extra)} (allowed: {', '.join(_CAN_KEYS)})")
    for key in ("interface", "channel"):
        if key in table and not isinstance(table[key], str | int):
            raise SimCanConfigError(f"configuration {path}: can.{key} must be a string")
    bitrate = table.get("bitrate")
    if bitrate is not None and (isinstance(bitrate, bool) or not isinstance(bitrate, int)):
        raise SimCanConfigError(f"configuration {path}: can.bitrate must be an integer (bit/s)")
    return {k: (str(v) if k != "bitrate" else v) for k, v in table.items()}


def node_filters(nodes: Sequence[int]) -> list[dict[str, Any]]:
    """python-can filters passing the standard-id frames of CANSimple ``nodes`` only."""
    return [{"can_id": node << 5, "can_mask": NODE_ID_MASK, "extended": False}
            for node in sorted(nodes)]


class DriveBus:
    """The emulated drives' side of a python-can bus: filtered reception, batched sending.

    Send failures on a shared bus (a full transmit queue, a bus-off adapter) are counted and
    logged, never fatal: a robot's drives keep running through them too.
    """

    def __init__(self, choice: SimCanBus, nodes: Sequence[int]) -> None:
        self.choice = choice
        kwargs: dict[str, Any] = {"interface": choice.interface, "channel": choice.channel,
                                  "receive_own_messages": False,
                                  "can_filters": node_filters(nodes)}
        if choice.bitrate is not None:
            kwargs["bitrate"] = choice.bitrate
        self.bus = can.Bus(**kwargs)
        self.send_errors = 0
        self.error_frames = 0
        self._warned_at = -1e9
        if choice.interface == "virtual":
            LOG.warning("python-can's virtual bus reaches only buses of THIS process: run the "
                        "onboard service in the same process (tests), or use spherepilot_vcan "
                        "or socketcan to reach other processes")

    def recv(self, timeout_s: float) -> can.Message | None:
        """The next frame for the drives (None on timeout); error frames are counted here."""
        msg = self.bus.recv(timeout_s)
        if msg is not None and msg.is_error_frame:
            self.error_frames += 1
            return None
        return msg

    def send_batch(self, msgs: Sequence[can.Message]) -> None:
        """Send ``msgs`` in order (each within ``SEND_TIMEOUT_S``); a refused frame is
        counted and the rest still sent."""
        for msg in msgs:
            try:
                self.bus.send(msg, timeout=SEND_TIMEOUT_S)
            except (can.CanError, OSError) as exc:
                self.send_errors += 1
                now = time.monotonic()
                if now - self._warned_at > 5.0:
                    self._warned_at = now
                    LOG.warning("CAN send on %s failed (%d so far): %s",
                                self.bus.channel_info, self.send_errors, exc)

    def shutdown(self) -> None:
        """Release the bus."""
        self.bus.shutdown()
