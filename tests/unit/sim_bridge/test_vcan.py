"""The multi-process virtual CAN bus (sim_bridge.vcan): CAN semantics over a loopback hub."""

from __future__ import annotations

import contextlib
import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

import can
import pytest
from hypothesis import given
from hypothesis import strategies as st

import sim_bridge
from sim_bridge.vcan import InvalidFrameError, VirtualCanBus, VirtualCanHub, parse_channel, wire

OpenBus = Callable[..., VirtualCanBus]
HAS_ENTRY_POINT = any(ep.name == wire.INTERFACE_NAME
                      for ep in entry_points(group="can.interface"))


@pytest.fixture
def hub() -> Iterator[VirtualCanHub]:
    h = VirtualCanHub(port=0).start()
    yield h
    h.stop()


@pytest.fixture
def open_bus(hub: VirtualCanHub) -> Iterator[OpenBus]:
    buses: list[VirtualCanBus] = []

    def _open(**kwargs: Any) -> VirtualCanBus:
        bus = VirtualCanBus(hub.channel, **kwargs)
        buses.append(bus)
        return bus

    yield _open
    for bus in buses:
        bus.shutdown()


def std(can_id: int, data: bytes = b"") -> can.Message:
    return can.Message(arbitration_id=can_id, data=data, is_extended_id=False)


def recv_n(bus: can.BusABC, n: int, timeout: float = 3.0) -> list[can.Message]:
    out: list[can.Message] = []
    deadline = time.monotonic() + timeout
    while len(out) < n and time.monotonic() < deadline:
        msg = bus.recv(0.2)
        if msg is not None:
            out.append(msg)
    assert len(out) == n, f"received {len(out)} of {n} frames"
    return out


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def child_env() -> dict[str, str]:
    root = str(Path(sim_bridge.__file__).resolve().parents[1])
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
    return env


def reap(proc: subprocess.Popen[str]) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.wait(5)
    for stream in (proc.stdout, proc.stderr):
        if stream is not None:
            stream.close()


# -- CAN semantics ---------------------------------------------------------------------------


def test_two_buses_see_each_others_frames_but_not_their_own(open_bus: OpenBus) -> None:
    a, b = open_bus(), open_bus()
    a.send(std(0x101, b"\x01"))
    b.send(std(0x102, b"\x02"))
    got_b, got_a = recv_n(b, 1)[0], recv_n(a, 1)[0]
    assert (got_b.arbitration_id, bytes(got_b.data)) == (0x101, b"\x01")
    assert (got_a.arbitration_id, bytes(got_a.data)) == (0x102, b"\x02")
    assert got_a.is_rx and got_b.is_rx
    assert a.recv(0.05) is None and b.recv(0.05) is None


def test_three_buses_each_see_the_other_two(open_bus: OpenBus) -> None:
    buses = [open_bus() for _ in range(3)]
    for i, bus in enumerate(buses):
        bus.send(std(0x100 + i))
    for i, bus in enumerate(buses):
        ids = sorted(m.arbitration_id for m in recv_n(bus, 2))
        assert ids == sorted(0x100 + j for j in range(3) if j != i)
        assert bus.recv(0.05) is None


def test_receive_own_messages_returns_own_frames_in_bus_order(open_bus: OpenBus) -> None:
    a, b = open_bus(receive_own_messages=True), open_bus()
    a.send(std(0x1, b"a"))
    recv_n(b, 1)
    b.send(std(0x2, b"b"))
    first, second = recv_n(a, 2)
    assert (first.arbitration_id, first.is_rx) == (0x1, False)
    assert (second.arbitration_id, second.is_rx) == (0x2, True)


def test_1000_frames_arrive_in_order(open_bus: OpenBus) -> None:
    a, b = open_bus(), open_bus()
    for i in range(1000):
        a.send(std(0x200, i.to_bytes(2, "little")))
    seq = [int.from_bytes(m.data, "little") for m in recv_n(b, 1000)]
    assert seq == list(range(1000))


