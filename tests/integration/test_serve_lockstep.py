"""``spherepilot-sim serve --lockstep``: one period per torque command, deterministic."""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

import can
import pytest

from onboard.protocols import odrive_can as oc
from onboard.protocols import xbus

serial = pytest.importorskip("serial", reason="pyserial is needed for the serial-port tests")

ENC0 = oc.make_id(0, oc.CmdId.GET_ENCODER_ESTIMATES)
ENC1 = oc.make_id(1, oc.CmdId.GET_ENCODER_ESTIMATES)


def send(bus: can.BusABC, msg: oc.Message, node: int = 0) -> None:
    can_id, data = oc.encode(msg, node)
    bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))


def wait_for(bus: can.BusABC, can_id: int, seen: list[can.Message],
             timeout_s: float = 5.0) -> can.Message:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = bus.recv(0.5)
        if msg is None:
            continue
        seen.append(msg)
        if msg.arbitration_id == can_id:
            return msg
    raise AssertionError(f"no frame 0x{can_id:03X} within {timeout_s} s")


def drive_lockstep(ep: dict[str, Any], steps: int) -> tuple[list[tuple[int, bytes]], bytes]:
    """Arm node 0, command ``steps`` torques, one per encoder frame; return the encoder
    frames of both nodes (in bus order) and every IMU byte."""
    bus = can.Bus(interface=ep["can"]["interface"], channel=ep["can"]["channel"])
    imu = serial.Serial(ep["imu"]["port"], ep["imu"]["baud"], timeout=0)
    seen: list[can.Message] = []
    imu_bytes = bytearray()
    try:
        wait_for(bus, oc.make_id(0, oc.CmdId.HEARTBEAT), seen)  # idle heartbeats find it
        send(bus, oc.SetAxisState(oc.AxisState.CLOSED_LOOP_CONTROL))
        for k in range(steps):
            send(bus, oc.SetInputTorque(2.0 * math.sin(0.02 * k)))
            wait_for(bus, ENC0, seen)
            if k % 25 == 0:
                imu_bytes += imu.read(65536)
        wait_for(bus, ENC1, seen)
        deadline = time.monotonic() + 0.5
        while time.monotonic() < deadline:
            imu_bytes += imu.read(65536)
            time.sleep(0.02)
    finally:
        imu.close()
        bus.shutdown()
    enc = [(m.arbitration_id, bytes(m.data)) for m in seen
           if m.arbitration_id in (ENC0, ENC1)]
    return enc, bytes(imu_bytes)


def test_two_runs_with_the_same_seed_and_torques_give_identical_streams(
        serve: Callable[..., Any]) -> None:
    runs = []
    for _ in range(2):
        served = serve("--lockstep", "--course", "flat", "--seed", "5")
        runs.append(drive_lockstep(served.endpoints, 400))
        assert served.stop() == 0
    (enc_a, imu_a), (enc_b, imu_b) = runs
    assert len([1 for i, _ in enc_a if i == ENC0]) == 400
    assert len([1 for i, _ in enc_a if i == ENC1]) == 400
    assert enc_a == enc_b
    samples = xbus.XbusDeframer().feed(imu_a)
    assert len(samples) == 321  # 0.8 s at 400 Hz: samples at t = 0 .. 0.8 inclusive
    assert imu_a == imu_b


def test_idle_lockstep_still_sends_heartbeats_on_the_wall_clock(
        serve: Callable[..., Any]) -> None:
    served = serve("--lockstep", "--course", "flat")
    ep = served.endpoints
    bus = can.Bus(interface=ep["can"]["interface"], channel=ep["can"]["channel"])
    counts: Counter[int] = Counter()
    try:
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            msg = bus.recv(0.05)
            if msg is not None:
                counts[msg.arbitration_id] += 1
    finally:
        bus.shutdown()
    for node in (0, 1):
        assert 7 <= counts[oc.make_id(node, oc.CmdId.HEARTBEAT)] <= 13
    assert counts[ENC0] == 0  # time does not move without commands


def test_lockstep_speedup_caps_the_simulated_rate(serve: Callable[..., Any]) -> None:
    served = serve("--lockstep", "--course", "flat", "--speedup", "1")
    ep = served.endpoints
    bus = can.Bus(interface=ep["can"]["interface"], channel=ep["can"]["channel"])
    seen: list[can.Message] = []
    try:
        t0 = time.monotonic()
        for _ in range(250):  # 0.5 s of simulated time
            send(bus, oc.SetInputTorque(0.0))
            wait_for(bus, ENC0, seen)
        wall = time.monotonic() - t0
    finally:
        bus.shutdown()
    assert wall >= 0.45
