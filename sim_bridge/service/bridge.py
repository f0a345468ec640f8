"""The simulator service (``spherepilot-sim serve``): the composition root of the simulator.

Wires the vcan hub, inside this process and driven by its loop (:mod:`sim_bridge.vcan.local`:
a client's frame reaches the simulator in one socket hop; or, with ``BridgeConfig.can``, any
python-can bus: :mod:`sim_bridge.service.sim_can`), the
:class:`~sim_bridge.service.simulation.Simulation` (plant, course, drives, IMU, RTK, faults), two
pseudo-terminals and a clock, then publishes the endpoints (docs/interfaces.md)::

    {"can": {"interface": "spherepilot_vcan", "channel": "127.0.0.1:PORT"},
     "imu": {"port": "/dev/pts/N", "baud": 921600}, "rtk": {"port": "/dev/pts/M", "baud": 115200},
     "clock": "lockstep", "rate_hz": 500, "drives": [0, 1], "pid": ..., "hub_pid": <pid>,
     "seed": 0, "course": "paper", "speedup": null}

(``hub_pid``: the process that runs the hub, this one; on a configured bus: its
``{"interface", "channel"[, "bitrate"]}`` and ``"hub_pid": null``).

Clocks (one thread, no GIL contention; the hub is served while the loop waits for frames):

- ``realtime``: one plant step per ``1 / rate_hz`` of wall time divided by ``speedup``
  (deadlines from one anchor: no drift), holding the last torque command; frames received
  between deadlines act at once. A loop behind its deadlines catches up (taking the frames
  waiting between steps); only past ``REALTIME_MAX_LAG_S`` behind does it re-anchor (counted):
  a re-anchor pauses the simulated world against the wall clock, which hardware never does
  (the RTK's UTC stamps then jump against the host's clock: 0.6 m position resets at 3 m/s).
- ``lockstep``: one step per Set_Input_Torque for node 0 (node-1 commands are handled but do
  not advance time). A step writes the period's IMU/RTK bytes to the ptys BEFORE it sends the
  encoder frames of nodes 0 and 1, and waits until the kernel has made them readable (see
  :mod:`sim_bridge.emulators.pty`), so a client woken by node 0's encoder can read them.
  ``speedup`` caps it at that many times real time. While no step happens for
  ``idle_heartbeat_s`` (wall), every drive's Heartbeat is sent every ``idle_heartbeat_s``, so
  a client can find the drives before it commands them. Deterministic for a seed.
  With ``free_run_after_s``, once ``free_run_after_s`` of wall time passed without a tick
  (after the first simulated second), time goes on by itself at ``speedup`` (default 1) times
  real time, holding the last torque, until the next tick: a client that died no longer
  freezes the world, so the drives' watchdogs act as on the robot (counted in ``free_runs``
  and ``free_steps``).

``truth_log_path``: every step's true state
(:data:`~sim_bridge.service.simulation.TRUTH_COLUMNS`, then
``mono_s``: ``time.monotonic()`` at the step, the clock the onboard log's ``mono_s`` shares) in
an onboard-format ``.splog`` (:mod:`onboard.log`), for tests that need the ground truth.
"""

from __future__ import annotations

import contextlib
import gc
import json
import logging
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

import can

from onboard.log import LogFormatError, LogWriter
from onboard.support.fileio import write_atomically
from sim_bridge.emulators.drive import Frame
from sim_bridge.emulators.pty import PtyPort
from sim_bridge.service.sim_can import DriveBus, SimCanBus
from sim_bridge.service.simulation import TRUTH_COLUMNS, SimConfig, Simulation, StepOutput
from sim_bridge.vcan import wire
from sim_bridge.vcan.local import HubMemberBus

LOG = logging.getLogger(__name__)
IMU_BAUD = 921_600
RTK_BAUD = 115_200
MAX_LAG_S = 0.1
REALTIME_MAX_LAG_S = 0.5
INPUT_POLL_STEPS = 20  # read what readers wrote to the ptys every this many steps
SERIAL_DELIVERY_TIMEOUT_S = 0.1  # lockstep: longest wait for a step's serial bytes to be readable
# (below the client's 0.25 s "frames lost" wait: a starved kernel worker delays data, not time)
Clock = Literal["lockstep", "realtime"]


class BridgeError(RuntimeError):
    """The service cannot start or keep running (one-line message)."""


