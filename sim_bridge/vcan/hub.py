"""The hub of the virtual CAN bus: one thread that serialises every frame to every client.

Clients connect over TCP on 127.0.0.1, say HELLO, get WELCOME, then stream fixed records
(:mod:`sim_bridge.vcan.wire`). Frames are forwarded in the order the hub reads them, which is the
bus order every client sees. Each client has a bounded output queue (``max_queue_bytes``, on top
of the kernel's socket buffers): when a client does not read and its queue is full, the newest
frames for it are dropped, counted (``stats()``), and reported to it by a DROPPED record, so a
slow client never stalls the others.
"""

from __future__ import annotations

import bisect
import contextlib
import errno
import logging
import selectors
import socket
import threading
from dataclasses import dataclass, field
from types import TracebackType

import can

from sim_bridge.vcan import wire

LOG = logging.getLogger(__name__)

DEFAULT_MAX_QUEUE_BYTES = 256 * 1024  # about 10 900 classic frames per client
RECV_CHUNK = 256 * 1024
_LISTENER = "listener"
_WAKE = "wake"


@dataclass(eq=False, slots=True)
class _Client:
    """Hub-side state of one connection."""

    sock: socket.socket
    client_id: int
    peer: str
    name: str = ""
    registered: bool = False
    receive_own: bool = False
    alive: bool = True
    writing: bool = False
    dropping: bool = False
    inbuf: bytearray = field(default_factory=bytearray)
    out: bytearray = field(default_factory=bytearray)
    frames_in: int = 0
    frames_out: int = 0
    dropped: int = 0
    unreported: int = 0


