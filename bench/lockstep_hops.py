"""Where one lockstep period's wall time goes: each hop of torque frame -> hub -> simulator ->
encoder frames and serial bytes -> client, with timestamps.

- ``serve_step_costs``: the simulator's own work per period IN ONE PROCESS (no I/O wait): the
  torque frame handled (``Simulation.receive``), ``Simulation.step``, the serial bytes written
  to the ptys, the wait until they are readable (``PtyPort.await_readable``), the encoder
  frames encoded.
- ``hop_trace``: ``serve --lockstep`` as a child process and a client that sends node 0's
  torque and waits for the period's last encoder frame (node 1's), as ``onboard run`` does.
  Every record on the vcan wire carries its sender's ``time.time()``
  (:mod:`sim_bridge.vcan.wire`), so for each period: ``t_send`` (client) -> ``t_encoded`` (the
  simulator encoded the encoder frames: after its step) -> ``t_received`` (client).
  ``inbound_us`` = torque frame to the simulator's step done (the wire in, the simulator's
  wake-up and its whole step), ``outbound_us`` = encoder frames from the simulator to the
  client (the wire out and the client's wake-up).

``python -m bench.lockstep_hops`` prints one JSON document (p50 / p90 in microseconds).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import time
from typing import Any

import can
import numpy as np

from bench.lockstep_bench import _Served
from onboard.protocols import odrive_can as oc
from sim_bridge.emulators.drive import Frame
from sim_bridge.emulators.pty import PtyPort
from sim_bridge.simulation import SimConfig, Simulation
from sim_bridge.vcan import VirtualCanBus, wire

ENC1 = oc.make_id(1, oc.CmdId.GET_ENCODER_ESTIMATES)


def _percentiles(samples_s: list[float]) -> dict[str, float]:
    us = np.asarray(samples_s) * 1e6
    return {"p50": round(float(np.percentile(us, 50)), 1),
            "p90": round(float(np.percentile(us, 90)), 1)}


def serve_step_costs(steps: int = 3000) -> dict[str, dict[str, float]]:
    """The simulator's work per lockstep period, in-process (perf_counter around each part)."""
    sim = Simulation(SimConfig(course="flat"))
    imu, rtk = PtyPort("imu"), PtyPort("rtk")
    readers = [os.open(port.path, os.O_RDONLY | os.O_NONBLOCK) for port in (imu, rtk)]
    parts: dict[str, list[float]] = {k: [] for k in
                                     ("receive", "step", "pty_write", "pty_await", "encode")}
    start = Frame(*oc.encode(oc.SetAxisState(oc.AxisState.CLOSED_LOOP_CONTROL), 0))
    sim.receive(start)
    try:
        for k in range(steps):
            t0 = time.perf_counter()
            can_id, data = oc.encode(oc.SetInputTorque(0.5 * math.sin(0.01 * k)), 0)
            sim.receive(Frame(can_id, data))
            t1 = time.perf_counter()
            out = sim.step()
            t2 = time.perf_counter()
            imu.mark()
            rtk.mark()
            for packet in out.imu:
                imu.write_message(packet)
            for epoch in out.rtk:
                rtk.write_message(epoch)
            t3 = time.perf_counter()
            deadline = time.monotonic() + 0.1
            imu.await_readable(deadline)
            rtk.await_readable(deadline)
            t4 = time.perf_counter()
            b"".join([wire.encode_frame(can.Message(arbitration_id=f.arbitration_id,
                                                    data=f.data, is_extended_id=False), False)
                      for f in out.frames])
            t5 = time.perf_counter()
            for name, a, b in (("receive", t0, t1), ("step", t1, t2), ("pty_write", t2, t3),
                               ("pty_await", t3, t4), ("encode", t4, t5)):
                parts[name].append(b - a)
            for fd in readers:  # a reader that drains each period, as the onboard loop does
                _drain(fd)
    finally:
        for fd in readers:
            os.close(fd)
        imu.close()
        rtk.close()
    return {name: _percentiles(v) for name, v in parts.items()}


def _drain(fd: int) -> None:
    with contextlib.suppress(BlockingIOError):
        while os.read(fd, 65536):
            pass


def hop_trace(steps: int = 3000) -> dict[str, Any]:
    """Timestamps of each period through ``serve --lockstep`` (see the module docstring)."""
    served = _Served("--lockstep", "--course", "flat")
    bus = VirtualCanBus(served.endpoints["can"]["channel"])
    inbound, outbound, period = [], [], []
    try:
        bus.send(_message(oc.SetAxisState(oc.AxisState.CLOSED_LOOP_CONTROL)))
        last = time.time()
        for k in range(steps):
            t_send = time.time()
            bus.send(_message(oc.SetInputTorque(0.5 * math.sin(0.01 * k))))
            while True:
                msg = bus.recv(5.0)
                if msg is None:
                    raise RuntimeError(f"no encoder frame after command {k}")
                if msg.arbitration_id == ENC1:
                    break
            t_encoded, t_received = bus.last_sender_timestamp, msg.timestamp
            inbound.append(t_encoded - t_send)
            outbound.append(t_received - t_encoded)
            period.append(t_received - last)
            last = t_received
    finally:
        bus.shutdown()
        served.close()
    return {"period_us": _percentiles(period[10:]), "inbound_us": _percentiles(inbound[10:]),
            "outbound_us": _percentiles(outbound[10:]),
            "sim_s_per_wall_s": round(len(period) / 500.0 / sum(period), 2),
            "hub": "in the simulator" if served.endpoints.get("hub_pid") == served.endpoints["pid"]
            else "child process"}


def _message(msg: oc.Message) -> can.Message:
    can_id, data = oc.encode(msg, 0)
    return can.Message(arbitration_id=can_id, data=data, is_extended_id=False)


def run() -> dict[str, Any]:
    """Both measurements."""
    return {"serve_step_us": serve_step_costs(), "hop_trace": hop_trace()}


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