@dataclass(frozen=True, slots=True)
class BridgeConfig:
    """How to run the service."""

    sim: SimConfig = field(default_factory=SimConfig)
    clock: Clock = "lockstep"
    speedup: float | None = None
    endpoints_path: Path | None = None
    duration_s: float | None = None  # stop after this much SIMULATED time
    idle_heartbeat_s: float = 0.1
    free_run_after_s: float | None = None  # lockstep: wall silence before time goes on alone
    truth_log_path: Path | None = None
    can: SimCanBus | None = None  # the drives' bus; None = start the built-in hub

    def __post_init__(self) -> None:
        if self.clock not in ("lockstep", "realtime"):
            raise ValueError(f"clock must be lockstep or realtime, not {self.clock!r}")
        if self.speedup is not None and not self.speedup > 0.0:
            raise ValueError("speedup must be > 0")
        if self.duration_s is not None and not self.duration_s > 0.0:
            raise ValueError("duration must be > 0")
        if self.free_run_after_s is not None and not self.free_run_after_s > 0.0:
            raise ValueError("free_run_after_s must be > 0")


class Bridge:
    """The running service: ``start()`` -> endpoints, ``run()`` until ``request_stop()`` or
    the duration, ``close()`` (idempotent; also on ``with`` exit)."""

    def __init__(self, config: BridgeConfig) -> None:
        self.config = config
        self.sim = Simulation(config.sim)
        self.bus: HubMemberBus | DriveBus | None = None
        self.imu_port: PtyPort | None = None
        self.rtk_port: PtyPort | None = None
        self.endpoints: dict[str, Any] = {}
        self.overruns = 0
        self.idle_bursts = 0  # wall-clock heartbeat bursts sent while lockstep waited
        self.free_runs = 0  # lockstep: times time went on without the client
        self.free_steps = 0
        self.truth: LogWriter | None = None
        self._last_tick_wall = 0.0
        self._free_next: float | None = None
        self._warned_at = -1e9
        self._stop = False
        self._wall_start = 0.0

    # -- lifecycle -----------------------------------------------------------------------

    def start(self) -> dict[str, Any]:
        """Start the hub (or open the configured bus), open the ptys, write the endpoints;
        return them."""
        c, s = self.config, self.config.sim
        try:
            if c.can is None:
                self.bus = HubMemberBus()
                can_endpoint: dict[str, Any] = {"interface": wire.INTERFACE_NAME,
                                                "channel": self.bus.channel}
            else:
                can_endpoint = c.can.endpoint()
                self.bus = DriveBus(c.can, sorted(self.sim.drives))
            self.imu_port = PtyPort("imu")
            self.rtk_port = PtyPort("rtk")
        except (can.CanError, OSError, ValueError, ImportError,
                NotImplementedError) as exc:
            where = "" if c.can is None else f" on CAN {c.can.interface} {c.can.channel}"
            hint = ""
            if c.can is not None and c.can.interface == "socketcan":
                hint = (f"; is the link up? ('ip link show {c.can.channel}'; a vcan0: "
                        "deploy/vcan-up.sh)")
            raise BridgeError(f"cannot start the simulator{where}: "
                              f"{exc or type(exc).__name__}{hint}") from exc
        if c.truth_log_path is not None:
            try:
                self.truth = LogWriter(c.truth_log_path, (*TRUTH_COLUMNS, ("mono_s", "s")),
                                       on_full="wait",
                                       overwrite=True, meta={"rate_hz": s.rate_hz,
                                                             "seed": s.seed})
            except LogFormatError as exc:
                raise BridgeError(str(exc)) from exc
        # A full collection walks ~120,000 objects (numpy, numba, the plant) with the lock
        # held: ~110 ms here, a stalled world on the wall clock. Freeze what exists now,
        # before the endpoints say the simulator is ready (clients time it from then).
        gc.collect()
        gc.freeze()
        rate: float | int = int(s.rate_hz) if float(s.rate_hz).is_integer() else s.rate_hz
        self.endpoints = {
            "can": can_endpoint,
            "imu": {"port": self.imu_port.path, "baud": IMU_BAUD},
            "rtk": {"port": self.rtk_port.path, "baud": RTK_BAUD},
            "clock": c.clock, "rate_hz": rate, "drives": sorted(self.sim.drives),
            "pid": os.getpid(), "hub_pid": os.getpid() if c.can is None else None,
            "seed": s.seed, "course": s.course,
            "speedup": c.speedup,
        }
        if c.endpoints_path is not None:
            try:
                write_atomically(c.endpoints_path, json.dumps(self.endpoints) + "\n")
            except OSError as exc:
                raise BridgeError(f"cannot write endpoints file {c.endpoints_path}: "
                                  f"{exc.strerror}") from exc
        LOG.info("simulator ready: %s clock at %s Hz, CAN %s %s, IMU %s, RTK %s", c.clock, rate,
                 can_endpoint["interface"], can_endpoint["channel"], self.imu_port.path,
                 self.rtk_port.path)
        return self.endpoints

    def request_stop(self) -> None:
        """Ask the loop to return (safe from a signal handler)."""
        self._stop = True

    def close(self) -> None:
        """Close the bus (the hub's clients lose their connection), close the ptys (the
        endpoints file is kept)."""
        if self.bus is not None:
            with contextlib.suppress(Exception):
                self.bus.shutdown()
            self.bus = None
        for port in (self.imu_port, self.rtk_port):
            if port is not None:
                port.close()
        if self.truth is not None:
            truth, self.truth = self.truth, None
            try:
                truth.close()
            except LogFormatError as exc:
                LOG.error("%s", exc)

    def __enter__(self) -> Bridge:
        self.start()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def summary(self) -> dict[str, Any]:
        """Counters of the run (JSON-friendly)."""
        wall = time.monotonic() - self._wall_start if self._wall_start else 0.0
        out = self.sim.summary()
        out.update(wall_s=round(wall, 3), overruns=self.overruns, idle_bursts=self.idle_bursts,
                   free_runs=self.free_runs, free_steps=self.free_steps)
        if isinstance(self.bus, DriveBus):
            out.update(can_send_errors=self.bus.send_errors,
                       can_error_frames=self.bus.error_frames)
        for name, port in (("imu_pty", self.imu_port), ("rtk_pty", self.rtk_port)):
            if port is not None:
                out[name] = asdict(port.stats)
        return out

    # -- loops ---------------------------------------------------------------------------

    def run(self) -> None:
        """Serve until :meth:`request_stop`, the duration, or a lost hub (BridgeError)."""
        if self.bus is None:
            raise BridgeError("start() the bridge before run()")
        self._wall_start = time.monotonic()
        try:
            if self.config.clock == "realtime":
                self._run_realtime()
            else:
                self._run_lockstep()
        except can.CanOperationError as exc:
            raise BridgeError(f"lost the CAN bus: {exc}") from exc

    def _done(self) -> bool:
        d = self.config.duration_s
        return self._stop or (d is not None and self.sim.time_s >= d - 1e-9)

    def _run_realtime(self) -> None:
        wall_dt = self.sim.dt_s / (self.config.speedup or 1.0)
        anchor, steps = time.monotonic(), 0
        while not self._done():
            deadline = anchor + (steps + 1) * wall_dt
            self._serve_until(deadline)
            if self._stop:
                break
            self._step()
            steps += 1
            now = time.monotonic()
            if now - deadline > REALTIME_MAX_LAG_S:
                self.overruns += 1
                if now - self._warned_at > 5.0:
                    self._warned_at = now
                    LOG.warning("realtime loop %.0f ms behind (too fast a --speedup for this "
                                "CPU?): re-anchoring, %d times so far", (now - deadline) * 1e3,
                                self.overruns)
                anchor, steps = now, 0

    def _serve_until(self, deadline: float) -> None:
        """Handle frames until ``deadline``; a deadline already past still takes the frames
        waiting now (a late loop catching up must not starve the drives' watchdogs: hardware
        hears every frame when it comes)."""
        bus = self.bus
        assert bus is not None
        while not self._stop:
            left = deadline - time.monotonic()
            msg = bus.recv(max(0.0, left))
            if msg is not None:
                self._receive(msg)
            elif left <= 0.0:
                return

    def _run_lockstep(self) -> None:
        bus = self.bus
        assert bus is not None
        idle_s = self.config.idle_heartbeat_s
        speedup = self.config.speedup
        next_heartbeat = time.monotonic()
        next_step_wall = 0.0
        self._last_tick_wall = time.monotonic()
        self._free_next = None
        while not self._done():
            now = time.monotonic()
            if self._free_run_due(now):
                next_heartbeat = time.monotonic() + idle_s
                continue
            if now >= next_heartbeat and self._free_next is None:
                self._send(self.sim.idle_heartbeats())
                self.idle_bursts += 1
                next_heartbeat = now + idle_s
                self._poll_ptys()
            wait = min(next_heartbeat - now, 0.1)
            if (self.config.free_run_after_s is not None
                    and self.sim.step_index >= self.sim.config.rate_hz):
                wake = (self._free_next if self._free_next is not None
                        else self._last_tick_wall + self.config.free_run_after_s)
                wait = min(wait, wake - now)
            msg = bus.recv(max(0.0, wait))
            if msg is None or not self._receive(msg):
                continue
            self._free_next = None
            self._last_tick_wall = time.monotonic()
            if speedup is not None:
                now = time.monotonic()
                next_step_wall = max(next_step_wall, now)
                if next_step_wall > now:
                    time.sleep(next_step_wall - now)
                next_step_wall += self.sim.dt_s / speedup
            self._step()
            next_heartbeat = time.monotonic() + idle_s

    def _free_run_due(self, now: float) -> bool:
        """Lockstep with ``free_run_after_s``: take one wall-clock step if one is due."""
        after = self.config.free_run_after_s
        if after is None or self.sim.step_index < self.sim.config.rate_hz:
            return False  # a client slow to start is not a dead one
        if self._free_next is None:
            if now - self._last_tick_wall < after:
                return False
            self._free_next = now
            self.free_runs += 1
            LOG.warning("no torque command for %.1f s (wall): time goes on without the client "
                        "at t = %.3f s (simulated)", now - self._last_tick_wall, self.sim.time_s)
        if now < self._free_next:
            return False
        if now - self._free_next > MAX_LAG_S:
            self._free_next = now  # too slow a machine: re-anchor rather than burst
        self._step()
        self.free_steps += 1
        self._free_next += self.sim.dt_s / (self.config.speedup or 1.0)
        return True

    def _receive(self, msg: can.Message) -> bool:
        """Hand a bus frame to the simulation, send its answers; True if it is a lockstep tick."""
        if msg.is_error_frame:
            return False
        frame = Frame(msg.arbitration_id, bytes(msg.data), msg.is_remote_frame,
                      msg.is_extended_id)
        answers, advances = self.sim.receive(frame)
        self._send(answers)
        return advances

    def _step(self) -> None:
        out: StepOutput = self.sim.step()
        if self.truth is not None:
            self.truth.append([*self.sim.truth_row(), time.monotonic()])
        assert self.imu_port is not None and self.rtk_port is not None
        lockstep = self.config.clock == "lockstep"
        if lockstep:
            self.imu_port.mark()
            self.rtk_port.mark()
        for packet in out.imu:
            self.imu_port.write_message(packet)
        for epoch in out.rtk:
            self.rtk_port.write_message(epoch)
        if lockstep:  # the period's bytes readable before its encoder frames: the step's data
            deadline = time.monotonic() + SERIAL_DELIVERY_TIMEOUT_S
            self.imu_port.await_readable(deadline)
            self.rtk_port.await_readable(deadline)
        self._send(out.frames)
        if self.sim.step_index % INPUT_POLL_STEPS == 0:
            self._poll_ptys()

    def _poll_ptys(self) -> None:
        """Retry backlogged output, take what readers wrote (IMU commands get answers)."""
        assert self.imu_port is not None and self.rtk_port is not None
        for port in (self.imu_port, self.rtk_port):
            if port.backlog_bytes:
                port.flush()
        data = self.imu_port.read_input()
        if data:
            for reply in self.sim.imu.feed_input(data):
                self.imu_port.write_message(reply)
        self.rtk_port.read_input()  # a BD982 ignores what we do not emulate: just drain it

    def _send(self, frames: list[Frame]) -> None:
        """Put ``frames`` on the bus in order with ONE socket write per client (the period's
        encoder frames of every drive together): one client wake-up per period instead of
        one per frame."""
        bus = self.bus
        assert bus is not None
        if frames:
            bus.send_batch([can.Message(arbitration_id=f.arbitration_id, data=f.data,
                                        is_extended_id=False) for f in frames])
