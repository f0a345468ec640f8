"""Where one lockstep period's wall time goes: each hop of torque frame -> hub -> simulator ->
encoder frames and serial bytes -> client, with timestamps.

- ``serve_step_costs``: the simulator's own work per period IN ONE PROCESS (no I/O wait): the
  torque frame handled (``Simulation.receive``), ``Simulation.step``, the serial bytes written
  to the ptys, the wait until they are readable (``PtyPort.await_readable``), the encoder
  frames encoded.
- ``stack_hops``: the full stack (``bench/stack_bench.py run(trace=True)``: serve with a truth
  log + ``onboard run`` + a GCS): each leg of a period from the two logs' monotonic stamps.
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
from pathlib import Path
from typing import Any

import can
import numpy as np

from bench.lockstep_bench import _Served
from onboard.log import LogReader
from onboard.protocols import odrive_can as oc
from sim_bridge.emulators.drive import Frame
from sim_bridge.emulators.pty import PtyPort
from sim_bridge.service.simulation import SimConfig, Simulation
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


def stack_hops(truth_log: Path, onboard_log: Path) -> dict[str, dict[str, float]]:
    """Each leg of a full-stack lockstep period from the two logs' shared ``time.monotonic``
    stamps: the simulator's truth log (``mono_s``: its step just done) and the onboard log
    (``mono_s``: the tick's start; ``compute_us``: the previous tick's compute).

    - ``down_us``: step done -> the onboard tick starts (pty writes and their wait, the encoder
      frames encoded and sent, the socket hop, the onboard reader's wake-up and hand-off);
    - ``tick_us``: the onboard tick (its compute, the torque frame's send included);
    - ``up_us``: tick done -> the simulator's next step done (the socket hop, the simulator's
      wake-up, the frame handled, ``Simulation.step``); negative when that step ended before
      the tick did (the torque frame goes out mid-tick: the two overlapped);
    - ``period_us``: one tick start to the next."""
    sim_done = LogReader(truth_log).read()["mono_s"]
    log = LogReader(onboard_log).read()
    starts, computes = log["mono_s"][:-1], log["compute_us"][1:] * 1e-6
    keep = np.isfinite(starts) & np.isfinite(computes) & (computes > 0.0)
    keep[:-1] &= np.diff(starts) < 0.05  # one recording: not across a gap of disarmed ticks
    starts, computes = starts[keep], computes[keep]
    ends = starts + computes
    fed_by = np.searchsorted(sim_done, starts) - 1  # the step whose frames started the tick
    answered = fed_by + 1  # the step the tick's torque frame started
    ok = (fed_by >= 0) & (answered < len(sim_done))
    periods = np.diff(starts)
    return {"down_us": _percentiles(list(starts[ok] - sim_done[fed_by[ok]])),
            "tick_us": _percentiles(list(computes[ok])),
            "up_us": _percentiles(list(sim_done[answered[ok]] - ends[ok])),
            "period_us": _percentiles(list(periods[periods < 0.05]))}


def _message(msg: oc.Message) -> can.Message:
    can_id, data = oc.encode(msg, 0)
    return can.Message(arbitration_id=can_id, data=data, is_extended_id=False)


def run() -> dict[str, Any]:
    """The three measurements (the full stack: 10 vehicle seconds)."""
    from bench import stack_bench

    return {"serve_step_us": serve_step_costs(), "hop_trace": hop_trace(),
            "stack": stack_bench.run(10.0, trace=True)}


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
