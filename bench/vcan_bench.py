"""Benchmark of the virtual CAN bus between PROCESSES on loopback.

Three processes: the hub (``python -m sim_bridge.vcan --port 0``), an echo process, and this
one. Round trip = this process sends a frame, the echo process receives it and sends it back,
this process receives it (four socket hops through the hub). Throughput = frames/s this process
pushes through the hub to the echo process (counted there). ``python -m bench.vcan_bench``.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import can

import sim_bridge
from sim_bridge.vcan import VirtualCanBus

ECHO_ID, REPLY_ID, COUNT_ID, BULK_ID, DONE_ID, QUIT_ID = 0x100, 0x101, 0x7F0, 0x200, 0x7F1, 0x7FF

ECHO_SCRIPT = f"""
import sys, can
from sim_bridge.vcan import VirtualCanBus
bus = VirtualCanBus(sys.argv[1])
print("ready", flush=True)
expect = got = 0
try:
    while True:
        m = bus.recv()
        if m.arbitration_id == {ECHO_ID}:
            bus.send(can.Message(arbitration_id={REPLY_ID}, data=m.data, is_extended_id=False))
        elif m.arbitration_id == {BULK_ID}:
            got += 1
            if got == expect:
                bus.send(can.Message(arbitration_id={DONE_ID}, data=got.to_bytes(4, "little"),
                                     is_extended_id=False))
        elif m.arbitration_id == {COUNT_ID}:
            expect, got = int.from_bytes(m.data, "little"), 0
        elif m.arbitration_id == {QUIT_ID}:
            break
finally:
    bus.shutdown()
"""


def _child_env() -> dict[str, str]:
    root = str(Path(sim_bridge.__file__).resolve().parents[1])
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
    return env


def _wait_for(bus: VirtualCanBus, can_id: int, timeout: float) -> can.Message:
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0:
        msg = bus.recv(left)
        if msg is not None and msg.arbitration_id == can_id:
            return msg
    raise TimeoutError(f"no frame 0x{can_id:X} within {timeout} s")


def _percentile(sorted_values: list[float], q: float) -> float:
    return sorted_values[min(len(sorted_values) - 1, int(q * len(sorted_values)))]


def run(round_trips: int = 3000, warmup: int = 300, bulk_frames: int = 20000) -> dict[str, float]:
    """Measure RTT percentiles (us) and one-way throughput (frames/s) across processes."""
    env = _child_env()
    hub = subprocess.Popen([sys.executable, "-m", "sim_bridge.vcan", "--port", "0"], env=env,
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    echo: subprocess.Popen[str] | None = None
    bus: VirtualCanBus | None = None
    try:
        assert hub.stdout is not None
        channel = hub.stdout.readline().strip()
        echo = subprocess.Popen([sys.executable, "-c", ECHO_SCRIPT, channel], env=env,
                                stdout=subprocess.PIPE, text=True)
        assert echo.stdout is not None
        if echo.stdout.readline().strip() != "ready":
            raise RuntimeError("echo process did not start")
        bus = VirtualCanBus(channel)
        rtts: list[float] = []
        for i in range(warmup + round_trips):
            msg = can.Message(arbitration_id=ECHO_ID, data=i.to_bytes(8, "little"),
                              is_extended_id=False)
            t0 = time.perf_counter()
            bus.send(msg)
            _wait_for(bus, REPLY_ID, 2.0)
            if i >= warmup:
                rtts.append((time.perf_counter() - t0) * 1e6)
        rtts.sort()
        bus.send(can.Message(arbitration_id=COUNT_ID, data=bulk_frames.to_bytes(4, "little"),
                             is_extended_id=False))
        frame = can.Message(arbitration_id=BULK_ID, data=b"\x00" * 8, is_extended_id=False)
        t0 = time.perf_counter()
        for _ in range(bulk_frames):
            bus.send(frame)
        _wait_for(bus, DONE_ID, 30.0)
        elapsed = time.perf_counter() - t0
        bus.send(can.Message(arbitration_id=QUIT_ID, is_extended_id=False))
        return {"can_rtt_us_p50": round(statistics.median(rtts), 1),
                "can_rtt_us_p99": round(_percentile(rtts, 0.99), 1),
                "can_throughput_frames_per_s": round(bulk_frames / elapsed),
                "round_trips": round_trips}
    finally:
        if bus is not None:
            bus.shutdown()
        for proc in (echo, hub):
            if proc is not None:
                _stop(proc, grace_s=2.0 if proc is echo else 0.0)


def _stop(proc: subprocess.Popen[str], grace_s: float) -> None:
    """Let a child exit by itself within grace_s, else SIGTERM, else SIGKILL; reap it."""
    try:
        proc.wait(grace_s)
    except subprocess.TimeoutExpired:
        proc.terminate()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    if proc.stdout is not None:
        proc.stdout.close()


if __name__ == "__main__":
    print(json.dumps(run()))
