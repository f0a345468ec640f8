"""CAN drive client: ODrive CANSimple drives on any python-can bus.

The bus is passed in (``socketcan``/``can0`` on the robot, the simulator's ``spherepilot_vcan``
in simulation) and stays the caller's: :meth:`CanDriveClient.close` stops the reader, the caller
shuts the bus down afterwards. Frames are decoded with :mod:`onboard.protocols.odrive_can`
(the one copy of the layout). Reception never raises: unknown and malformed frames are counted.
Commands return False (and count) when the bus refuses a frame; a command that must not reach
the wire (non-finite torque, unconfigured node) raises
:class:`~onboard.support.errors.CommandError`.
Error frames are never decoded as data: they feed the bus health (:meth:`bus_health`; a
bus-off is ``DriveFault.BUS_OFF`` on every node). An encoder sample is stamped when the frame
reached the interface where the interface says so (``msg.timestamp``: the kernel's reception
time on socketcan, the send time on python-can's ``virtual``), else by its reception here.

Typical use::

    bus = open_can_bus("socketcan", "can0")
    with CanDriveClient(bus, DriveClientConfig(nodes=(0, 1))) as drives:
        drives.set_controller_mode(0)               # TORQUE_CONTROL, PASSTHROUGH
        drives.set_axis_state(0, AxisState.CLOSED_LOOP_CONTROL)
        snap = drives.wait_for_encoder(0, timeout_s=0.01)
        drives.set_input_torque(0, 1.5)
    bus.shutdown()
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from types import TracebackType

import can

from onboard.drivers.can_bus_health import BusHealthTracker, CanBusHealth, reports_state
from onboard.drivers.drive_types import (
    DriveBusStats,
    DriveClientConfig,
    DriveFault,
    DriveSnapshot,
)
from onboard.drivers.rate import RateEstimator
from onboard.protocols import odrive_can as oc
from onboard.protocols.can_error_frame import BusState
from onboard.support.errors import CommandError, DeviceError

LOG = logging.getLogger(__name__)

RECV_POLL_S = 0.1  # reader wake-up period (bounds close() latency)
MAX_FRAMES_PER_READ = 64  # read_ready() returns after this many (the loop must get its tick)
ERROR_BACKOFF_S = 0.1  # pause after a receive error, so a dead bus does not spin
MAX_BUS_DELAY_S = 0.5  # a frame's bus timestamp older than this is not of this clock: ignored
BUS_STAMP_TOLERANCE_S = 0.001  # a bus timestamp this far in the future is clock granularity
_SET_INPUT_TORQUE = int(oc.CmdId.SET_INPUT_TORQUE)
# read every snapshot: a 3.11 Enum member read from its class costs ~0.15 us
_NO_FAULT, _BUS_OFF = DriveFault.NONE, BusState.BUS_OFF


def open_can_bus(interface: str | None, channel: str | int | None,
                 bitrate: int | None = None) -> can.BusABC:
    """``can.Bus(...)``; None arguments fall back to python-can's own configuration
    (``CAN_INTERFACE`` / ``CAN_CHANNEL`` environment variables, ``~/.canrc``).

    Raises :class:`DeviceError` (one line) when the bus cannot be opened.
    """
    kwargs: dict[str, object] = {}
    if interface is not None:
        kwargs["interface"] = interface
    if channel is not None:
        kwargs["channel"] = channel
    if bitrate is not None:
        kwargs["bitrate"] = bitrate
    try:
        return can.Bus(**kwargs)  # type: ignore[arg-type]
    except (can.CanError, OSError, ValueError, ImportError, NotImplementedError) as exc:
        shown = "$CAN_CHANNEL" if channel is None else channel
        where = f"{interface or '$CAN_INTERFACE'} channel {shown}"
        hint = "check [devices.can]"
        if interface == "socketcan":
            hint += f" and that the link is up ('ip link show {channel}')"
        elif interface is None:
            hint = "set [devices.can] interface/channel or CAN_INTERFACE/CAN_CHANNEL"
        raise DeviceError(f"CAN bus {where} cannot be opened: {exc or type(exc).__name__}; "
                          f"{hint}") from exc


class _Node:
    """Mutable per-node state, guarded by the client's lock."""

    __slots__ = (
        "axis_error", "axis_state", "bus_current_a", "bus_frames", "bus_rx_time_s",
        "bus_voltage_v", "clamped", "encoder_bus_time_s", "encoder_frames", "encoder_rate",
        "encoder_rx_time_s", "encoder_stamp_s", "heartbeat_frames", "heartbeat_rate",
        "heartbeat_rx_time_s", "last_send_ok", "late_frames", "last_torque_nm", "malformed",
        "node_id", "pos_turns", "procedure_result", "send_errors", "torque_commands",
        "trajectory_done", "vel_turns_s",
    )

    def __init__(self, node_id: int, window_s: float) -> None:
        self.node_id = node_id
        self.axis_state: oc.AxisState | int | None = None
        self.axis_error = 0
        self.procedure_result: oc.ProcedureResult | int | None = None
        self.trajectory_done = False
        self.pos_turns: float | None = None
        self.vel_turns_s: float | None = None
        self.encoder_rx_time_s: float | None = None
        self.encoder_bus_time_s: float | None = None
        self.encoder_stamp_s: float | None = None
        self.heartbeat_rx_time_s: float | None = None
        self.bus_voltage_v: float | None = None
        self.bus_current_a: float | None = None
        self.bus_rx_time_s: float | None = None
        self.encoder_frames = self.heartbeat_frames = self.bus_frames = self.malformed = 0
        self.send_errors = self.torque_commands = self.clamped = self.late_frames = 0
        self.last_send_ok = True
        self.last_torque_nm: float | None = None
        self.encoder_rate = RateEstimator(window_s)
        self.heartbeat_rate = RateEstimator(window_s)


