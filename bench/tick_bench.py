"""The whole onboard tick in one process, without the simulator's processes competing for the
CPU: what the robot's computer executes every period.

The service's own objects, wired as :mod:`onboard.service` wires them: the parameter store,
:class:`~onboard.estimation.PlanarEstimator`, :class:`~onboard.vehicle.Vehicle` (F-AIHSMC by
default), the CAN drive client on an in-process python-can bus (:class:`_WireBus`), the IMU
and RTK readers and the onboard log.
The emulated robot (:class:`~sim_bridge.service.simulation.Simulation`) answers in the same
thread in
lockstep: its frames go to the drive client's ``on_message_received`` and its Xbus/NMEA bytes to
the readers' decoders, as their reader threads would do, OUTSIDE the timed tick. The timed part
is exactly the loop's ``compute``: ``Vehicle.tick`` (read the drivers' latest values, estimate,
modes, control, write the torque frame, log row, telemetry snapshot at its rate).

``python -m bench.tick_bench`` prints one JSON document.
"""

from __future__ import annotations

import json
import struct
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can
import numpy as np

from onboard.drivers import CanDriveClient, DriveClientConfig, ImuReader, RtkReader
from onboard.estimation import PlanarEstimator
from onboard.estimation.params import estimator_params_from_store
from onboard.service import SimTime, _open_log, all_params
from onboard.setup.config import VehicleConfig
from onboard.vehicle import Devices, Vehicle
from sim_bridge.emulators.drive import Frame
from sim_bridge.service.simulation import SimConfig, Simulation

NODES = (0, 1)
GUIDED = 15
_CAN_FRAME = struct.Struct("<IB3x8s")  # struct can_frame (linux/can.h)


class _NoPort:
    """A serial port that never has data (the readers are fed by ``_on_bytes`` here)."""

    in_waiting = 0

    def read(self, size: int = 1) -> bytes:
        return b""

    def write(self, data: bytes) -> int | None:
        return len(data)

    def close(self) -> None:
        pass


class _WireBus(can.BusABC):
    """The host side of the in-process bus: ``send`` packs the frame into the SocketCAN
    ``can_frame`` layout (what the kernel copies on the robot) and queues it for the
    simulation; python-can's own "virtual" bus deep-copies every message, which the robot's
    SocketCAN path does not do."""

    def __init__(self) -> None:
        self.sent: list[can.Message] = []
        self.channel_info = "tick-bench"
        super().__init__(channel="tick-bench")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        _CAN_FRAME.pack(msg.arbitration_id, msg.dlc, bytes(msg.data).ljust(8, b"\0"))
        self.sent.append(msg)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return None, False


class _Stack:
    """Vehicle + drivers + simulation in one thread."""

    def __init__(self, rate_hz: float, controller: str, log_dir: Path | None) -> None:
        self.sim = Simulation(SimConfig(rate_hz=rate_hz, course="flat"))
        self.time = SimTime()
        self.host_bus = _WireBus()
        self.drives = CanDriveClient(self.host_bus, DriveClientConfig.for_rate(NODES, rate_hz),
                                     time_fn=self.time)  # reader thread not started: fed below
        self.imu = ImuReader(_NoPort(), time_fn=self.time)
        self.rtk = RtkReader(_NoPort(), time_fn=self.time)
        store = all_params()
        store.set("CTL_TYPE", float(("fai-hsmc", "ahsmc", "hsmc", "pid").index(controller)))
        config = VehicleConfig(params_path=None, log_dir=log_dir)
        estimator = PlanarEstimator(
            estimator_params_from_store(store, encoder_sign=config.mounting.encoder_sign))
        self.vehicle = Vehicle(config, Devices(self.drives, self.imu, self.rtk, NODES), estimator,
                               store, rate_hz=rate_hz)
        self.last_compute_s = 0.0
        self.writer = _open_log(config, self.vehicle, "wait", lambda: self.last_compute_s)
        self.dt_s = 1.0 / rate_hz

    def answer(self) -> None:
        """Deliver what the vehicle sent to the simulation; step it on a torque command and
        feed its answers to the drivers (the reader threads' work, untimed)."""
        sent, self.host_bus.sent = self.host_bus.sent, []
        for msg in sent:
            frame = Frame(msg.arbitration_id, bytes(msg.data), msg.is_remote_frame,
                          msg.is_extended_id)
            answers, advances = self.sim.receive(frame)
            self._deliver(answers)
            if advances:
                out = self.sim.step()
                self.time.now_s = self.sim.time_s
                with self.imu._lock:
                    for packet in out.imu:
                        self.imu._on_bytes(packet, self.time.now_s)
                with self.rtk._lock:
                    for epoch in out.rtk:
                        self.rtk._on_bytes(epoch, self.time.now_s)
                self._deliver(out.frames)

    def _deliver(self, frames: list[Frame]) -> None:
        for f in frames:
            self.drives.on_message_received(can.Message(
                arbitration_id=f.arbitration_id, data=f.data, is_extended_id=False,
                is_remote_frame=f.is_remote, timestamp=time.time()))

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
        self.host_bus.shutdown()


