"""The vcan hub INSIDE the process that uses it: the simulator's own bus, without a hop.

:class:`HubMemberBus` is a python-can bus that is at once the hub of the virtual CAN bus (other
processes connect to :attr:`HubMemberBus.channel` with ``interface="spherepilot_vcan"``, as to
``python -m sim_bridge.vcan``) and a member of it, driven by its owner's loop instead of a
thread: ``recv(timeout)`` serves the hub (accepts, handshakes, forwards every client's frames to
the others, flushes their queues) while it waits, and returns the frames the clients sent;
``send``/``send_batch`` queue frames straight onto the clients' sockets (one ``send`` per
client per batch). A frame from a client therefore reaches this process in ONE socket hop
instead of two (client -> hub -> member), and the owner's frames reach the clients in one.

Bus semantics are the hub's (:mod:`sim_bridge.vcan.hub`): one bus order, a slow client's newest
frames dropped and reported to it, never a stalled owner. Clients' frames to each other are
forwarded while the owner waits in ``recv``; between two calls (the owner computing) they wait
in the kernel's socket buffers. Classic CAN only (FD records from clients are not returned).
"""

from __future__ import annotations

import itertools
import time
from collections import deque
from collections.abc import Sequence
from typing import Any

import can
from can.bus import CanProtocol

from sim_bridge.vcan import wire
from sim_bridge.vcan.hub import DEFAULT_MAX_QUEUE_BYTES, VirtualCanHub, _Client


class _MemberHub(VirtualCanHub):
    """A hub without a thread that also delivers every client's classic frames to ``inbox``."""

    def __init__(self, port: int, max_queue_bytes: int) -> None:
        super().__init__(port=port, max_queue_bytes=max_queue_bytes)
        self.inbox: deque[bytes] = deque()
        self.inbox_limit = max_queue_bytes // wire.REC_SIZE
        self.inbox_dropped = 0

    def _broadcast(self, sender: _Client | None, chunk: bytes, ends: list[int]) -> None:
        super()._broadcast(sender, chunk, ends)
        if sender is None:
            return
        inbox, start = self.inbox, 0
        for end in ends:
            if chunk[start] == wire.FRAME:
                if len(inbox) < self.inbox_limit:
                    inbox.append(chunk[start:end])
                else:
                    self.inbox_dropped += 1
            start = end

    def serve(self, timeout_s: float | None) -> None:
        """Serve the sockets until a client's frame is in the inbox or ``timeout_s`` passed
        (None: wait for one; 0: only what is ready now)."""
        sel = self._sel
        assert sel is not None
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            self._handle(sel.select(left))
            if self.inbox or left == 0.0:
                return

    def open(self) -> None:
        """Listen (raise CanInitializationError)."""
        self._listen()

    def close(self) -> None:
        """Close every client and the listening socket."""
        self._close_all()


class HubMemberBus(can.BusABC):
    """The hub of a virtual CAN bus and this process's python-can bus on it (module docstring).

    :param port: the hub's TCP port on 127.0.0.1 (0: a free one; read :attr:`channel`).
    :param max_queue_bytes: per-client output queue before that client's frames are dropped.
    :raises can.CanInitializationError: if the port cannot be listened on.
    """

    def __init__(self, port: int = 0, max_queue_bytes: int = DEFAULT_MAX_QUEUE_BYTES,
                 **kwargs: Any) -> None:
        self._hub = _MemberHub(port, max_queue_bytes)
        self._hub.open()
        self.channel_info = f"spherepilot_vcan hub {self._hub.channel} (in this process)"
        self._can_protocol = CanProtocol.CAN_20
        super().__init__(channel=self._hub.channel, **kwargs)

    @property
    def channel(self) -> str:
        """What other processes pass as ``channel`` with ``interface="spherepilot_vcan"``."""
        return self._hub.channel

    @property
    def dropped_frames(self) -> int:
        """Clients' frames not taken because this process had not read the earlier ones."""
        return self._hub.inbox_dropped

    def stats(self) -> dict[str, object]:
        """The hub's counters (:meth:`VirtualCanHub.stats`)."""
        return self._hub.stats()

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Put one frame on the bus (never blocks; ``timeout`` is ignored: a client that does
        not read loses frames, as on the hub). Raise InvalidFrameError if it is malformed."""
        self.send_batch((msg,))

    def send_batch(self, msgs: Sequence[can.Message], timeout: float | None = None) -> None:
        """Put several frames on the bus in order, ONE socket write per client; nothing is sent
        if any frame is malformed."""
        if self._is_shutdown:
            raise can.CanOperationError("send on a vcan bus that is shut down")
        records = [wire.encode_frame(msg, False) for msg in msgs]
        if records:
            self._hub._broadcast(None, b"".join(records),
                                 list(itertools.accumulate(map(len, records))))

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if self._is_shutdown:
            raise can.CanOperationError("recv on a vcan bus that is shut down")
        inbox = self._hub.inbox
        if not inbox:
            self._hub.serve(timeout)
        if inbox:
            return wire.decode_frame(inbox.popleft(), time.time(), self._hub.channel), False
        return None, False

    def shutdown(self) -> None:
        """Close the hub: every client loses its connection; idempotent."""
        if self._is_shutdown:
            return
        super().shutdown()
        self._hub.close()
