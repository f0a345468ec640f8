"""Test devices made from the codecs: an in-process CAN hub with a fake ODrive, pseudo-terminals
the tests write Xbus/NMEA bytes into, a controllable clock. Everything is loopback and is
closed at the end of each test."""

from __future__ import annotations

import contextlib
import os
import threading
import time
import tty
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import can
import pytest

from onboard.protocols import odrive_can as oc
from sim_bridge.vcan import VirtualCanBus, VirtualCanHub


class FakeClock:
    """A ``time_fn`` the test moves by hand."""

    def __init__(self, t_s: float = 100.0) -> None:
        self.t_s = t_s

    def __call__(self) -> float:
        return self.t_s

    def advance(self, dt_s: float) -> None:
        self.t_s += dt_s


def wait_until(predicate: Callable[[], bool], timeout_s: float = 3.0) -> None:
    """Poll ``predicate`` until true; fail the test after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError("condition not met in time")
        time.sleep(0.002)


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()


@pytest.fixture
def hub() -> Iterator[VirtualCanHub]:
    h = VirtualCanHub(port=0).start()
    yield h
    h.stop()


@pytest.fixture
def open_bus(hub: VirtualCanHub) -> Iterator[Callable[[], VirtualCanBus]]:
    buses: list[VirtualCanBus] = []

    def _open() -> VirtualCanBus:
        bus = VirtualCanBus(hub.channel)
        buses.append(bus)
        return bus

    yield _open
    for bus in buses:
        bus.shutdown()


def frame(msg: oc.Message, node_id: int) -> can.Message:
    """A data frame carrying ``msg`` for ``node_id``, made by the codec."""
    arb, data = oc.encode(msg, node_id)
    return can.Message(arbitration_id=arb, data=data, is_extended_id=False)


@dataclass
class FakeDrive:
    """An ODrive on the bus: cyclic heartbeat and encoder estimates, answers the bus-voltage
    RTR, records every frame it receives."""

    bus: can.BusABC
    node_id: int = 0
    encoder_period_s: float = 0.005
    heartbeat_period_s: float = 0.1
    bus_voltage_v: float = 24.8
    axis_state: oc.AxisState = oc.AxisState.IDLE
    received: list[can.Message] = field(default_factory=list)
    _stop: threading.Event = field(default_factory=threading.Event)
    _threads: list[threading.Thread] = field(default_factory=list)

    def start(self) -> FakeDrive:
        for target in (self._send_loop, self._recv_loop):
            t = threading.Thread(target=target, daemon=True)
            t.start()
            self._threads.append(t)
        return self

    def stop(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(2.0)

    def _send_loop(self) -> None:
        next_hb = time.monotonic()
        pos = 0.0
        while not self._stop.wait(self.encoder_period_s):
            pos += 0.001
            self.bus.send(frame(oc.GetEncoderEstimates(pos, 0.2), self.node_id))
            if time.monotonic() >= next_hb:
                next_hb += self.heartbeat_period_s
                self.bus.send(frame(oc.Heartbeat(0, self.axis_state, 0, False), self.node_id))

    def _recv_loop(self) -> None:
        volt_id = oc.make_id(self.node_id, oc.CmdId.GET_BUS_VOLTAGE_CURRENT)
        while not self._stop.is_set():
            msg = self.bus.recv(0.05)
            if msg is None:
                continue
            self.received.append(msg)
            if msg.is_remote_frame and msg.arbitration_id == volt_id:
                self.bus.send(frame(oc.GetBusVoltageCurrent(self.bus_voltage_v, 0.5),
                                    self.node_id))


@pytest.fixture
def fake_drive(open_bus: Callable[[], VirtualCanBus]) -> Iterator[Callable[..., FakeDrive]]:
    drives: list[FakeDrive] = []

    def _make(**kwargs: object) -> FakeDrive:
        d = FakeDrive(open_bus(), **kwargs).start()  # type: ignore[arg-type]
        drives.append(d)
        return d

    yield _make
    for d in drives:
        d.stop()


@dataclass
class Pty:
    """A pseudo-terminal: the reader opens ``name``; the test writes into ``master``."""

    master: int
    slave: int
    name: str

    def write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            view = view[os.write(self.master, view):]


@pytest.fixture
def make_pty() -> Iterator[Callable[[], Pty]]:
    ptys: list[Pty] = []

    def _make() -> Pty:
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no CR/LF translation, before any reader opens it
        p = Pty(master, slave, os.ttyname(slave))
        ptys.append(p)
        return p

    yield _make
    for p in ptys:
        for fd in (p.master, p.slave):
            if fd < 0:
                continue
            with contextlib.suppress(OSError):
                os.close(fd)


class RecordingBus(can.BusABC):
    """An in-memory bus: records sent frames; ``recv`` returns queued frames or raises
    ``recv_error``; ``send`` raises ``send_error`` when set."""

    def __init__(self, **kwargs: object) -> None:
        self.sent: list[can.Message] = []
        self.send_error: Exception | None = None
        self.recv_error: Exception | None = None
        self.recv_calls = 0
        self.channel_info = "recording"
        super().__init__(channel="recording")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self.send_error is not None:
            raise self.send_error
        self.sent.append(msg)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        self.recv_calls += 1
        if self.recv_error is not None:
            raise self.recv_error
        time.sleep(min(timeout or 0.0, 0.01))
        return None, False


@pytest.fixture
def recording_bus() -> Iterator[RecordingBus]:
    bus = RecordingBus()
    yield bus
    bus.shutdown()


@pytest.fixture
def wait() -> Callable[..., None]:
    """``wait(predicate, timeout_s=3.0)``: poll until true or fail."""
    return wait_until


@pytest.fixture
def stream(make_pty: Callable[[], Pty]
           ) -> Iterator[Callable[[Pty, Callable[[int], bytes], float], None]]:
    """``stream(pty, make_bytes, period_s)``: a thread writes ``make_bytes(i)`` every period
    (non-blocking: bytes nobody reads are dropped) until the test ends (before the ptys are
    closed: this fixture depends on ``make_pty``)."""
    stop = threading.Event()
    threads: list[threading.Thread] = []

    def _start(p: Pty, make: Callable[[int], bytes], period_s: float) -> None:
        def run() -> None:
            i = 0
            while not stop.wait(period_s):
                with contextlib.suppress(BlockingIOError):
                    os.write(p.master, make(i))
                i += 1

        os.set_blocking(p.master, False)
        t = threading.Thread(target=run, daemon=True)
        t.start()
        threads.append(t)

    yield _start
    stop.set()
    for t in threads:
        t.join(2.0)
