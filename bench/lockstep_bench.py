"""Benchmark of ``spherepilot-sim serve`` across processes, the way a client sees it.

- lockstep: a dumb client commands node 0's torque as fast as it can over the virtual CAN bus
  (send Set_Input_Torque, wait for node 0's encoder frame, repeat), draining the IMU and RTK
  ptys with pyserial as it goes. Reports simulated seconds per wall second and every output
  rate per SIMULATED second.
- realtime: the same readers for a few wall seconds; rates per WALL second.

``python -m bench.lockstep_bench`` prints one JSON document.
"""

from __future__ import annotations

import json
import math
import os
import select
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import can
import serial

import sim_bridge
from onboard.protocols import nmea, xbus
from onboard.protocols import odrive_can as oc

ENC0 = oc.make_id(0, oc.CmdId.GET_ENCODER_ESTIMATES)


class _Served:
    """``serve`` as a child process with its endpoints; stopped by SIGTERM on exit."""

    def __init__(self, *args: str) -> None:
        root = str(Path(sim_bridge.__file__).resolve().parents[1])
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "sim_bridge.cli", "serve", "--log-level", "WARNING", *args],
            stdout=subprocess.PIPE, stdin=subprocess.DEVNULL, env=env)
        assert self.proc.stdout is not None
        ready, _, _ = select.select([self.proc.stdout], [], [], 20.0)
        line = self.proc.stdout.readline() if ready else b""
        if not line:
            self.close()
            raise RuntimeError("serve did not start")
        self.endpoints: dict[str, Any] = json.loads(line)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.proc.stdout is not None:
            self.proc.stdout.close()


class _Readers:
    """The three client-side readers and their counters."""

    def __init__(self, ep: dict[str, Any]) -> None:
        self.bus = can.Bus(interface=ep["can"]["interface"], channel=ep["can"]["channel"])
        self.imu = serial.Serial(ep["imu"]["port"], ep["imu"]["baud"], timeout=0)
        self.rtk = serial.Serial(ep["rtk"]["port"], ep["rtk"]["baud"], timeout=0)
        self.deframer, self.nmea = xbus.XbusDeframer(), nmea.NmeaReader()
        self.frames: Counter[tuple[int, int]] = Counter()
        self.imu_samples = self.ggas = 0

    def reset(self) -> None:
        self.imu.reset_input_buffer()
        self.rtk.reset_input_buffer()
        while self.bus.recv(0.0) is not None:
            pass
        self.frames.clear()
        self.imu_samples = self.ggas = 0

    def count(self, msg: can.Message) -> None:
        if not msg.is_remote_frame:
            self.frames[oc.split_id(msg.arbitration_id)] += 1

    def drain_serial(self) -> None:
        self.imu_samples += sum(isinstance(s, xbus.ImuSample)
                                for s in self.deframer.feed(self.imu.read(65536)))
        self.ggas += sum(isinstance(m, nmea.Gga) for m in self.nmea.feed(self.rtk.read(65536)))

    def rates(self, seconds: float) -> dict[str, float]:
        out = {"imu_hz": self.imu_samples / seconds, "gga_hz": self.ggas / seconds}
        for node in (0, 1):
            enc, hb = (self.frames[(node, c)] for c in (oc.CmdId.GET_ENCODER_ESTIMATES,
                                                         oc.CmdId.HEARTBEAT))
            out[f"node{node}_encoder_hz"] = enc / seconds
            out[f"node{node}_heartbeat_hz"] = hb / seconds
        out["imu_checksum_errors"] = self.deframer.stats.checksum_errors
        out["nmea_checksum_errors"] = self.nmea.stats.checksum_errors
        return {k: round(v, 2) for k, v in out.items()}

    def close(self) -> None:
        self.imu.close()
        self.rtk.close()
        self.bus.shutdown()


def _send(bus: can.BusABC, msg: oc.Message, node: int = 0) -> None:
    can_id, data = oc.encode(msg, node)
    bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))


def lockstep(steps: int = 5000, rate_hz: float = 500.0) -> dict[str, float]:
    """Command ``steps`` periods as fast as possible; rates per simulated second."""
    served = _Served("--lockstep", "--course", "flat", "--rate-hz", str(rate_hz))
    readers = _Readers(served.endpoints)
    try:
        readers.reset()
        _send(readers.bus, oc.SetAxisState(oc.AxisState.CLOSED_LOOP_CONTROL))
        t0 = time.perf_counter()
        for k in range(steps):
            _send(readers.bus, oc.SetInputTorque(0.5 * math.sin(0.01 * k)))
            while True:
                msg = readers.bus.recv(5.0)
                if msg is None:
                    raise RuntimeError(f"no encoder frame after command {k}")
                readers.count(msg)
                if msg.arbitration_id == ENC0:
                    break
            if k % 20 == 0:
                readers.drain_serial()
        wall = time.perf_counter() - t0
        time.sleep(0.2)
        readers.drain_serial()
        while (msg := readers.bus.recv(0.05)) is not None:
            readers.count(msg)
        sim_s = steps / rate_hz
        out = {"sim_s_per_wall_s": round(sim_s / wall, 2), "steps_per_wall_s": round(steps / wall)}
        out.update(readers.rates(sim_s))
        return out
    finally:
        readers.close()
        served.close()


def realtime(seconds: float = 3.0) -> dict[str, float]:
    """Listen to a realtime simulator for ``seconds``; rates per wall second."""
    served = _Served("--realtime", "--course", "flat")
    readers = _Readers(served.endpoints)
    try:
        time.sleep(0.3)
        readers.reset()
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            while (msg := readers.bus.recv(0.0)) is not None:
                readers.count(msg)
            readers.drain_serial()
            time.sleep(0.002)
        return readers.rates(seconds)
    finally:
        readers.close()
        served.close()


def run(steps: int = 5000, realtime_s: float = 3.0) -> dict[str, Any]:
    """Both measurements (units in the key names)."""
    return {"lockstep_per_sim_s": lockstep(steps), "realtime_per_wall_s": realtime(realtime_s)}


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
