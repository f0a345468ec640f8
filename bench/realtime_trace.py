"""Where a drive frame's time goes on the wall clock: its timestamps at each hop.

Runs ``spherepilot-sim serve --realtime`` and ``spherepilot-gcs run`` as processes and the
onboard service IN THIS PROCESS (the real :func:`onboard.service.run_service`, so the threads
and the interpreter lock are the real ones), with two probes added from outside:

- every encoder frame of drive 0 as the drive client handles it: the simulator's send time (the
  vcan record's sender stamp, ``time.time()``), the wall time the client handled it and the
  thread that did;
- every tick: its start (``time.time()``) and drive 0's encoder count it consumed.

Then, per thread, CPU time and run-queue wait (``/proc/self/task/*/schedstat``: time runnable
but not running, i.e. waiting for a core). A frame's delay from the simulator to the client
that the run queue does not explain was spent waiting for the interpreter lock.

``python -m bench.realtime_trace [--io threads|poll] [--switch-us N] [--hog] [--exp 1]``
"""

from __future__ import annotations

import argparse
import contextlib
import faulthandler
import gc
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from bench.realtime_check import _env, _free_udp_port, _stop, cpu_hog, hardware_sched
from onboard.drivers.can_drive import CanDriveClient
from onboard.protocols import odrive_can as oc
from onboard.service import ServiceOptions, all_params, run_service
from onboard.setup.config import VehicleConfig
from onboard.setup.devices import DeviceConfig
from onboard.vehicle import Vehicle

ENCODER_0 = oc.make_id(0, oc.CmdId.GET_ENCODER_ESTIMATES)
TASKS_EVERY = 500  # ticks between samples of the per-thread CPU counters


def _tasks() -> dict[int, dict[str, float]]:
    """Per native thread id: CPU s and run-queue wait s so far (schedstat), wake-ups."""
    out = {}
    for tid in os.listdir("/proc/self/task"):
        with contextlib.suppress(OSError, ValueError):
            run_ns, wait_ns, slices = Path(f"/proc/self/task/{tid}/schedstat").read_text().split()
            out[int(tid)] = {"cpu_s": int(run_ns) * 1e-9, "runqueue_s": int(wait_ns) * 1e-9,
                             "slices": int(slices)}
    return out