def test_two_senders_every_receiver_sees_one_bus_order(open_bus: OpenBus) -> None:
    s1, s2, r1, r2 = open_bus(), open_bus(), open_bus(), open_bus()

    def blast(bus: VirtualCanBus, can_id: int) -> None:
        for i in range(300):
            bus.send(std(can_id, i.to_bytes(2, "little")))

    threads = [threading.Thread(target=blast, args=(s, i)) for s, i in ((s1, 0x10), (s2, 0x20))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    seen1 = [(m.arbitration_id, bytes(m.data)) for m in recv_n(r1, 600)]
    seen2 = [(m.arbitration_id, bytes(m.data)) for m in recv_n(r2, 600)]
    assert seen1 == seen2
    for can_id in (0x10, 0x20):
        assert [int.from_bytes(d, "little") for i, d in seen1 if i == can_id] == list(range(300))


@pytest.mark.parametrize("dlc", range(9))
def test_data_frames_of_every_dlc_round_trip(open_bus: OpenBus, dlc: int) -> None:
    a, b = open_bus(), open_bus()
    a.send(can.Message(arbitration_id=0x7FF, data=bytes(range(1, dlc + 1)), is_extended_id=False))
    got = recv_n(b, 1)[0]
    assert (got.dlc, bytes(got.data), got.is_extended_id) == (dlc, bytes(range(1, dlc + 1)), False)


def test_extended_ids_and_remote_frames_round_trip(open_bus: OpenBus) -> None:
    a, b = open_bus(), open_bus()
    a.send(can.Message(arbitration_id=0x1FFFFFFF, data=b"\xaa", is_extended_id=True))
    a.send(can.Message(arbitration_id=0x009, is_extended_id=False, is_remote_frame=True, dlc=8))
    ext, rtr = recv_n(b, 2)
    assert (ext.arbitration_id, ext.is_extended_id, bytes(ext.data)) == (0x1FFFFFFF, True, b"\xaa")
    assert (rtr.arbitration_id, rtr.is_remote_frame, rtr.dlc, bytes(rtr.data)) == (9, True, 8, b"")


def test_received_frames_are_stamped_with_local_receive_time(open_bus: OpenBus) -> None:
    a, b = open_bus(), open_bus()
    before = time.time()
    a.send(std(0x1))
    got = recv_n(b, 1)[0]
    assert before <= got.timestamp <= time.time()
    assert got.channel == a.channel_info.split()[-1]
    assert before <= b.last_sender_timestamp <= got.timestamp


def test_can_fd_frames_pass_between_fd_buses_and_skip_classic_ones(open_bus: OpenBus) -> None:
    a, b, classic = open_bus(fd=True), open_bus(fd=True), open_bus()
    a.send(can.Message(arbitration_id=0x3, data=bytes(range(64)), is_fd=True, bitrate_switch=True,
                       is_extended_id=False))
    a.send(std(0x4, b"\x04"))
    got = recv_n(b, 2)
    assert (got[0].is_fd, got[0].bitrate_switch, bytes(got[0].data)) == (True, True,
                                                                          bytes(range(64)))
    assert [m.arbitration_id for m in recv_n(classic, 1)] == [0x4]
    assert b.protocol == can.CanProtocol.CAN_FD and classic.protocol == can.CanProtocol.CAN_20


def test_filters_are_applied(open_bus: OpenBus) -> None:
    a = open_bus()
    b = open_bus(can_filters=[{"can_id": 0x120, "can_mask": 0x7F0, "extended": False}])
    for can_id in (0x121, 0x200, 0x12F, 0x7FF):
        a.send(std(can_id))
    assert [m.arbitration_id for m in recv_n(b, 2)] == [0x121, 0x12F]
    assert b.recv(0.05) is None


def test_recv_timeouts(open_bus: OpenBus) -> None:
    bus = open_bus()
    t0 = time.monotonic()
    assert bus.recv(0) is None
    assert bus.recv(0.05) is None
    assert 0.04 <= time.monotonic() - t0 < 1.0


def test_fileno_becomes_readable_when_a_frame_arrives(open_bus: OpenBus) -> None:
    a, b = open_bus(), open_bus()
    assert select.select([b.fileno()], [], [], 0)[0] == []
    a.send(std(0x5))
    assert select.select([b.fileno()], [], [], 2)[0] == [b.fileno()]
    assert b.recv(0).arbitration_id == 0x5  # type: ignore[union-attr]


def test_works_with_a_notifier(open_bus: OpenBus) -> None:
    a, b = open_bus(), open_bus()
    reader = can.BufferedReader()
    notifier = can.Notifier(b, [reader], timeout=0.1)
    try:
        a.send(std(0x6))
        got = reader.get_message(2.0)
        assert got is not None and got.arbitration_id == 0x6
    finally:
        notifier.stop()


# -- bad input -------------------------------------------------------------------------------

BAD_FRAMES = {
    "std id too big": can.Message(arbitration_id=0x800, is_extended_id=False),
    "ext id too big": can.Message(arbitration_id=0x20000000, is_extended_id=True),
    "negative id": can.Message(arbitration_id=-1, is_extended_id=False),
    "dlc 9": can.Message(arbitration_id=1, data=bytes(9), is_extended_id=False),
    "dlc mismatch": can.Message(arbitration_id=1, data=b"\x01", dlc=4, is_extended_id=False),
    "fd on classic": can.Message(arbitration_id=1, data=b"\x01", is_fd=True),
    "brs on classic": can.Message(arbitration_id=1, bitrate_switch=True),
}




def _rtr_with_data() -> can.Message:
    msg = can.Message(arbitration_id=1, is_remote_frame=True, dlc=1, is_extended_id=False)
    msg.data = bytearray(b"\x01")  # the constructor would drop it
    return msg


BAD_FRAMES["rtr with data"] = _rtr_with_data()


@pytest.mark.parametrize("name", sorted(BAD_FRAMES))
def test_malformed_frames_are_refused(open_bus: OpenBus, name: str) -> None:
    bus = open_bus()
    with pytest.raises(InvalidFrameError) as err:
        bus.send(BAD_FRAMES[name])
    assert isinstance(err.value, can.CanOperationError) and isinstance(err.value, ValueError)


def test_sending_something_else_than_a_message_is_refused(open_bus: OpenBus) -> None:
    with pytest.raises(can.CanOperationError, match="can.Message"):
        open_bus().send(b"\x01\x02")  # type: ignore[arg-type]


@pytest.mark.parametrize(("channel", "expected"), [
    ("127.0.0.1:4000", 4000), ("localhost:4001", 4001), (":4002", 4002), ("4003", 4003),
    (4004, 4004), (None, 29536), ("", 29536), ("default", 29536), ("localhost", 29536),
])
def test_channel_strings(channel: object, expected: int) -> None:
    assert parse_channel(channel) == ("127.0.0.1", expected)


def test_named_channels_map_to_a_stable_port() -> None:
    port = parse_channel("vcan0")[1]
    assert parse_channel("vcan0")[1] == port and 29537 <= port <= 30536
    assert parse_channel("vcan1")[1] != port


@pytest.mark.parametrize("channel", ["10.0.0.1:4000", "0.0.0.0:4000", "224.0.0.1:4000",
                                     "127.0.0.1:0", "127.0.0.1:70000", "127.0.0.1:x", 1.5,
                                     "two words"])
def test_non_loopback_or_malformed_channels_are_refused(channel: object) -> None:
    with pytest.raises(can.CanInitializationError):
        VirtualCanBus(channel)


@given(can_id=st.integers(0, 0x1FFFFFFF), extended=st.booleans(), remote=st.booleans(),
       data=st.binary(max_size=8), echo=st.booleans())
def test_codec_round_trip(can_id: int, extended: bool, remote: bool, data: bytes,
                          echo: bool) -> None:
    if not extended:
        can_id &= 0x7FF
    msg = can.Message(arbitration_id=can_id, is_extended_id=extended, is_remote_frame=remote,
                      data=b"" if remote else data, dlc=len(data))
    record = bytearray(wire.encode_frame(msg, allow_fd=False))
    if echo:
        record[1] |= wire.ECHO
    got = wire.decode_frame(record, 1.0, "ch")
    assert got.equals(msg, timestamp_delta=None, check_channel=False, check_direction=False)
    assert got.is_rx is not echo and len(record) == wire.REC_SIZE


# -- connection, shutdown, hub robustness ----------------------------------------------------


def test_unreachable_hub_raises_a_clear_initialization_error() -> None:
    port = free_port()
    with pytest.raises(can.CanInitializationError, match=f"no vcan hub at 127.0.0.1:{port}"):
        VirtualCanBus(f"127.0.0.1:{port}")


def test_a_server_that_is_not_a_hub_is_refused() -> None:
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen()
        port = server.getsockname()[1]
        with pytest.raises(can.CanInitializationError, match="not a vcan hub"):
            VirtualCanBus(port, connect_timeout=0.2)


def test_shutdown_is_idempotent_and_closes_the_bus(open_bus: OpenBus) -> None:
    bus = open_bus()
    bus.shutdown()
    bus.shutdown()
    with pytest.raises(can.CanOperationError):
        bus.send(std(1))
    with pytest.raises(can.CanOperationError):
        bus.recv(0)


def test_shutdown_wakes_a_thread_blocked_in_recv(open_bus: OpenBus) -> None:
    bus = open_bus()
    errors: list[BaseException] = []

    def blocked() -> None:
        try:
            bus.recv()
        except can.CanOperationError as exc:
            errors.append(exc)

    reader = threading.Thread(target=blocked)
    reader.start()
    time.sleep(0.05)
    bus.shutdown()
    reader.join(2.0)
    assert not reader.is_alive() and len(errors) == 1


def test_hub_stop_is_idempotent_and_clients_learn_it(hub: VirtualCanHub) -> None:
    with VirtualCanBus(hub.channel) as bus:
        hub.stop()
        hub.stop()
        with pytest.raises(can.CanOperationError, match="lost its hub"):
            bus.recv(2.0)
    assert not hub.running


def test_a_client_that_disconnects_does_not_break_the_hub(hub: VirtualCanHub,
                                                          open_bus: OpenBus) -> None:
    a, b = open_bus(), open_bus()
    raw = socket.create_connection(hub.address)  # a client that dies mid-record
    raw.sendall(wire.control_record(wire.HELLO) + wire.encode_frame(std(0x1), False)[:10])
    gone = open_bus()
    gone.shutdown()
    raw.close()
    a.send(std(0x42))
    assert recv_n(b, 1)[0].arbitration_id == 0x42
    deadline = time.monotonic() + 2
    while len(hub.stats()["clients"]) != 2 and time.monotonic() < deadline:  # type: ignore[arg-type]
        time.sleep(0.01)
    assert len(hub.stats()["clients"]) == 2  # type: ignore[arg-type]


def test_a_garbage_speaking_client_is_dropped(hub: VirtualCanHub, open_bus: OpenBus) -> None:
    a, b = open_bus(), open_bus()
    with socket.create_connection(hub.address) as raw:
        raw.sendall(b"GET / HTTP/1.1\r\n\r\n" + bytes(10))
        with contextlib.suppress(ConnectionResetError):
            assert raw.recv(100) == b""  # the hub hung up on it
    a.send(std(0x43))
    assert recv_n(b, 1)[0].arbitration_id == 0x43


def test_a_slow_client_does_not_stall_the_others() -> None:
    with VirtualCanHub(max_queue_bytes=240 * 24, socket_buffer_bytes=4096) as hub, \
            VirtualCanBus(hub.channel) as sender, VirtualCanBus(hub.channel) as fast, \
            VirtualCanBus(hub.channel) as slow:
        for burst in range(200):  # 20 000 frames; `fast` keeps up, `slow` never reads
            for i in range(100):
                sender.send(std(0x300, (100 * burst + i).to_bytes(4, "little")), timeout=2.0)
            got = recv_n(fast, 100)
            assert int.from_bytes(got[-1].data, "little") == 100 * burst + 99
        dropped = {c["id"]: c["dropped"] for c in hub.stats()["clients"]}  # type: ignore[attr-defined]
        assert dropped[slow.client_id] > 0 and dropped[fast.client_id] == 0
        while slow.recv(0.2) is not None:  # the slow client catches up and is told
            pass
        assert slow.dropped_frames == dropped[slow.client_id]


def test_start_hub_starts_one_when_none_is_running() -> None:
    port = free_port()
    with VirtualCanBus(port, start_hub=True) as first, VirtualCanBus(port) as second:
        first.send(std(0x7))
        assert recv_n(second, 1)[0].arbitration_id == 0x7


# -- python-can integration ------------------------------------------------------------------


@pytest.mark.skipif(not HAS_ENTRY_POINT, reason="entry point 'spherepilot_vcan' not installed "
                    "(add it to pyproject.toml and pip install -e .)")
def test_can_bus_finds_the_interface_by_name_and_by_environment(
        hub: VirtualCanHub, monkeypatch: pytest.MonkeyPatch) -> None:
    with can.Bus(interface="spherepilot_vcan", channel=hub.channel) as a:
        monkeypatch.setenv("CAN_INTERFACE", "spherepilot_vcan")
        monkeypatch.setenv("CAN_CHANNEL", str(hub.address[1]))
        with can.Bus() as b:
            assert isinstance(b, VirtualCanBus)
            a.send(std(0x8))
            assert recv_n(b, 1)[0].arbitration_id == 0x8


def test_detect_available_configs_lists_the_default_hub_when_running() -> None:
    try:
        hub = VirtualCanHub(port=wire.DEFAULT_PORT).start()
    except can.CanInitializationError:
        pytest.skip("something else uses the default port")
    try:
        assert VirtualCanBus._detect_available_configs() == [
            {"interface": "spherepilot_vcan", "channel": f"127.0.0.1:{wire.DEFAULT_PORT}"}]
    finally:
        hub.stop()


# -- real processes --------------------------------------------------------------------------

ECHO = """
import sys, can
from sim_bridge.vcan import VirtualCanBus
with VirtualCanBus(sys.argv[1]) as bus:
    print("ready", flush=True)
    while (m := bus.recv(10)) is not None and m.arbitration_id != 0x7FF:
        bus.send(can.Message(arbitration_id=m.arbitration_id + 1, data=m.data,
                             is_extended_id=m.is_extended_id))
"""


def test_round_trip_through_another_process() -> None:
    hub_proc = subprocess.Popen([sys.executable, "-m", "sim_bridge.vcan", "--port", "0"],
                                env=child_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
    echo: subprocess.Popen[str] | None = None
    try:
        assert hub_proc.stdout is not None
        channel = hub_proc.stdout.readline().strip()
        assert channel.startswith("127.0.0.1:")
        echo = subprocess.Popen([sys.executable, "-c", ECHO, channel], env=child_env(),
                                stdout=subprocess.PIPE, text=True)
        assert echo.stdout is not None and echo.stdout.readline().strip() == "ready"
        with VirtualCanBus(channel) as bus:
            rtts = []
            for i in range(200):
                t0 = time.perf_counter()
                bus.send(can.Message(arbitration_id=0x10000 + 2 * i, data=i.to_bytes(4, "little")))
                reply = bus.recv(2.0)
                rtts.append(time.perf_counter() - t0)
                assert reply is not None and reply.arbitration_id == 0x10001 + 2 * i
                assert reply.is_extended_id and bytes(reply.data) == i.to_bytes(4, "little")
            bus.send(std(0x7FF))
        assert echo.wait(5) == 0
        assert sorted(rtts)[100] < 0.005  # median well under 5 ms even on a loaded CI box
        hub_proc.send_signal(signal.SIGTERM)
        assert hub_proc.wait(5) == 0
    finally:
        for proc in (echo, hub_proc):
            if proc is not None:
                reap(proc)


def test_standalone_hub_reports_a_busy_port_in_one_line(hub: VirtualCanHub) -> None:
    result = subprocess.run([sys.executable, "-m", "sim_bridge.vcan", "--port",
                             str(hub.address[1])], env=child_env(), capture_output=True,
                            text=True, timeout=10)
    assert result.returncode == 1 and result.stdout == ""
    assert result.stderr.count("\n") == 1 and "already running" in result.stderr
