"""The python-can interface of the virtual CAN bus: a client of :class:`VirtualCanHub`."""

from __future__ import annotations

import contextlib
import errno
import logging
import math
import os
import select
import socket
import threading
import time
from collections.abc import Sequence
from typing import Any

import can
from can.bus import CanProtocol
from can.typechecking import AutoDetectedConfig, CanFilters

from sim_bridge.vcan import wire
from sim_bridge.vcan.hub import VirtualCanHub

LOG = logging.getLogger(__name__)

_READ_EVENTS = select.POLLIN | select.POLLPRI | select.POLLERR | select.POLLHUP
_WRITE_EVENTS = select.POLLOUT | select.POLLERR | select.POLLHUP


class VirtualCanBus(can.BusABC):
    """A CAN bus shared by every process on this machine through a loopback hub.

    Every bus sees every frame the others send, in one bus order; its own frames only with
    ``receive_own_messages=True`` (returned with ``is_rx=False``, in bus order). Timestamps are
    the receive time on this host (``time.time()``). ``can_filters`` are applied in software.

    :param channel: the hub: ``"127.0.0.1:PORT"``, ``"PORT"``, a name (hashed onto a port, see
        :func:`sim_bridge.vcan.wire.parse_channel`) or None for 127.0.0.1:29536.
    :param receive_own_messages: also receive the frames this bus sends.
    :param fd: allow CAN FD frames (otherwise FD frames are refused on send, skipped on receive).
    :param start_hub: if no hub answers, start one in this process; it lives until this bus
        shuts down (other clients then lose their connection).
    :param connect_timeout: seconds to wait for the hub's WELCOME.
    :raises can.CanInitializationError: if the channel is bad or the hub cannot be reached.
    """

    def __init__(self, channel: Any = None, can_filters: CanFilters | None = None,
                 receive_own_messages: bool = False, fd: bool = False, start_hub: bool = False,
                 connect_timeout: float = 2.0, **kwargs: Any) -> None:
        try:
            host, port = wire.parse_channel(channel)
        except ValueError as exc:
            raise can.CanInitializationError(str(exc)) from None
        self._address = (host, port)
        self._channel_name = f"{host}:{port}"
        self.channel_info = f"spherepilot_vcan {self._channel_name}"
        self._fd = bool(fd)
        self._can_protocol = CanProtocol.CAN_FD if self._fd else CanProtocol.CAN_20
        self._own_hub: VirtualCanHub | None = None
        self._send_lock = threading.Lock()
        self._rx = bytearray(wire.FD_SIZE)
        self._rxview = memoryview(self._rx)
        self._rxlen = 0
        #: frames the hub dropped for this bus because it did not read fast enough
        self.dropped_frames = 0
        #: the sender's time.time() of the last frame received
        self.last_sender_timestamp = 0.0
        self._warned_at = -math.inf
        self._sock = self._open(bool(receive_own_messages), start_hub, connect_timeout)
        try:
            self._rpoll = select.poll()
            self._rpoll.register(self._sock, _READ_EVENTS)
            self._wpoll = select.poll()
            self._wpoll.register(self._sock, _WRITE_EVENTS)
            super().__init__(channel=self._channel_name, can_filters=can_filters, **kwargs)
        except BaseException:
            self._close_socket()
            raise

    # -- connection ----------------------------------------------------------------------

    def _open(self, own: bool, start_hub: bool, timeout: float) -> socket.socket:
        try:
            return self._connect(own, timeout)
        except can.CanInitializationError as exc:
            refused = isinstance(exc.__cause__, ConnectionRefusedError)
            if not (start_hub and refused):
                raise
        try:
            self._own_hub = VirtualCanHub(port=self._address[1]).start()
        except can.CanInitializationError as exc:  # another process won the race: use its hub
            cause = exc.__cause__
            if not (isinstance(cause, OSError) and cause.errno == errno.EADDRINUSE):
                raise
        return self._connect(own, timeout)

    def _connect(self, own: bool, timeout: float) -> socket.socket:
        host, port = self._address
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            sock.settimeout(timeout)
            try:
                sock.connect((host, port))
            except OSError as exc:
                raise can.CanInitializationError(
                    f"no vcan hub at {host}:{port} ({exc.strerror or exc}); start one with "
                    f"'python -m sim_bridge.vcan --port {port}' or pass start_hub=True"
                ) from exc
            name = str(os.getpid()).encode()[:8]
            sock.sendall(wire.control_record(wire.HELLO, wire.HELLO_OWN if own else 0,
                                             payload=name))
            welcome = _recv_exactly(sock, wire.REC_SIZE)
            if welcome is None:
                raise can.CanInitializationError(
                    f"{host}:{port} is not a vcan hub (no WELCOME within {timeout} s)")
            kind, _flags, _dlc, version, magic, _ts, payload = wire.REC.unpack(welcome)
            if kind != wire.WELCOME or magic != wire.MAGIC:
                raise can.CanInitializationError(f"{host}:{port} is not a vcan hub")
            if version != wire.VERSION:
                raise can.CanInitializationError(
                    f"vcan hub at {host}:{port} speaks protocol {version}, this client "
                    f"{wire.VERSION}; run hub and clients from the same SpherePilot version")
            self.client_id = int.from_bytes(payload[:4], "little")
            sock.setblocking(False)
            return sock
        except BaseException:
            sock.close()
            raise

    # -- python-can hooks ----------------------------------------------------------------

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Put one frame on the bus; raise InvalidFrameError (a CanOperationError) if it is
        malformed, CanOperationError if the hub is gone or did not take it within timeout."""
        if self._is_shutdown:
            raise can.CanOperationError("send on a vcan bus that is shut down")
        record = wire.encode_frame(msg, self._fd)
        with self._send_lock:
            self._write(record, timeout)

    def send_batch(self, msgs: Sequence[can.Message], timeout: float | None = None) -> None:
        """Put several frames on the bus, in order, with one socket write (one wake-up of the
        hub and of every reader instead of one per frame). Same checks and errors as
        :meth:`send`; nothing is sent if any frame is malformed."""
        if self._is_shutdown:
            raise can.CanOperationError("send on a vcan bus that is shut down")
        records = b"".join([wire.encode_frame(msg, self._fd) for msg in msgs])
        if records:
            with self._send_lock:
                self._write(records, timeout)

    def _write(self, record: bytes, timeout: float | None) -> None:
        view = memoryview(record)
        deadline = None if timeout is None else time.monotonic() + timeout
        sent = 0
        while True:
            try:
                sent += self._sock.send(view[sent:])
            except BlockingIOError:
                pass
            except OSError as exc:
                raise can.CanOperationError(f"vcan send failed, hub connection lost: {exc}",
                                            exc.errno) from exc
            if sent == len(record):
                return
            # a record is never left half-written: the timeout only applies before its start
            wait_ms = None if deadline is None or sent else _ms(deadline - time.monotonic())
            if not self._wpoll.poll(wait_ms) and sent == 0 and wait_ms is not None:
                raise can.CanOperationError(
                    f"vcan send timed out after {timeout} s: the hub is not reading")

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if self._is_shutdown:
            raise can.CanOperationError("recv on a vcan bus that is shut down")
        deadline = None if timeout is None else time.monotonic() + timeout
        while self._read_record(deadline):
            kind = self._rx[0]
            if kind == wire.FRAME or (kind == wire.FRAME_FD and self._fd):
                msg = wire.decode_frame(self._rx, time.time(), self._channel_name)
                self.last_sender_timestamp = wire.REC.unpack_from(self._rx)[5]
                return msg, False
            if kind == wire.DROPPED:
                lost = wire.REC.unpack_from(self._rx)[4]
                self.dropped_frames += lost
                now = time.monotonic()
                level = logging.WARNING if now - self._warned_at > 1.0 else logging.DEBUG
                self._warned_at = now if level == logging.WARNING else self._warned_at
                LOG.log(level, "%s: the hub dropped %d frames, %d in all (this process reads "
                        "too slowly)", self.channel_info, lost, self.dropped_frames)
            elif kind != wire.FRAME_FD:  # FD frames are skipped by a classic bus
                raise can.CanOperationError(f"vcan protocol error: record kind {kind}")
        return None, False

    def _read_record(self, deadline: float | None) -> bool:
        """Fill self._rx with one whole record; False on timeout (keeps a partial record)."""
        while True:
            have = self._rxlen
            need = wire.REC_SIZE
            if have >= wire.REC_SIZE:
                need = wire.RECORD_SIZES.get(self._rx[0], 0)
                if not need:
                    raise can.CanOperationError(f"vcan protocol error: kind {self._rx[0]}")
                if have >= need:
                    self._rxlen = 0
                    return True
            try:
                n = self._sock.recv_into(self._rxview[have:need])
            except BlockingIOError:
                wait_ms = None
                if deadline is not None:
                    wait_ms = _ms(deadline - time.monotonic())
                    if wait_ms <= 0:
                        return False
                self._rpoll.poll(wait_ms)
                continue
            except OSError as exc:
                if self._is_shutdown:
                    raise can.CanOperationError("vcan bus was shut down") from None
                raise can.CanOperationError(f"vcan receive failed: {exc}", exc.errno) from exc
            if n == 0:
                what = "was shut down" if self._is_shutdown else "lost its hub (connection closed)"
                raise can.CanOperationError(f"{self.channel_info} {what}")
            self._rxlen = have + n

    def fileno(self) -> int:
        """The socket; readable exactly when recv(0) can make progress (no user-space queue)."""
        return self._sock.fileno()

    def shutdown(self) -> None:
        """Close the connection (and the hub this bus started, if any); idempotent."""
        if self._is_shutdown:
            return
        super().shutdown()
        self._close_socket()
        if self._own_hub is not None:
            self._own_hub.stop()
            self._own_hub = None

    def _close_socket(self) -> None:
        with contextlib.suppress(OSError):
            self._sock.shutdown(socket.SHUT_RDWR)  # wakes a thread blocked in recv()
        self._sock.close()

    @staticmethod
    def _detect_available_configs() -> Sequence[AutoDetectedConfig]:
        """The default hub (127.0.0.1:29536) if one is listening."""
        try:
            with socket.create_connection((wire.LOOPBACK, wire.DEFAULT_PORT), timeout=0.2):
                pass
        except OSError:
            return []
        return [{"interface": wire.INTERFACE_NAME,
                 "channel": f"{wire.LOOPBACK}:{wire.DEFAULT_PORT}"}]


def _ms(seconds: float) -> int:
    """Poll timeout in whole milliseconds, rounded up so a wait never ends early."""
    return max(0, math.ceil(seconds * 1000.0))


def _recv_exactly(sock: socket.socket, n: int) -> bytes | None:
    """n bytes from a blocking socket with a timeout; None on timeout or EOF."""
    buf = bytearray()
    try:
        while len(buf) < n:
            chunk = sock.recv(n - len(buf))
            if not chunk:
                return None
            buf += chunk
    except OSError:  # timeout, reset
        return None
    return bytes(buf)
