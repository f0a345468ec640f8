"""Given garbage on the wire: every datagram is parsed on its own; the link keeps working.
Also the lifecycle: stop() joins, closes and is idempotent; bad configuration is one line."""

from __future__ import annotations

import random
import socket
import threading
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from onboard.mavlink import MavlinkEndpoint
from onboard.mavlink.link import new_parser, parse_datagram
from onboard.support.errors import ConfigError

M = mavlink2


def packed(msg, sysid: int = 255, compid: int = 190) -> bytes:
    mav = M.MAVLink(None, sysid, compid)
    return bytes(msg.pack(mav))


def speed_command(speed: float) -> bytes:
    return packed(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_CHANGE_SPEED, 0,
                                                 1, speed, -1, 0, 0, 0, 0))


def garbage(rng: random.Random, i: int) -> bytes:
    """Random bytes, truncated frames, bad CRCs, runs of start markers."""
    valid = speed_command(9.0)
    kind = i % 6
    if kind == 0:
        return bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300)))
    if kind == 1:
        return bytes([0xFD, 0xFF, 0, 0, 0, 255, 190, 76, 0, 0]) + b"\x01" * 5  # promises 255 B
    if kind == 2:
        return valid[: rng.randrange(1, len(valid) - 1)]  # a truncated real command
    if kind == 3:
        return valid[:-2] + bytes([valid[-2] ^ 0xFF, valid[-1]])  # bad CRC
    if kind == 4:
        return b"\xfd" * rng.randrange(1, 400)
    return bytes([0xFE, 0xFF]) + bytes(rng.randrange(256) for _ in range(10))  # MAVLink 1 stub


def test_parse_datagram_finds_a_packet_behind_a_truncated_frame() -> None:
    parser = new_parser()
    valid = speed_command(2.0)
    stub = bytes([0xFD, 40, 0, 0, 0, 255, 190, 76, 0, 0, 1, 2])  # claims 40 payload bytes
    result = parse_datagram(parser, stub + valid)
    assert [m.get_type() for m in result.messages] == ["COMMAND_LONG"]
    assert result.bad_frames >= 1
    result = parse_datagram(parser, valid + valid)  # two in one datagram: both returned
    assert len(result.messages) == 2 and result.bad_frames == 0
    assert parse_datagram(parser, valid[:7]).messages == []
    assert [m.param2 for m in parse_datagram(parser, valid).messages] == [2.0]  # nothing left over


def test_300_garbage_datagrams_never_swallow_a_valid_command(link, vehicle) -> None:
    endpoint, gcs = link
    target = next(iter(gcs.conn.clients))  # where the endpoint sends from
    rng = random.Random(7)
    speeds = [round(0.1 * k, 1) for k in range(1, 31)]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        for i in range(300):
            raw.sendto(garbage(rng, i), target)
            if i % 50 == 49:
                time.sleep(0.005)  # a flood, not a test of the kernel's receive buffer
            if i % 10 == 9:
                raw.sendto(speed_command(speeds[i // 10]), target)
        raw.sendto(bytes([0xFD, 200]) + speed_command(4.5), target)  # stub + valid, one datagram
    acks = []
    deadline = time.monotonic() + 5.0
    while len(acks) < 31 and time.monotonic() < deadline:
        ack = gcs.recv("COMMAND_ACK", 0.5)
        if ack is not None:
            acks.append(ack)
    assert len(acks) == 31 and all(a.result == M.MAV_RESULT_ACCEPTED for a in acks)
    assert vehicle.called("change_speed") == pytest.approx([*speeds, 4.5])  # no 9.0: damaged
    stats = endpoint.stats()
    assert stats["garbage_datagrams"] >= 300
    assert stats["handler_errors"] == 0
    gcs.drain()
    assert gcs.recv("HEARTBEAT", 1.5) is not None  # the heartbeat continues
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED


def test_fuzzed_datagrams_never_kill_the_receive_thread(link) -> None:
    endpoint, gcs = link
    target = next(iter(gcs.conn.clients))
    rng = random.Random(11)
    base = speed_command(1.0)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        for i in range(500):
            if i % 50 == 49:
                time.sleep(0.005)
            data = bytearray(base)
            for _ in range(rng.randrange(1, 4)):
                data[rng.randrange(len(data))] = rng.randrange(256)
            raw.sendto(bytes(data), target)
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert endpoint.stats()["handler_errors"] == 0


def test_stop_is_idempotent_and_joins_its_threads(vehicle, store) -> None:
    before = set(threading.enumerate())
    endpoint = MavlinkEndpoint(vehicle, store, ["udpout:127.0.0.1:9", "udpin:127.0.0.1:0"])
    endpoint.start()
    endpoint.start()  # idempotent too
    assert len(set(threading.enumerate()) - before) == 3  # 2 receivers + 1 scheduler
    t0 = time.monotonic()
    endpoint.stop()
    endpoint.stop()
    assert time.monotonic() - t0 < 1.0
    assert set(threading.enumerate()) - before == set()
    assert endpoint.stats()["tx_packets"] >= 1


@pytest.mark.parametrize(
    ("urls", "kwargs"),
    [(["nonsense"], {}), ([], {}), (["udpout:127.0.0.1:14550"], {"sysid": 0}),
     (["udpout:127.0.0.1:14550"], {"signing_key": b"short"}), (["udpout:127.0.0.1"], {})],
)
def test_bad_configuration_is_a_one_line_config_error(vehicle, store, urls, kwargs) -> None:
    with pytest.raises(ConfigError) as info:
        MavlinkEndpoint(vehicle, store, urls, **kwargs).start()
    assert "\n" not in str(info.value)
