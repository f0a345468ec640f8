"""``make bench``: measures the hot paths and writes ``bench/results.json``.

Every figure names its unit; machine noise is handled with warm-up, repeats and medians.
"""

from __future__ import annotations

import json
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from bench import loop_bench, stack_bench, vcan_bench
from onboard.control.registry import CONTROLLER_NAMES, make_controller
from onboard.msgs import PlanarState, Reference
from sim_bridge.desk import DeskSetup, run_experiment

RESULTS_PATH = Path(__file__).with_name("results.json")


def control_step_us(name: str, steps: int = 5000, repeats: int = 5) -> dict[str, float]:
    """Cost of one controller step (us) along a realistic closed-loop state sequence."""
    run = run_experiment(make_controller(name), DeskSetup(experiment=1, course="flat"))
    trace = run.trace
    states = [
        PlanarState(float(x), float(v), float(p), 0.0)
        for x, v, p in zip(trace.x_m[:steps], run.speed_m_s[:steps], trace.phi_rad[:steps],
                           strict=True)
    ]
    samples: list[float] = []
    for _ in range(repeats):
        controller = make_controller(name)
        for k, state in enumerate(states):
            ref = Reference(3.0 * k * 0.002, 3.0, 0.0)
            t0 = time.perf_counter_ns()
            controller.step(state, ref, 0.002)
            samples.append((time.perf_counter_ns() - t0) / 1000.0)
    arr = np.array(samples)
    return {"p50": round(float(np.percentile(arr, 50)), 2),
            "p99": round(float(np.percentile(arr, 99)), 2)}


def desk_speed_x_realtime(name: str, repeats: int = 3) -> float:
    """Simulated seconds per wall second of experiment 1 on the paper course at 500 Hz."""
    speeds = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run = run_experiment(make_controller(name), DeskSetup(experiment=1, course="paper"))
        speeds.append(float(run.trace.t_s[-1]) / (time.perf_counter() - t0))
    return round(statistics.median(speeds), 1)


def main() -> None:
    units = {
        "control_step_us": "microseconds per controller step, p50/p99 over 5x5000 steps",
        "desk_speed_x_realtime": "simulated s per wall s, experiment 1, paper course, 500 Hz",
        "can_rtt_us_p50": "us, virtual CAN round trip between two processes via the hub",
        "can_rtt_us_p99": "us, as can_rtt_us_p50, 99th percentile",
        "can_throughput_frames_per_s": "classic frames/s one way through the hub",
        "estimator_step_us": "us, EKF predict + one encoder update (p50/p99)",
        "loop_500hz": "wall-clock loop at 500 Hz for 10 s, estimator + F-AIHSMC as the tick",
        "loop_1khz": "wall-clock loop at 1 kHz for 10 s, estimator + F-AIHSMC as the tick",
        "tick_compute_us_p50": "us, whole onboard tick (read, estimate, control, write, log) in "
                               "the lockstep full stack, from the onboard log",
        "lockstep_speed_x_realtime": "vehicle s per wall s, serve --lockstep + onboard run + "
                                     "GCS, GUIDED 3 m/s",
    }
    step_us: dict[str, dict[str, float]] = {}
    desk_speed: dict[str, float] = {}
    print(f"{'controller':<10} {'step p50 us':>12} {'step p99 us':>12} {'desk x realtime':>16}")
    for name in CONTROLLER_NAMES:
        step_us[name] = control_step_us(name)
        desk_speed[name] = desk_speed_x_realtime(name)
        print(
            f"{name:<10} {step_us[name]['p50']:>12.1f} {step_us[name]['p99']:>12.1f} "
            f"{desk_speed[name]:>16.1f}"
        )
    estimator = loop_bench.estimator_step_us()
    print(f"{'estimator_step_us':<32} {estimator['p50']:>12.1f} (p99 {estimator['p99']:.1f})")
    loops = {key: loop_bench.wall_loop(rate, 10.0)
             for key, rate in (("loop_500hz", 500.0), ("loop_1khz", 1000.0))}
    for key, figures in loops.items():
        print(f"{key:<32} period p99 {figures['period_p99_us']:.1f} us, "
              f"overruns {figures['overrun_pct']:.3f} %, compute p50 "
              f"{figures['compute_p50_us']:.1f} us")
    stack = stack_bench.run()
    for key, value in stack.items():
        print(f"{key:<32} {value:>12.1f}")
    can_figures = vcan_bench.run()
    for key, value in can_figures.items():
        print(f"{key:<32} {value:>12.1f}")
    results = {
        "machine": {"python": platform.python_version(), "processor": platform.machine()},
        "units": units,
        "control_step_us": step_us,
        "desk_speed_x_realtime": desk_speed,
        "estimator_step_us": estimator,
        **loops,
        **stack,
        **can_figures,
    }
    RESULTS_PATH.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {RESULTS_PATH}")


if __name__ == "__main__":
    main()