def run(seconds: float = 10.0, rate_hz: float = 500.0, controller: str = "fai-hsmc",
        repeats: int = 3) -> dict[str, Any]:
    """Tick compute (us) while flying GUIDED at 3 m/s: median over ``repeats`` runs of the
    p50/p99 of ``seconds`` of vehicle time each (after arming)."""
    p50s, p99s, maxes = [], [], []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as tmp:
            stack = _Stack(rate_hz, controller, Path(tmp))
            try:
                samples = _fly(stack, seconds)
            finally:
                stack.close()
        p50s.append(float(np.percentile(samples, 50)))
        p99s.append(float(np.percentile(samples, 99)))
        maxes.append(float(samples.max()))
    return {"p50": round(float(np.median(p50s)), 1), "p99": round(float(np.median(p99s)), 1),
            "max": round(float(np.median(maxes)), 1), "ticks": round(seconds * rate_hz)}


PROFILED_PARTS = (
    ("estimator predict", "estimator", "predict"),
    ("estimator update_encoder", "estimator", "update_encoder"),
    ("estimator update_imu", "estimator", "update_imu"),
    ("estimator update_rtk", "estimator", "update_rtk"),
    ("estimator estimate()", "estimator", "_compute_estimate"),
    ("drive snapshots", "drives", "snapshot_list"),
    ("sensor readout (less the updates)", "readout", "read"),
    ("vehicle health", "vehicle", "_health"),
    ("mode update", "mode", "update"),
    ("controller step", "controller", "step"),
    ("torque frame (python-can send)", "drives", "set_input_torque"),
    ("log row", "vehicle", "log_row"),
    ("telemetry snapshot", "vehicle", "_state"),
)
"""``(part, owner, attribute)`` timed by :func:`profile_parts`; the readout's time is reported
without the estimator updates it calls."""


def profile_parts(seconds: float = 5.0, rate_hz: float = 500.0,
                  controller: str = "fai-hsmc") -> dict[str, dict[str, float]]:
    """Where the tick's time goes: each part's time per tick (us; p50 over ticks and mean,
    which counts the parts not run every tick), by wrapping the parts' bound methods with a
    timer (~0.1 us each added). ``rest`` is the tick less the timed parts."""
    with tempfile.TemporaryDirectory() as tmp:
        stack = _Stack(rate_hz, controller, Path(tmp))
        vehicle = stack.vehicle
        owners = {"estimator": vehicle.estimator, "drives": stack.drives,
                  "readout": vehicle._readout, "vehicle": vehicle, "mode": vehicle.guided,
                  "controller": vehicle.controller}
        spent = dict.fromkeys([part for part, *_ in PROFILED_PARTS], 0.0)
        clock = time.perf_counter

        def timed(part: str, fn: Any) -> Any:
            def wrapper(*args: Any, **kwargs: Any) -> Any:
                t0 = clock()
                try:
                    return fn(*args, **kwargs)
                finally:
                    spent[part] += clock() - t0
            return wrapper

        for part, owner, attr in PROFILED_PARTS:
            setattr(owners[owner], attr, timed(part, getattr(owners[owner], attr)))
        rows: list[list[float]] = []

        def on_tick(elapsed_s: float) -> None:
            updates = sum(spent[p] for p in spent if p.startswith("estimator update"))
            row = [spent[p] for p in spent]
            row[list(spent).index("sensor readout (less the updates)")] -= updates
            rows.append([*row, elapsed_s - sum(row)])
            for p in spent:
                spent[p] = 0.0

        try:
            _fly(stack, seconds, on_tick)
        finally:
            stack.close()
    table = np.array(rows[-round(seconds * rate_hz):]) * 1e6
    names = [*spent, "rest (vehicle bookkeeping, failsafes, modes' checks)", "whole tick"]
    table = np.column_stack([table, table.sum(axis=1)])
    return {name: {"p50": round(float(np.percentile(table[:, i], 50)), 1),
                   "mean": round(float(table[:, i].mean()), 1)}
            for i, name in enumerate(names)}


def _fly(stack: _Stack, seconds: float,
         on_tick: Callable[[float], None] | None = None) -> np.ndarray:
    vehicle = stack.vehicle
    k = 0

    def tick() -> float:
        nonlocal k
        t_s = k * stack.dt_s
        stack.time.now_s = t_s
        start = time.perf_counter()
        vehicle.tick(t_s)
        stack.last_compute_s = elapsed = time.perf_counter() - start
        if on_tick is not None:
            on_tick(elapsed)
        stack.answer()
        k += 1
        return elapsed

    vehicle.set_mode(GUIDED)
    for _ in range(round(30.0 / stack.dt_s)):  # until the estimator is ready and it arms
        tick()
        if k % 50 == 0 and vehicle.arm(True).result == 0:
            break
    if not vehicle.armed:
        raise RuntimeError("the vehicle did not arm within 30 s of vehicle time")
    vehicle.change_speed(3.0)
    for _ in range(round(1.0 / stack.dt_s)):  # warm-up: start moving
        tick()
    n = round(seconds / stack.dt_s)
    samples = np.empty(n)
    for i in range(n):
        samples[i] = tick() * 1e6
    if not vehicle.armed:
        raise RuntimeError("the vehicle disarmed during the benchmark")
    return samples


if __name__ == "__main__":
    import sys

    print(json.dumps(profile_parts() if sys.argv[1:] == ["--profile"] else run(), indent=1))