class Probes:
    """The two probes, installed on the classes for the life of this process."""

    def __init__(self) -> None:
        self.frames: list[tuple[float, float, int, str]] = []  # sent, handled, count, thread
        self.ticks: list[tuple[float, int]] = []  # start, encoder count consumed
        self.names: dict[int, str] = {}
        self.tasks: dict[int, dict[str, float]] = {}  # the latest sample, every TASKS_EVERY

    def start_sampler(self, stall_s: float = 0.008) -> None:
        """A thread that, when no tick started for ``stall_s``, records every thread's stack
        (what the loop waits for); at most 10 stalls."""
        self.stalls: list[dict[str, list[str]]] = []

        def sample() -> None:
            seen = -1.0
            while len(self.stalls) < 10:
                time.sleep(0.002)
                if not self.ticks:
                    continue
                last = self.ticks[-1][0]
                if time.time() - last > stall_s and last != seen:
                    seen = last
                    names = {t.ident: t.name for t in threading.enumerate()}
                    self.stalls.append({
                        names.get(ident, str(ident)): [
                            f"{f.filename.rsplit('/', 2)[-1]}:{f.lineno} {f.name}"
                            for f in traceback.extract_stack(frame)[-4:]]
                        for ident, frame in sys._current_frames().items()})

        threading.Thread(target=sample, daemon=True, name="stall-sampler").start()

    def time_methods(self, targets: list[tuple[type, str]], over_s: float = 0.005) -> None:
        """Wrap each ``(class, method)``: calls longer than ``over_s`` are recorded in
        ``self.slow`` as (wall time, name, ms)."""
        self.slow: list[tuple[float, str, float]] = []
        for cls, name in targets:
            original = getattr(cls, name)

            def timed(*args: Any, _f: Any = original, _n: str = f"{cls.__name__}.{name}",
                      **kwargs: Any) -> Any:
                began = time.perf_counter()
                try:
                    return _f(*args, **kwargs)
                finally:
                    took = time.perf_counter() - began
                    if took > over_s and len(self.slow) < 200:
                        self.slow.append((time.time(), _n, round(took * 1e3, 1)))

            setattr(cls, name, timed)

    def time_gc(self, over_s: float = 0.002) -> None:
        """Record collections longer than ``over_s``: (wall time, generation, ms, thread)."""
        self.gc_slow: list[tuple[float, int, float, str]] = []
        began = [0.0]

        def callback(phase: str, info: dict[str, int]) -> None:
            now = time.perf_counter()
            if phase == "start":
                began[0] = now
            elif now - began[0] > over_s and len(self.gc_slow) < 100:
                self.gc_slow.append((time.time(), info["generation"],
                                     round((now - began[0]) * 1e3, 1),
                                     threading.current_thread().name))

        gc.callbacks.append(callback)

    def install(self) -> None:
        handle = CanDriveClient.on_message_received
        tick = Vehicle.tick
        probes = self

        def on_message(client: CanDriveClient, msg: Any) -> None:
            handled = time.time()
            handle(client, msg)
            if msg.arbitration_id == ENCODER_0 and not msg.is_remote_frame:
                sent = float(getattr(client.bus, "last_sender_timestamp", np.nan))
                me = threading.current_thread()
                probes.names[me.native_id or 0] = me.name
                probes.frames.append((sent, handled, client.encoder_frames(0), me.name))

        dump = os.environ.get("TRACE_DUMP_MS")  # a tick longer than this: every stack

        def on_tick(vehicle: Vehicle, t_s: float) -> None:
            start = time.time()
            if dump:
                faulthandler.dump_traceback_later(float(dump) / 1e3)
            tick(vehicle, t_s)
            if dump:
                faulthandler.cancel_dump_traceback_later()
            me = threading.current_thread()
            probes.names[me.native_id or 0] = "control loop"
            if vehicle.snaps:
                probes.ticks.append((start, vehicle.snaps[0].encoder_frames))
            if len(probes.ticks) % TASKS_EVERY == 0:  # while every thread is still alive
                probes.tasks = _tasks()
                probes.names.update({t.native_id or 0: t.name for t in threading.enumerate()})

        CanDriveClient.on_message_received = on_message  # type: ignore[method-assign]
        Vehicle.tick = on_tick  # type: ignore[method-assign]

    def report(self) -> dict[str, Any]:
        f = np.array([(s, h, c) for s, h, c, _ in self.frames])
        t = np.array(self.ticks)
        if f.size == 0 or t.size == 0:
            return {"error": "no frames or no ticks"}
        sent, handled, count = f[:, 0], f[:, 1], f[:, 2]
        consumer = np.searchsorted(t[:, 1], count)  # first tick whose count reached it
        ok = consumer < len(t)
        consumed = t[consumer[ok], 0]
        gaps = np.diff(handled)
        return {
            "frames": int(len(f)), "ticks": int(len(t)),
            "reader_threads": sorted({name for *_, name in self.frames}),
            "sim_to_client_ms": _dist((handled - sent) * 1e3),
            "client_to_tick_ms": _dist((consumed - handled[ok]) * 1e3),
            "sim_to_tick_ms": _dist((consumed - sent[ok]) * 1e3),
            "client_gap_ms": _dist(gaps * 1e3),
            "gaps_over_7ms": int((gaps > 0.007).sum()), "gaps_over_10ms": int((gaps > 0.01).sum()),
            "tick_period_ms": _dist(np.diff(t[:, 0]) * 1e3),
            "long_ticks": _long(t[:, 0], 0.01),
            "long_frame_gaps": _long(handled, 0.01),
        }


def _slow_targets() -> list[tuple[type, str]]:
    """The parts of a tick, to find the one that takes a long tick (TRACE_SLOW=1)."""
    from onboard.estimation import PlanarEstimator
    from onboard.log import LogWriter
    from onboard.mavlink.endpoint import MavlinkEndpoint
    from onboard.sensors.inputs import SensorInputs

    return [(PlanarEstimator, "predict"), (PlanarEstimator, "estimate"),
            (SensorInputs, "encoder"), (SensorInputs, "imu"), (SensorInputs, "rtk"),
            (Vehicle, "_read_sensors"), (Vehicle, "_health"), (Vehicle, "_run_failsafes"),
            (Vehicle, "_follow_rtk_events"), (Vehicle, "_build_telemetry"),
            (Vehicle, "_switch"), (LogWriter, "append"), (MavlinkEndpoint, "push_statustext"),
            (CanDriveClient, "set_input_torque"), (CanDriveClient, "snapshot"),
            (CanDriveClient, "read_ready")]


def _long(stamps: np.ndarray, over_s: float) -> list[tuple[float, float]]:
    """(seconds since the first stamp, gap ms) of the gaps over ``over_s`` (at most 12)."""
    gaps = np.diff(stamps)
    idx = np.nonzero(gaps > over_s)[0][:12]
    return [(round(float(stamps[i] - stamps[0]), 3), round(float(gaps[i]) * 1e3, 1))
            for i in idx]


def _dist(x: np.ndarray) -> dict[str, float]:
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {}
    p50, p99, p999 = np.percentile(x, [50, 99, 99.9])
    return {"p50": round(float(p50), 3), "p99": round(float(p99), 3),
            "p99.9": round(float(p999), 3), "max": round(float(x.max()), 3)}


