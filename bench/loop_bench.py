"""Benchmarks of the onboard hot path: the estimator step and the fixed-rate loop on the wall
clock (with the real estimator and F-AIHSMC as the tick's work)."""

from __future__ import annotations

import time

import numpy as np

from onboard.clock import WallClock
from onboard.control.registry import make_controller
from onboard.estimation import EstimatorParams, PlanarEstimator
from onboard.loop import ControlLoop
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


def wall_loop(rate_hz: float, seconds: float = 10.0) -> dict[str, float]:
    """The loop on the wall clock with a representative tick: estimator predict + encoder
    update (+ IMU at 400 Hz, RTK at 20 Hz) + the default F-AIHSMC step."""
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


if __name__ == "__main__":
    print("estimator_step_us", estimator_step_us())
    for rate in (500.0, 1000.0):
        print(f"loop {rate:g} Hz", wall_loop(rate, 5.0))