class VirtualCanHub:
    """A loopback TCP hub for :class:`~sim_bridge.vcan.VirtualCanBus` clients.

    ``port=0`` picks a free port (read it from :attr:`address` or :attr:`channel` after
    :meth:`start`). ``socket_buffer_bytes`` sets SO_SNDBUF of the hub's client sockets (None:
    the OS default), which bounds how many frames wait in the kernel for a slow client.
    """

    def __init__(self, port: int = 0, max_queue_bytes: int = DEFAULT_MAX_QUEUE_BYTES,
                 socket_buffer_bytes: int | None = None) -> None:
        if not 0 <= port < 65536:
            raise ValueError(f"hub port must be in 0..65535, not {port}")
        if max_queue_bytes < wire.FD_SIZE:
            raise ValueError(f"max_queue_bytes must be at least {wire.FD_SIZE}")
        self._port = port
        self._max_queue = max_queue_bytes
        self._sndbuf = socket_buffer_bytes
        self._lock = threading.Lock()
        self._clients: dict[int, _Client] = {}
        self._members: tuple[_Client, ...] = ()  # registered clients, in join order
        self._next_id = 1
        self._frames_in = 0
        # one receive buffer for the hub thread: recv(256 KiB) would mmap a fresh one each call
        self._rxbuf = bytearray(RECV_CHUNK)
        self._rxview = memoryview(self._rxbuf)
        self._thread: threading.Thread | None = None
        self._stopping = False
        self._listener: socket.socket | None = None
        self._sel: selectors.BaseSelector | None = None
        self._wake_r: socket.socket | None = None
        self._wake_w: socket.socket | None = None

    # -- lifecycle -----------------------------------------------------------------------

    def start(self) -> VirtualCanHub:
        """Listen on 127.0.0.1 and start the hub thread; raise CanInitializationError."""
        if self._thread is not None:
            return self
        self._listen()
        self._thread = threading.Thread(target=self._run, name=f"vcan-hub-{self._port}",
                                        daemon=True)
        self._thread.start()
        LOG.info("vcan hub listening on %s", self.channel)
        return self

    def _listen(self) -> None:
        """Open the listening socket, the wake-up pair and the selector."""
        self._stopping = False
        lsock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            lsock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            lsock.bind((wire.LOOPBACK, self._port))
            lsock.listen(64)
            lsock.setblocking(False)
        except OSError as exc:
            lsock.close()
            hint = "; is a hub already running there?" if exc.errno == errno.EADDRINUSE else ""
            raise can.CanInitializationError(
                f"vcan hub cannot listen on {wire.LOOPBACK}:{self._port}: {exc.strerror}{hint}"
            ) from exc
        self._listener = lsock
        self._port = lsock.getsockname()[1]
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._sel = selectors.DefaultSelector()
        self._sel.register(lsock, selectors.EVENT_READ, _LISTENER)
        self._sel.register(self._wake_r, selectors.EVENT_READ, _WAKE)

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the thread and close every socket; safe to call more than once."""
        thread, self._thread = self._thread, None
        if thread is None:
            return
        self._stopping = True
        if self._wake_w is not None:
            with contextlib.suppress(OSError):
                self._wake_w.send(b"x")
        thread.join(timeout)
        self._close_all()

    def _close_all(self) -> None:
        for client in list(self._clients.values()):
            self._close(client, "hub stopped")
        for sock in (self._listener, self._wake_r, self._wake_w):
            if sock is not None:
                sock.close()
        if self._sel is not None:
            self._sel.close()
        LOG.info("vcan hub on 127.0.0.1:%d stopped", self._port)

    def __enter__(self) -> VirtualCanHub:
        return self.start()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()

    @property
    def address(self) -> tuple[str, int]:
        """(host, port) the hub listens on (the real port once started with port 0)."""
        return wire.LOOPBACK, self._port

    @property
    def channel(self) -> str:
        """Channel string for ``can.Bus(interface="spherepilot_vcan", channel=...)``."""
        return f"{wire.LOOPBACK}:{self._port}"

    @property
    def running(self) -> bool:
        """True between start() and stop()."""
        return self._thread is not None and self._thread.is_alive()

    def stats(self) -> dict[str, object]:
        """Counters: frames read, and per connected client frames in/out and dropped."""
        with self._lock:
            clients = [
                {"id": c.client_id, "name": c.name, "peer": c.peer, "frames_in": c.frames_in,
                 "frames_out": c.frames_out, "dropped": c.dropped, "queued_bytes": len(c.out)}
                for c in self._clients.values() if c.registered
            ]
        return {"channel": self.channel, "frames_in": self._frames_in, "clients": clients}

    # -- hub thread ----------------------------------------------------------------------

    def _run(self) -> None:
        sel = self._sel
        assert sel is not None
        try:
            while not self._stopping:
                self._handle(sel.select())
        except Exception:  # pragma: no cover - a bug; log it rather than die silently
            LOG.exception("vcan hub thread crashed")

    def _handle(self, events: list[tuple[selectors.SelectorKey, int]]) -> None:
        """Serve what ``select`` reported: new connections, clients' records, their output."""
        for key, mask in events:
            data = key.data
            if data is _LISTENER:
                self._accept()
            elif data is _WAKE:
                with contextlib.suppress(OSError):
                    self._wake_r.recv(64)  # type: ignore[union-attr]
            else:
                if mask & selectors.EVENT_READ and data.alive:
                    self._on_readable(data)
                if mask & selectors.EVENT_WRITE and data.alive:
                    self._flush(data)

    def _accept(self) -> None:
        assert self._listener is not None and self._sel is not None
        while True:
            try:
                sock, peer = self._listener.accept()
            except BlockingIOError:
                return
            except OSError as exc:
                LOG.warning("vcan hub accept failed: %s", exc)
                return
            sock.setblocking(False)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            if self._sndbuf is not None:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, self._sndbuf)
            client = _Client(sock, self._next_id, f"{peer[0]}:{peer[1]}")
            self._next_id += 1
            with self._lock:
                self._clients[client.client_id] = client
            self._sel.register(sock, selectors.EVENT_READ, client)

    def _on_readable(self, c: _Client) -> None:
        try:
            got = c.sock.recv_into(self._rxbuf)
        except BlockingIOError:
            return
        except OSError as exc:
            self._close(c, f"receive error: {exc}")
            return
        if not got:
            self._close(c, "disconnected")
            return
        buf = c.inbuf
        buf += self._rxview[:got]
        off, n = 0, len(buf)
        if not c.registered:
            if n < wire.REC_SIZE:
                return
            if not self._handshake(c, buf):
                return
            off = wire.REC_SIZE
        start, ends = off, []
        while off + wire.REC_SIZE <= n:
            kind = buf[off]
            if kind == wire.FRAME:
                size = wire.REC_SIZE
            elif kind == wire.FRAME_FD:
                size = wire.FD_SIZE
            else:
                self._close(c, f"protocol error: record kind {kind}")
                return
            if off + size > n:
                break
            off += size
            ends.append(off - start)
        if ends:
            self._broadcast(c, bytes(memoryview(buf)[start:off]), ends)
        del buf[:off]

    def _handshake(self, c: _Client, buf: bytearray) -> bool:
        kind, flags, _dlc, version, magic, _ts, payload = wire.REC.unpack_from(buf)
        if kind != wire.HELLO or magic != wire.MAGIC:
            self._close(c, "not a vcan client (bad HELLO)")
            return False
        c.out += wire.control_record(wire.WELCOME, value=wire.MAGIC,
                                     payload=c.client_id.to_bytes(4, "little"))
        if version != wire.VERSION:
            self._flush(c)
            self._close(c, f"protocol version {version}, hub speaks {wire.VERSION}")
            return False
        c.name = payload.rstrip(b"\0").decode(errors="replace")
        c.receive_own = bool(flags & wire.HELLO_OWN)
        c.registered = True
        self._members = (*self._members, c)
        self._flush(c)
        LOG.debug("vcan client %d (%s, %s) joined", c.client_id, c.name, c.peer)
        return True

    def _broadcast(self, sender: _Client | None, chunk: bytes, ends: list[int]) -> None:
        """Queue ``chunk`` (records ending at ``ends``) for every member but its sender (None:
        the hub's own process, :class:`~sim_bridge.vcan.local.HubMemberBus`)."""
        n = len(ends)
        self._frames_in += n
        if sender is not None:
            sender.frames_in += n
        for c in self._members:
            if not c.alive:
                continue
            if c is sender:
                if c.receive_own:
                    self._enqueue(c, _echo_copy(chunk, ends), ends)
            else:
                self._enqueue(c, chunk, ends)

    def _enqueue(self, c: _Client, data: bytes, ends: list[int]) -> None:
        if c.unreported and len(c.out) + wire.REC_SIZE <= self._max_queue:
            c.out += wire.control_record(wire.DROPPED, value=c.unreported)
            c.unreported = 0
        room = self._max_queue - len(c.out)
        if len(data) <= room:
            kept = len(ends)
            c.out += data
        else:
            kept = bisect.bisect_right(ends, room)
            if kept:
                c.out += memoryview(data)[:ends[kept - 1]]
            lost = len(ends) - kept
            c.dropped += lost
            c.unreported += lost
            if not c.dropping:
                c.dropping = True
                LOG.warning("vcan client %d (%s) is not reading: dropping frames (%d so far)",
                            c.client_id, c.name, c.dropped)
        c.frames_out += kept
        self._flush(c)

    def _flush(self, c: _Client) -> None:
        if c.unreported and len(c.out) + wire.REC_SIZE <= self._max_queue:
            c.out += wire.control_record(wire.DROPPED, value=c.unreported)
            c.unreported = 0
        if c.out:
            try:
                sent = c.sock.send(c.out)
            except BlockingIOError:
                sent = 0
            except OSError as exc:
                self._close(c, f"send error: {exc}")
                return
            del c.out[:sent]
        if c.dropping and len(c.out) < self._max_queue // 2:
            c.dropping = False
        want = bool(c.out) or bool(c.unreported)
        if want != c.writing and self._sel is not None:
            c.writing = want
            events = selectors.EVENT_READ | (selectors.EVENT_WRITE if want else 0)
            self._sel.modify(c.sock, events, c)

    def _close(self, c: _Client, why: str) -> None:
        if not c.alive:
            return
        c.alive = False
        LOG.debug("vcan client %d (%s) closed: %s", c.client_id, c.name or c.peer, why)
        with self._lock:
            self._clients.pop(c.client_id, None)
        self._members = tuple(m for m in self._members if m is not c)
        if self._sel is not None:
            with contextlib.suppress(KeyError, ValueError, OSError):
                self._sel.unregister(c.sock)
        c.sock.close()


def _echo_copy(chunk: bytes, ends: list[int]) -> bytes:
    """The sender's own copy of a chunk, with ECHO set on every record."""
    echo = bytearray(chunk)
    start = 0
    for end in ends:
        echo[start + 1] |= wire.ECHO
        start = end
    return bytes(echo)