def trace(io: str, switch_us: float, exp: int, controller: str, seed: int,
          robot_sched: bool = False) -> dict[str, Any]:
    probes = Probes()
    probes.install()
    probes.time_gc()
    if os.environ.get("TRACE_STALLS"):
        probes.start_sampler()
    if os.environ.get("TRACE_SLOW"):
        probes.time_methods(_slow_targets())
    with tempfile.TemporaryDirectory(prefix="spherepilot-trace-") as tmp:
        work = Path(tmp)
        store = all_params()
        store.set("LOOP_IO_POLL", 1.0 if io == "poll" else 0.0)
        store.set("LOOP_SWITCH_US", switch_us)
        store.save(work / "p.parm")
        endpoints = work / "endpoints.json"
        serve = subprocess.Popen(
            [*(hardware_sched() if robot_sched else ()),
             sys.executable, "-m", "sim_bridge.cli", "serve", "--realtime", "--course", "paper",
             "--seed", str(seed), "--endpoints", str(endpoints)],
            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=_env())
        try:
            assert serve.stdout is not None
            hub_pid = json.loads(serve.stdout.readline())["hub_pid"]
            port = _free_udp_port()
            gcs_result: dict[str, Any] = {}
            done = threading.Event()

            def fly() -> None:
                gcs = subprocess.run(
                    [sys.executable, "-m", "ground.cli", "--master", f"udpin:127.0.0.1:{port}",
                     "--timeout", "10", "run", "--exp", str(exp), "--controller", controller,
                     "--json", "--catalog", str(work / "runs.sqlite")],
                    capture_output=True, env=_env(), check=False, timeout=180)
                with contextlib.suppress(ValueError):
                    gcs_result.update(json.loads(gcs.stdout))
                gcs_result["stderr_tail"] = gcs.stderr.decode(errors="replace")[-300:]
                done.set()
                os.kill(os.getpid(), signal.SIGTERM)

            config = VehicleConfig(mavlink_urls=(f"udpout:127.0.0.1:{port}",),
                                   params_path=work / "p.parm", log_dir=work / "logs",
                                   signing_timestamp_path=None, realtime=robot_sched)
            threading.Thread(target=fly, daemon=True).start()
            before = _tasks()
            run_service(ServiceOptions(config, DeviceConfig.from_sim_endpoints(endpoints)))
            after = probes.tasks or _tasks()
            done.wait(10)
        finally:
            _stop(serve)
            with contextlib.suppress(Exception):
                os.kill(hub_pid, signal.SIGKILL)
    out = probes.report()
    out["threads"] = _thread_table(before, after, probes.names)
    out["stalls"] = getattr(probes, "stalls", [])
    out["slow_calls"] = getattr(probes, "slow", [])
    first = probes.ticks[0][0] if probes.ticks else 0.0
    out["slow_gc"] = [(round(w - first, 3), g, ms, th) for w, g, ms, th in probes.gc_slow]
    out["gcs"] = {"complete": gcs_result.get("telemetry", {}).get("complete"),
                  "warnings": gcs_result.get("vehicle_warnings", [])[:6],
                  "tail": gcs_result.get("stderr_tail", "")[-200:]}
    out.update(io=io, switch_us=switch_us, exp=exp, controller=controller,
               load_1min=round(os.getloadavg()[0], 2))
    return out


def _thread_table(before: dict[int, dict[str, float]], after: dict[int, dict[str, float]],
                  names: dict[int, str]) -> list[dict[str, Any]]:
    named = dict(names)
    rows = []
    for tid, a in after.items():
        b = before.get(tid, {"cpu_s": 0.0, "runqueue_s": 0.0, "slices": 0})
        slices = a["slices"] - b["slices"]
        rows.append({"thread": named.get(tid, str(tid)), "cpu_s": round(a["cpu_s"] - b["cpu_s"], 3),
                     "runqueue_s": round(a["runqueue_s"] - b["runqueue_s"], 3),
                     "runqueue_per_wake_us": round(1e6 * (a["runqueue_s"] - b["runqueue_s"])
                                                   / slices, 1) if slices else None})
    return sorted(rows, key=lambda r: -r["cpu_s"])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="realtime-trace", description=__doc__.splitlines()[0])
    parser.add_argument("--io", choices=("threads", "poll"), default="threads")
    parser.add_argument("--switch-us", type=float, default=5000.0)
    parser.add_argument("--hog", action="store_true")
    parser.add_argument("--exp", type=int, default=1)
    parser.add_argument("--controller", default="fai-hsmc")
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--robot-sched", action="store_true",
                        help="the robot's scheduling (see realtime_check --sched)")
    args = parser.parse_args(argv)
    hog: Callable[[], Any] = cpu_hog if args.hog else contextlib.nullcontext
    with hog():
        out = trace(args.io, args.switch_us, args.exp, args.controller, args.seed,
                    args.robot_sched)
    out.update(hog=args.hog, robot_sched=args.robot_sched)
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
