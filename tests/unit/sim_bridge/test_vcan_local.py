"""The hub inside its owner's process (HubMemberBus) against real VirtualCanBus clients."""

from __future__ import annotations

import threading
from collections.abc import Iterator

import can
import pytest

from sim_bridge.vcan import VirtualCanBus
from sim_bridge.vcan.local import HubMemberBus


@pytest.fixture
def member() -> Iterator[HubMemberBus]:
    bus = HubMemberBus()
    yield bus
    bus.shutdown()


def _connect(member: HubMemberBus) -> VirtualCanBus:
    """A client; the member serves the handshake while the client waits for WELCOME."""
    box: list[VirtualCanBus] = []
    thread = threading.Thread(target=lambda: box.append(VirtualCanBus(member.channel)))
    thread.start()
    while thread.is_alive():
        member.recv(0.01)
    thread.join()
    return box[0]


def _frame(can_id: int, data: bytes = b"\x01\x02") -> can.Message:
    return can.Message(arbitration_id=can_id, data=data, is_extended_id=False)


def test_given_a_client_when_it_sends_then_the_member_receives_in_order(
        member: HubMemberBus) -> None:
    client = _connect(member)
    try:
        client.send_batch([_frame(0x10), _frame(0x11, b"")])
        got = [member.recv(2.0), member.recv(2.0)]
        assert [(m.arbitration_id, bytes(m.data)) for m in got if m is not None] == [
            (0x10, b"\x01\x02"), (0x11, b"")]
        assert member.recv(0.0) is None
    finally:
        client.shutdown()


def test_given_two_clients_when_the_member_sends_a_batch_then_both_get_it(
        member: HubMemberBus) -> None:
    a, b = _connect(member), _connect(member)
    try:
        member.send_batch([_frame(0x21), _frame(0x22)])
        for client in (a, b):
            ids = [m.arbitration_id for m in (client.recv(2.0), client.recv(2.0)) if m]
            assert ids == [0x21, 0x22]
        assert {c["frames_out"] for c in member.stats()["clients"]} == {2}  # type: ignore[union-attr]
    finally:
        a.shutdown()
        b.shutdown()


def test_given_two_clients_when_one_sends_while_the_member_waits_then_the_other_gets_it(
        member: HubMemberBus) -> None:
    a, b = _connect(member), _connect(member)
    try:
        a.send(_frame(0x31))
        assert member.recv(2.0) is not None  # forwarded to b while the member read it
        got = b.recv(2.0)
        assert got is not None and got.arbitration_id == 0x31
    finally:
        a.shutdown()
        b.shutdown()


def test_given_a_client_that_never_reads_when_the_member_floods_then_it_never_blocks(
        member: HubMemberBus) -> None:
    client = _connect(member)
    try:
        batch = [_frame(0x40)] * 100
        for _ in range(10_000):  # at most 24 MB: past the kernel's buffers and the queue
            member.send_batch(batch)
            if member.stats()["clients"][0]["dropped"]:  # type: ignore[index]
                break
        assert member.stats()["clients"][0]["dropped"] > 0  # type: ignore[index]
    finally:
        client.shutdown()


def test_given_a_malformed_frame_in_a_batch_then_nothing_is_sent(member: HubMemberBus) -> None:
    client = _connect(member)
    try:
        with pytest.raises(can.CanOperationError):
            member.send_batch([_frame(0x50), _frame(0x900)])  # 0x900: not an 11-bit id
        assert client.recv(0.2) is None
    finally:
        client.shutdown()


def test_given_the_member_shut_down_then_its_clients_lose_the_bus() -> None:
    member = HubMemberBus()
    client = _connect(member)
    member.shutdown()
    with pytest.raises(can.CanOperationError):
        client.recv(2.0)
    client.shutdown()
    with pytest.raises(can.CanOperationError):
        member.send(_frame(0x60))
