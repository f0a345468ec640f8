"""Benchmarks of the onboard hot path: the estimator step and the fixed-rate loop on the wall
clock (with the whole vehicle tick as the work, see :func:`wall_loop`)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from onboard.control.registry import make_controller
from onboard.estimation import EstimatorParams, PlanarEstimator
from onboard.loop.clock import WallClock
from onboard.loop.control_loop import ControlLoop
from onboard.msgs import Reference

R_M = 0.2


def _ready_estimator() -> PlanarEstimator:
    """An estimator fed a robot at rest until it is ready."""
    est = PlanarEstimator(EstimatorParams())
    for k in range(2000):
        t = k * 0.002
        est.predict(t, 0.0)
        est.update_encoder(t, 0.0, 0.0)
        if k % 5 == 0:
            est.update_imu(t, 0.0, 0.0)
        if k % 25 == 0:
            est.update_rtk(t - 0.025, 0.0, 0.0, 0.008)
    return est


def estimator_step_us(steps: int = 5000) -> dict[str, float]:
    """predict + one encoder update (the every-tick work), microseconds."""
    est = _ready_estimator()
    samples = []
    t0 = 4.0
    for k in range(steps):
        t = t0 + k * 0.002
        x = 3.0 * (t - t0)
        start = time.perf_counter_ns()
        est.predict(t, 0.3)
        est.update_encoder(t, x / R_M, 3.0 / R_M)
        samples.append((time.perf_counter_ns() - start) / 1000.0)
    arr = np.array(samples)
    return {"p50": round(float(np.percentile(arr, 50)), 1),
            "p99": round(float(np.percentile(arr, 99)), 1)}


def wall_loop(rate_hz: float, seconds: float = 10.0, work: str = "vehicle") -> dict[str, float]:
    """The loop on the wall clock (:class:`~onboard.loop.clock.WallClock` + ControlLoop) for
    ``seconds``.

    ``work="vehicle"``: each tick is the whole onboard tick of :mod:`bench.tick_bench`
    (``Vehicle.tick`` with F-AIHSMC flying GUIDED at 3 m/s) FOLLOWED by the emulated robot's
    answer in the same thread (plant step, drive/IMU/RTK bytes decoded by the drivers), so
    the period holds more work than the robot's: ``compute_*`` is the loop's whole tick,
    ``vehicle_tick_*`` the onboard part. ``work="estimator"``: the old representative tick
    (estimator predict + encoder update, IMU at 400 Hz, RTK at 20 Hz, F-AIHSMC step)."""
    if work == "vehicle":
        return _vehicle_wall_loop(rate_hz, seconds)
    est = _ready_estimator()
    controller = make_controller("fai-hsmc")
    dt = 1.0 / rate_hz
    clock = WallClock(rate_hz)
    ticks = int(seconds * rate_hz)
    count = [0]

    def tick(t_s: float) -> None:
        k = count[0]
        count[0] += 1
        t = 4.0 + t_s
        x = 3.0 * t_s
        est.predict(t, 0.3)
        est.update_encoder(t, x / R_M, 3.0 / R_M)
        if k % max(1, round(rate_hz / 400.0)) == 0:
            est.update_imu(t, 0.0, 0.0)
        if k % max(1, round(rate_hz / 20.0)) == 0:
            est.update_rtk(t - 0.025, x, 3.0, 0.008)
        controller.step(est.estimate().planar, Reference(x, 3.0), dt)

    loop = ControlLoop(clock, tick)
    loop.run(lambda: count[0] >= ticks)
    stats = loop.stats()
    return {
        "period_p50_us": round(stats.period_p50_us, 1),
        "period_p99_us": round(stats.period_p99_us, 1),
        "period_max_us": round(stats.period_max_us, 1),
        "overrun_pct": round(100.0 * clock.overruns / max(1, ticks), 3),
        "compute_p50_us": round(stats.compute_p50_us, 1),
        "compute_p99_us": round(stats.compute_p99_us, 1),
        "ticks": float(ticks),
    }


def wall_loop_process(rate_hz: float, seconds: float = 10.0, *,
                      realtime: bool = True) -> dict[str, Any]:
    """:func:`wall_loop` in a child process that first asks for SCHED_FIFO and locked memory
    (:func:`onboard.loop.clock.try_realtime_scheduling`, what ``onboard run`` does with
    ``realtime = true``), so the rest of the benchmarks keep normal scheduling. ``scheduling``
    in the result says what was granted."""
    code = (
        "import json\n"
        "from bench import loop_bench\n"
        "from onboard.loop.clock import try_realtime_scheduling\n"
        f"granted = try_realtime_scheduling() if {realtime!r} else 'normal scheduling'\n"
        f"result = loop_bench.wall_loop({rate_hz!r}, {seconds!r})\n"
        "result['scheduling'] = granted\n"
        "print(json.dumps(result))\n"
    )
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(root), env.get("PYTHONPATH")) if p)
    proc = subprocess.run([sys.executable, "-c", code], cwd=root, env=env, capture_output=True,
                          text=True, timeout=120.0 + 2.0 * seconds, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"loop benchmark failed: {proc.stderr.strip()[-500:]}")
    result: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result


def _vehicle_wall_loop(rate_hz: float, seconds: float) -> dict[str, float]:
    from bench.tick_bench import GUIDED, _Stack

    stack = _Stack(rate_hz, "fai-hsmc", None)
    vehicle = stack.vehicle
    try:
        # arm and get moving on simulated time first (as fast as possible)
        vehicle.set_mode(GUIDED)
        for k in range(round(30.0 * rate_hz)):
            stack.time.now_s = k * stack.dt_s
            vehicle.tick(k * stack.dt_s)
            stack.answer()
            if k % 50 == 49 and vehicle.arm(True).result == 0:
                break
        if not vehicle.armed:
            raise RuntimeError("the vehicle did not arm within 30 s of vehicle time")
        vehicle.change_speed(3.0)
        clock = WallClock(rate_hz)
        ticks = int(seconds * rate_hz)
        vehicle_us = np.zeros(ticks)
        starts = np.zeros(ticks)  # every tick's start: percentiles over the whole run
        count = [0]

        def tick(t_s: float) -> None:
            # vehicle time is the simulation's (one step per tick): an overrun skips clock
            # ticks, not simulated time, so the drives' timeouts judge the data, not the CPU
            t = stack.sim.time_s
            stack.time.now_s = t
            start = time.perf_counter()
            i = min(count[0], ticks - 1)
            starts[i] = start
            vehicle.tick(t)
            vehicle_us[i] = (time.perf_counter() - start) * 1e6
            count[0] += 1
            stack.answer()

        loop = ControlLoop(clock, tick)
        loop.run(lambda: count[0] >= ticks)
        stats = loop.stats()
        armed = vehicle.armed
    finally:
        stack.close()
    if not armed:
        raise RuntimeError("the vehicle disarmed during the wall-clock loop benchmark")
    periods = np.diff(starts) * 1e6
    return {
        "period_p50_us": round(float(np.percentile(periods, 50)), 1),
        "period_p99_us": round(float(np.percentile(periods, 99)), 1),
        "period_max_us": round(float(periods.max()), 1),
        "overrun_pct": round(100.0 * clock.overruns / max(1, ticks), 3),
        "compute_p50_us": round(stats.compute_p50_us, 1),  # the last STATS_WINDOW ticks
        "compute_p99_us": round(stats.compute_p99_us, 1),
        "vehicle_tick_p50_us": round(float(np.percentile(vehicle_us, 50)), 1),
        "vehicle_tick_p99_us": round(float(np.percentile(vehicle_us, 99)), 1),
        "ticks": float(ticks),
    }


if __name__ == "__main__":
    print("estimator_step_us", estimator_step_us())
    for rate in (500.0, 1000.0):
        print(f"loop {rate:g} Hz", wall_loop(rate, 5.0))
