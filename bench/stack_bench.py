"""The full stack in processes: ``spherepilot-sim serve --lockstep`` + ``spherepilot-onboard
run`` + a pymavlink GCS flying GUIDED at 3 m/s. Measures the lockstep speed (vehicle seconds per
wall second) and the onboard tick compute time (from the onboard log's ``compute_us``); with
``trace=True`` also each leg of a period (:func:`bench.lockstep_hops.stack_hops`)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink import mavutil

from bench import lockstep_hops
from onboard.log import LogReader

ROOT = Path(__file__).resolve().parents[1]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    return env


def _command(gcs: mavutil.mavfile, command: int, *params: float) -> int | None:
    values = [*params, *([0.0] * (7 - len(params)))]
    gcs.mav.command_long_send(1, 1, command, 0, *values)
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
        if ack is not None and ack.command == command:
            return int(ack.result)
    return None


def run(vehicle_seconds: float = 20.0, trace: bool = False) -> dict[str, Any]:
    """Fly ``vehicle_seconds`` at 3 m/s; ``trace``: the simulator writes a truth log, and the
    legs of each period are measured from it and the onboard log."""
    with tempfile.TemporaryDirectory() as tmp:
        endpoints = Path(tmp) / "endpoints.json"
        truth = ("--truth-log", f"{tmp}/truth.splog") if trace else ()
        procs: list[subprocess.Popen[bytes]] = []
        try:
            serve = subprocess.Popen(
                [sys.executable, "-m", "sim_bridge.cli", "serve", "--lockstep", "--course",
                 "flat", "--endpoints", str(endpoints), *truth],
                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=_env())
            procs.append(serve)
            assert serve.stdout is not None
            json.loads(serve.stdout.readline())
            with mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255) as gcs:
                port = gcs.port.getsockname()[1]
                procs.append(subprocess.Popen(
                    [sys.executable, "-m", "onboard", "run", "--sim-endpoints", str(endpoints),
                     "--mavlink", f"udpout:127.0.0.1:{port}", "--log-dir", f"{tmp}/logs",
                     "--params", f"{tmp}/p.parm", "--log-level", "WARNING"],
                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=_env()))
                gcs.wait_heartbeat(timeout=30)
                _command(gcs, 176, 1.0, 15.0)
                while _command(gcs, 400, 1.0) != 0:
                    gcs.mav.heartbeat_send(6, 8, 0, 0, 0)
                    time.sleep(0.5)
                _command(gcs, 178, 1.0, 3.0, -1.0)
                first = gcs.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=10)
                start_wall, start_ms = time.monotonic(), first.time_boot_ms
                last = first
                while last.time_boot_ms - start_ms < vehicle_seconds * 1000.0:
                    gcs.mav.heartbeat_send(6, 8, 0, 0, 0)
                    msg = gcs.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=10)
                    last = msg if msg is not None else last
                wall = time.monotonic() - start_wall
                _command(gcs, 400, 0.0)
        finally:
            for proc in reversed(procs):
                proc.send_signal(signal.SIGTERM)
                try:
                    proc.wait(15)
                except subprocess.TimeoutExpired:
                    proc.kill()
        logs = sorted(Path(tmp, "logs").glob("*.splog"))
        compute = LogReader(logs[-1]).read()["compute_us"] if logs else np.array([np.nan])
        compute = compute[np.isfinite(compute) & (compute > 0.0)]
        hops = lockstep_hops.stack_hops(Path(tmp, "truth.splog"), logs[-1]) if trace else {}
        return {**hops,
            "lockstep_speed_x_realtime": round((last.time_boot_ms - start_ms) / 1000.0 / wall, 2),
            "tick_compute_us_p50": round(float(np.percentile(compute, 50)), 1),
            "tick_compute_us_p99": round(float(np.percentile(compute, 99)), 1),
        }


if __name__ == "__main__":
    print(run())