class CanDriveClient:
    """Client of the CANSimple drives ``config.nodes`` on ``bus``.

    :meth:`start` runs a reader thread (``bus.recv``); alternatively do not start it and let
    the loop's :class:`~onboard.drivers.io_poller.IoPoller` call :meth:`read_ready` when the
    bus's :meth:`fileno` is readable, or pass :meth:`on_message_received` to a
    ``can.Notifier``. Every public method is thread-safe.
    ``time_fn`` stamps receptions and judges timeouts (monotonic seconds by default).
    ``bus_time_fn`` is the clock of the interface's ``msg.timestamp`` (``time.time`` in
    python-can); None: encoder samples are stamped by reception only (lockstep).
    """

    def __init__(self, bus: can.BusABC, config: DriveClientConfig | None = None, *,
                 time_fn: Callable[[], float] = time.monotonic,
                 bus_time_fn: Callable[[], float] | None = time.time) -> None:
        self.bus = bus
        self.config = config or DriveClientConfig()
        self._time = time_fn
        self._bus_time = bus_time_fn
        self._health = BusHealthTracker(str(bus.channel_info))
        self._bus_stamped = 0  # encoder frames stamped by the interface's timestamp
        # the per-tick paths (snapshot, torque) take the condition's lock directly: the same
        # lock, without Condition's Python-level __enter__/__exit__
        self._lock = threading.RLock()
        self._cond = threading.Condition(self._lock)
        self._send_lock = threading.Lock()
        self._nodes = {n: _Node(n, self.config.rate_window_s) for n in self.config.nodes}
        self._frames = self._unknown = self._malformed = 0
        self._ignored = self._send_errors = self._receive_errors = 0
        self._other_nodes: set[int] = set()
        self._last_error: str | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._closed = False

    # -- lifecycle -------------------------------------------------------------------------

    def start(self) -> CanDriveClient:
        """Start the reader thread (idempotent)."""
        if self._thread is None:
            self._stop.clear()
            self._closed = False
            self._thread = threading.Thread(target=self._run, daemon=True,
                                            name=f"can-drives {self.bus.channel_info}")
            self._thread.start()
        return self

    def close(self, timeout_s: float = 2.0) -> None:
        """Stop the reader thread and wake every waiter; the bus is left open (idempotent)."""
        self._stop.set()
        thread, self._thread = self._thread, None
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout_s)
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    def __enter__(self) -> CanDriveClient:
        return self.start()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self.bus.recv(RECV_POLL_S)
            except Exception as exc:  # noqa: BLE001 - backends raise anything; never die
                if self._stop.is_set():
                    break
                with self._cond:
                    self._receive_errors += 1
                    self._last_error = f"receive failed: {exc}"
                    first = self._receive_errors == 1
                LOG.log(logging.WARNING if first else logging.DEBUG,
                        "CAN receive on %s failed: %s", self.bus.channel_info, exc)
                self._stop.wait(ERROR_BACKOFF_S)
                continue
            if msg is not None:
                self.on_message_received(msg)

    def fileno(self) -> int:
        """The bus's descriptor (raises NotImplementedError for a bus without one)."""
        return int(self.bus.fileno())

    def read_ready(self) -> bool:
        """Read the frames waiting on the bus without blocking (at most
        ``MAX_FRAMES_PER_READ``); False (counted) if the bus failed. For the loop's poller."""
        try:
            for _ in range(MAX_FRAMES_PER_READ):
                msg = self.bus.recv(0.0)
                if msg is None:
                    break
                self.on_message_received(msg)
        except Exception as exc:  # noqa: BLE001 - backends raise anything; never die
            with self._cond:
                self._receive_errors += 1
                self._last_error = f"receive failed: {exc}"
                first = self._receive_errors == 1
            LOG.log(logging.WARNING if first else logging.DEBUG,
                    "CAN receive on %s failed: %s", self.bus.channel_info, exc)
            return False
        return True

    # -- reception -------------------------------------------------------------------------

    def on_message_received(self, msg: can.Message) -> None:
        """Account for one received frame (the reader thread calls this; never raises)."""
        now = self._time()
        with self._cond:
            self._frames += 1
            if msg.is_error_frame:  # bus trouble, never a drive's data
                self._health.on_error_frame(msg.arbitration_id, msg.data)
                return
            self._health.on_valid_frame()
            if msg.is_extended_id or msg.is_fd:
                self._unknown += 1
                return
            if msg.is_remote_frame:  # a request (ours echoed, or another host's)
                self._ignored += 1
                return
            arb = msg.arbitration_id
            result = oc.decode(arb, msg.data)
            node = self._nodes.get(oc.split_id(arb)[0])
            if isinstance(result, oc.DecodeError):
                if result.reason in (oc.DecodeReason.BAD_LENGTH, oc.DecodeReason.NON_FINITE):
                    self._malformed += 1
                    if node is not None:
                        node.malformed += 1
                else:
                    self._unknown += 1
                return
            if node is None:
                if isinstance(result, oc.Heartbeat):
                    self._other_nodes.add(oc.split_id(arb)[0])
                self._ignored += 1
                return
            self._apply(node, result, now, msg.timestamp)

    def _apply(self, node: _Node, msg: oc.Message | oc.RemoteRequest, now: float,
               bus_time_s: float) -> None:
        if isinstance(msg, oc.GetEncoderEstimates):
            last = node.encoder_rx_time_s
            if last is not None and now - last > self.config.encoder_late_s:
                node.late_frames += 1
            node.pos_turns, node.vel_turns_s = msg.pos_turns, msg.vel_turns_s
            node.encoder_rx_time_s, node.encoder_bus_time_s = now, bus_time_s
            node.encoder_stamp_s = now - self._bus_delay_s(bus_time_s)
            node.encoder_frames += 1
            node.encoder_rate.add(now)
            self._cond.notify_all()
        elif isinstance(msg, oc.Heartbeat):
            node.axis_error, node.axis_state = msg.axis_error, msg.axis_state
            node.procedure_result, node.trajectory_done = msg.procedure_result, msg.trajectory_done
            node.heartbeat_rx_time_s = now
            node.heartbeat_frames += 1
            node.heartbeat_rate.add(now)
        elif isinstance(msg, oc.GetBusVoltageCurrent):
            node.bus_voltage_v, node.bus_current_a = msg.bus_voltage_v, msg.bus_current_a
            node.bus_rx_time_s = now
            node.bus_frames += 1
        else:  # host -> drive commands from another host, other Get_* answers
            self._ignored += 1

    def _bus_delay_s(self, bus_time_s: float) -> float:
        """How long a frame waited between the interface's timestamp and its reception here;
        0 when the interface gives none of the ``bus_time_fn`` clock (a device's own clock,
        a replayed log: the stamp is then implausible and reception time is used)."""
        if self._bus_time is None or not bus_time_s:
            return 0.0
        delay = self._bus_time() - bus_time_s
        if not -BUS_STAMP_TOLERANCE_S <= delay <= MAX_BUS_DELAY_S:
            return 0.0
        self._bus_stamped += 1
        return max(0.0, delay)

    def bus_health(self) -> CanBusHealth:
        """The bus's state as its error frames and ``bus.state`` reported it."""
        with self._lock:
            return self._health.health()

    def poll_bus_state(self) -> None:
        """Read ``bus.state`` where the interface implements it (a driver call: call it
        rarely, not every tick); error frames need no polling."""
        if not reports_state(self.bus):
            return
        try:
            state = self.bus.state
        except Exception as exc:  # noqa: BLE001 - backends raise anything; never die
            LOG.debug("CAN bus state of %s unreadable: %s", self.bus.channel_info, exc)
            return
        with self._lock:
            self._health.on_python_can_state(state)

    # -- snapshots -------------------------------------------------------------------------

    def snapshot(self, node_id: int) -> DriveSnapshot:
        """Latest values and health of one configured node."""
        with self._lock:
            return self._snapshot(self._node(node_id), self._time())

    def snapshot_list(self, node_ids: tuple[int, ...]) -> list[DriveSnapshot]:
        """Snapshots of ``node_ids``, in that order, taken at the same instant (the tick's:
        one lock and one clock reading for all)."""
        nodes = [self._node(n) for n in node_ids]
        with self._lock:
            now = self._time()
            return [self._snapshot(node, now) for node in nodes]

    def snapshots(self) -> dict[int, DriveSnapshot]:
        """Snapshots of every configured node, taken at the same instant."""
        with self._cond:
            now = self._time()
            return {n: self._snapshot(st, now) for n, st in self._nodes.items()}

    def bus_stats(self) -> DriveBusStats:
        """Bus-wide counters."""
        with self._cond:
            return DriveBusStats(
                frames=self._frames, unknown_frames=self._unknown,
                malformed_frames=self._malformed, error_frames=self._health.error_frames,
                ignored_frames=self._ignored, other_nodes=frozenset(self._other_nodes),
                send_errors=self._send_errors, receive_errors=self._receive_errors,
                last_error=self._last_error, bus_stamped_frames=self._bus_stamped)

    def wait_for_encoder(self, node_id: int, timeout_s: float,
                         after_frames: int | None = None) -> DriveSnapshot | None:
        """Block until node ``node_id`` has received more than ``after_frames`` encoder
        estimates (default: the count now, i.e. the NEXT frame); return the snapshot then, or
        None on timeout (real time) or when the client is closed. Passing the previous
        snapshot's ``encoder_frames`` never misses a frame that arrived in between."""
        with self._cond:
            node = self._node(node_id)
            target = node.encoder_frames if after_frames is None else after_frames
            if not self._cond.wait_for(
                    lambda: node.encoder_frames > target or self._closed, timeout_s):
                return None
            if node.encoder_frames <= target:
                return None
            return self._snapshot(node, self._time())

    def encoder_frames(self, node_id: int) -> int:
        """How many encoder estimates node ``node_id`` has sent (cheap: no snapshot)."""
        with self._cond:
            return self._node(node_id).encoder_frames

    def wait_for_encoder_count(self, node_id: int, timeout_s: float, after_frames: int) -> int:
        """As :meth:`wait_for_encoder` without building a snapshot (the lockstep clock's wait,
        every tick): the node's encoder frame count once it exceeds ``after_frames``, else
        (timeout, closed) ``after_frames`` or less."""
        with self._cond:
            node = self._node(node_id)
            if node.encoder_frames <= after_frames and not self._closed:
                self._cond.wait_for(
                    lambda: node.encoder_frames > after_frames or self._closed, timeout_s)
            return node.encoder_frames

    def wait_for_any_encoder(self, after_frames: dict[int, int], timeout_s: float) -> bool:
        """Block until any node ``n`` of ``after_frames`` has received more than
        ``after_frames[n]`` encoder estimates; False on timeout (real time) or close."""
        with self._cond:
            nodes = [(self._node(n), count) for n, count in after_frames.items()]

            def arrived() -> bool:
                return any(node.encoder_frames > count for node, count in nodes)

            if not arrived() and not self._closed:
                self._cond.wait_for(lambda: arrived() or self._closed, timeout_s)
            return arrived()

    def _node(self, node_id: int) -> _Node:
        node = self._nodes.get(node_id)
        if node is None:
            raise CommandError(f"drive node {node_id!r} is not configured (configured: "
                               f"{list(self._nodes)}); check [devices] drives")
        return node

    def _snapshot(self, n: _Node, now: float) -> DriveSnapshot:
        cfg, faults = self.config, _NO_FAULT
        if n.heartbeat_rx_time_s is None or now - n.heartbeat_rx_time_s > cfg.heartbeat_timeout_s:
            faults |= DriveFault.HEARTBEAT_TIMEOUT
        if n.encoder_rx_time_s is None or now - n.encoder_rx_time_s > cfg.encoder_timeout_s:
            faults |= DriveFault.ENCODER_TIMEOUT
        if n.axis_error:
            faults |= DriveFault.AXIS_ERROR
        if not n.last_send_ok:
            faults |= DriveFault.SEND_FAILED
        if self._health.state is _BUS_OFF:
            faults |= DriveFault.BUS_OFF
        found = bool(n.encoder_frames or n.heartbeat_frames or n.bus_frames)
        return DriveSnapshot(  # positional, in field order: keywords cost twice the tuple
            n.node_id, now, found, n.axis_state, n.axis_error, n.procedure_result,
            n.trajectory_done, n.pos_turns, n.vel_turns_s, n.encoder_rx_time_s,
            n.encoder_bus_time_s, n.heartbeat_rx_time_s, n.bus_voltage_v, n.bus_current_a,
            n.bus_rx_time_s, n.encoder_frames, n.heartbeat_frames, n.bus_frames, n.malformed,
            n.send_errors, n.torque_commands, n.clamped, n.last_torque_nm,
            n.encoder_rate.rate_hz(now), n.heartbeat_rate.rate_hz(now), faults, n.late_frames,
            n.encoder_stamp_s)

    # -- commands --------------------------------------------------------------------------

    def set_input_torque(self, node_id: int, torque_nm: float) -> bool:
        """Send Set_Input_Torque, clamped to +-``config.torque_limit_nm``.

        Raises :class:`CommandError` (nothing sent) for a NaN/infinite torque. Returns False
        when the bus refused the frame (counted in ``send_errors``)."""
        node = self._node(node_id)
        try:
            value = float(torque_nm)
        except (TypeError, ValueError):
            value = math.nan
        if not math.isfinite(value):
            raise CommandError(f"torque {torque_nm!r} N m for drive {node_id} refused: not a "
                               "finite number (controller fault?); send a finite torque or estop")
        limit = self.config.torque_limit_nm
        clamped = min(max(value, -limit), limit)
        with self._lock:
            node.torque_commands += 1
            node.clamped += int(clamped != value)
            node.last_torque_nm = clamped
        # the frame ``_send(node, oc.SetInputTorque(clamped))`` builds, without the message
        # object and encode's checks (the node is configured, the clamped torque finite): every
        # tick. A new can.Message per frame: a bus may keep the one it was given.
        return self._transmit(node, can.Message(
            arbitration_id=node.node_id << 5 | _SET_INPUT_TORQUE,
            data=oc.input_torque_data(clamped), is_extended_id=False))

    def set_axis_state(self, node_id: int, state: oc.AxisState | int) -> bool:
        """Send Set_Axis_State (e.g. ``AxisState.CLOSED_LOOP_CONTROL``, ``IDLE``)."""
        return self._send(self._node(node_id), oc.SetAxisState(state))

    def set_controller_mode(self, node_id: int,
                            control_mode: oc.ControlMode | int = oc.ControlMode.TORQUE_CONTROL,
                            input_mode: oc.InputMode | int = oc.InputMode.PASSTHROUGH) -> bool:
        """Send Set_Controller_Mode (default torque control, passthrough input)."""
        return self._send(self._node(node_id), oc.SetControllerMode(control_mode, input_mode))

    def clear_errors(self, node_id: int, identify: bool = False) -> bool:
        """Send Clear_Errors (``identify`` blinks the drive's LED)."""
        return self._send(self._node(node_id), oc.ClearErrors(identify))

    def estop(self, node_id: int) -> bool:
        """Send Estop: the drive disarms with ESTOP_REQUESTED."""
        return self._send(self._node(node_id), oc.Estop())

    def estop_all(self) -> bool:
        """Estop every configured node; True only if every frame was sent."""
        return all([self.estop(n) for n in self._nodes])

    def request_bus_voltage(self, node_id: int) -> bool:
        """Ask for Get_Bus_Voltage_Current with a remote (RTR) frame; the answer updates
        ``bus_voltage_v`` / ``bus_current_a`` of the snapshot."""
        node = self._node(node_id)
        arb, dlc = oc.encode_request(oc.CmdId.GET_BUS_VOLTAGE_CURRENT, node_id)
        frame = can.Message(arbitration_id=arb, is_extended_id=False, is_remote_frame=True,
                            dlc=dlc)
        return self._transmit(node, frame)

    def _send(self, node: _Node, msg: oc.Message) -> bool:
        arb, data = oc.encode(msg, node.node_id)
        return self._transmit(node, can.Message(arbitration_id=arb, data=data,
                                                is_extended_id=False))

    def _transmit(self, node: _Node, frame: can.Message) -> bool:
        try:
            with self._send_lock:
                self.bus.send(frame, timeout=self.config.send_timeout_s)
        except (can.CanError, OSError, ValueError) as exc:
            with self._cond:
                self._send_errors += 1
                node.send_errors += 1
                node.last_send_ok = False
                self._last_error = f"send to drive {node.node_id} failed: {exc}"
            return False
        if not node.last_send_ok:
            with self._cond:
                node.last_send_ok = True
        return True
