"""``make bench``: measures the hot paths and writes ``bench/results.json``.

Every figure is registered below with its unit and what it measured (``units`` in the JSON);
machine noise is handled with warm-up, repeats and medians (each benchmark module says how).
A figure whose benchmark fails or is missing is written as null with the reason in ``errors``,
so one broken benchmark does not lose the others. ``python -m bench.run [KEY ...]`` runs only
the figures named (all by default); the others keep their previous values in results.json.
"""

from __future__ import annotations

import importlib
import json
import platform
import statistics
import sys
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bench import (
    gil_bench,
    lockstep_bench,
    lockstep_hops,
    loop_bench,
    mavlink_bench,
    realtime_check,
    stack_bench,
    tick_bench,
    vcan_bench,
)
from onboard.control.registry import CONTROLLER_NAMES, make_controller
from onboard.msgs import PlanarState, Reference
from sim_bridge.desk.experiment import DeskSetup, run_experiment

RESULTS_PATH = Path(__file__).with_name("results.json")


@dataclass(frozen=True, slots=True)
class Figure:
    """One benchmark: ``measure()`` returns ``{key: value}`` for the ``units`` it declares."""

    name: str
    units: Mapping[str, str]
    measure: Callable[[], Mapping[str, Any]]


FIGURES: dict[str, Figure] = {}


def register(name: str, units: Mapping[str, str] | str,
             measure: Callable[[], Any]) -> None:
    """Add (or replace) a benchmark. ``units`` a string: ``measure()`` returns the value of the
    single key ``name``; a mapping: ``measure()`` returns a dict with those keys."""
    if isinstance(units, str):
        single = measure
        units = {name: units}

        def measure() -> Mapping[str, Any]:
            return {name: single()}

    FIGURES[name] = Figure(name, dict(units), measure)


def optional(name: str, module: str, attribute: str, unit: str) -> None:
    """Register ``module.attribute()`` as figure ``name`` if the module can be imported when
    the benchmarks run (another package may not have landed yet: the figure is then null)."""

    def measure() -> Any:
        try:
            fn = getattr(importlib.import_module(module), attribute)
        except (ImportError, AttributeError) as exc:
            raise _MissingError(f"{module}.{attribute} not available ({exc})") from exc
        return fn()

    register(name, unit, measure)


class _MissingError(Exception):
    """A benchmark that is not there (yet)."""


# --- controller and desk ----------------------------------------------------------------------
def control_step_us(name: str, steps: int = 5000, repeats: int = 5, preset: str = "default",
                    settings: Mapping[str, Any] | None = None) -> dict[str, float]:
    """Cost of one controller step (us) along a realistic closed-loop state sequence; the first
    repeat warms up and is not counted. ``preset``/``settings`` choose the gains."""
    run = run_experiment(make_controller(name), DeskSetup(experiment=1, course="flat"))
    trace = run.trace
    states = [
        PlanarState(float(x), float(v), float(p), 0.0)
        for x, v, p in zip(trace.x_m[:steps], run.speed_m_s[:steps], trace.phi_rad[:steps],
                           strict=True)
    ]
    refs = [Reference(3.0 * k * 0.002, 3.0, 0.0) for k in range(len(states))]
    samples: list[float] = []
    clock = time.perf_counter_ns
    for r in range(repeats + 1):
        controller = make_controller(name, preset=preset, settings=settings)
        for state, ref in zip(states, refs, strict=True):
            t0 = clock()
            controller.step(state, ref, 0.002)
            if r:
                samples.append((clock() - t0) / 1000.0)
    arr = np.array(samples)
    return {"p50": round(float(np.percentile(arr, 50)), 2),
            "p99": round(float(np.percentile(arr, 99)), 2)}


def desk_speed_x_realtime(name: str, repeats: int = 3, preset: str = "default") -> float:
    """Simulated seconds per wall second of experiment 1 on the paper course at 500 Hz (ideal
    sensing: plant + controller in one process), median of ``repeats`` after one warm-up."""
    speeds = []
    for r in range(repeats + 1):
        t0 = time.perf_counter()
        run = run_experiment(make_controller(name, preset=preset),
                             DeskSetup(experiment=1, course="paper"))
        if r:
            speeds.append(float(run.trace.t_s[-1]) / (time.perf_counter() - t0))
    return round(statistics.median(speeds), 1)


def desk_noisy_speed_x_realtime(repeats: int = 3) -> dict[str, float]:
    """Simulated s per wall s of experiment 1 with noisy sensing (the emulated drives, IMU and
    RTK through the onboard estimator; 20 s), F-AIHSMC: median and min of ``repeats``."""
    speeds = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run = run_experiment(make_controller("fai-hsmc"),
                             DeskSetup(experiment=1, course="paper", sensors="noisy"))
        speeds.append(float(run.trace.t_s[-1]) / (time.perf_counter() - t0))
    return {"median": round(statistics.median(speeds), 1), "min": round(min(speeds), 1)}


FRACTIONAL_CASES: dict[str, tuple[str, dict[str, Any]]] = {
    "alpha1-default": ("default", {}),
    "derivative-cfe3": ("paper", {}),
    "d-alpha-cfe3": ("paper", {"second_layer": "d-alpha"}),
    "d-alpha-cfe3-preset-fractional": ("fractional", {}),
    "d-alpha-oustaloup-0.05": ("fractional", {"fractional": "oustaloup",
                                              "fractional_options": (("w_low_rad_s", 0.05),)}),
    "derivative-gl-2s": ("paper", {"fractional": "gl"}),
    "d-alpha-gl-2s": ("fractional", {"fractional": "gl", "fractional_options": ()}),
    "d-alpha-gl-20s": ("fractional", {"fractional": "gl",
                                      "fractional_options": (("memory_s", 20.0),)}),
}
"""F-AIHSMC configurations timed by ``fai_fractional_step_us`` (docs/fractional.md)."""


def fai_fractional_step_us() -> dict[str, Any]:
    """``control_step_us`` of F-AIHSMC per second layer and operator (3 x 2000 steps)."""
    return {case: control_step_us("fai-hsmc", 2000, 3, preset, settings)
            for case, (preset, settings) in FRACTIONAL_CASES.items()}


FAI_PRESETS = ("default", "paper-alpha1", "fractional", "paper", "paper-printed")
"""F-AIHSMC's presets timed by ``fai_preset_step_us``."""


def fai_preset_step_us() -> dict[str, Any]:
    """``control_step_us`` of F-AIHSMC per preset, the Python form (FAI_IMPL 0) and the
    compiled one (FAI_IMPL 1; the Python form where it is not supported), 3 x 2000 steps."""
    return {f"{preset} {impl}": control_step_us("fai-hsmc", 2000, 3, preset,
                                                 {"implementation": impl})
            for preset in FAI_PRESETS for impl in ("python", "compiled")}  # fmt: skip


def _desk_speeds() -> dict[str, float]:
    """``desk_speed_x_realtime`` per controller and for F-AIHSMC's fractional preset."""
    speeds = {name: desk_speed_x_realtime(name) for name in CONTROLLER_NAMES}
    speeds["fai-hsmc --preset fractional"] = desk_speed_x_realtime("fai-hsmc",
                                                                   preset="fractional")
    return speeds


def _per_controller(fn: Callable[[str], Any]) -> Callable[[], dict[str, Any]]:
    return lambda: {name: fn(name) for name in CONTROLLER_NAMES}


def _stack() -> dict[str, float]:
    """The full stack in processes, median of three runs of 10 vehicle seconds."""
    runs = [stack_bench.run(10.0) for _ in range(3)]
    med = {key: round(statistics.median(r[key] for r in runs), 2) for key in runs[0]}
    return {"lockstep_speed_x_realtime": med["lockstep_speed_x_realtime"],
            "stack_tick_compute_us_p50": med["tick_compute_us_p50"],
            "stack_tick_compute_us_p99": med["tick_compute_us_p99"]}


def _tick() -> dict[str, float]:
    figures = tick_bench.run()
    return {"tick_compute_us_p50": figures["p50"], "tick_compute_us_p99": figures["p99"]}


def _serve_alone() -> float:
    return float(lockstep_bench.lockstep()["sim_s_per_wall_s"])


register("control_step_us", "us per Controller.step (p50/p99), 5 x 5000 steps along a desk "
         "closed-loop state sequence, per controller, after a warm-up pass",
         _per_controller(control_step_us))
register("fai_fractional_step_us", "us per FaiHsmc.step (p50/p99) by second layer and "
         "operator (bench/run.py FRACTIONAL_CASES), 3 x 2000 steps after a warm-up",
         fai_fractional_step_us)
register("fai_preset_step_us", "us per FaiHsmc.step (p50/p99) per preset, Python form against "
         "compiled (bench/run.py FAI_PRESETS), 3 x 2000 steps after a warm-up",
         fai_preset_step_us)
register("desk_speed_x_realtime", "simulated s per wall s, in-process desk experiment 1 (paper "
         "course, 500 Hz, ideal sensing: plant + controller), per controller and F-AIHSMC's "
         "fractional preset, median of 3", _desk_speeds)
register("desk_noisy_speed_x_realtime", "simulated s per wall s, desk experiment 1 with noisy "
         "sensing (emulated devices + the onboard estimator, 20 s), F-AIHSMC, median/min of 3",
         desk_noisy_speed_x_realtime)
register("estimator_step_us", "us, PlanarEstimator predict + one encoder update (p50/p99, "
         "5000 steps of a robot at 3 m/s)", loop_bench.estimator_step_us)
register("tick_compute", {
    "tick_compute_us_p50": "us, the whole onboard tick Vehicle.tick (read the drivers, "
                           "estimate, modes, F-AIHSMC, write the torque frame, log row, "
                           "telemetry at its rate) in one process, GUIDED 3 m/s, 500 Hz; "
                           "median of 3 x 10 s (bench/tick_bench.py)",
    "tick_compute_us_p99": "us, as tick_compute_us_p50, 99th percentile",
}, _tick)
register("loop_500hz", "wall-clock loop (WallClock + ControlLoop) at 500 Hz for 10 s in a child "
         "process with SCHED_FIFO when granted (as onboard run with realtime = true; "
         "'scheduling' says); the tick is the whole vehicle tick plus the emulated robot's "
         "answer in the same thread; period p50/p99/max (us) over every tick, overruns (% of "
         "ticks starting > 1 period late), compute = the tick, vehicle_tick = its onboard part",
         lambda: loop_bench.wall_loop_process(500.0, 10.0))
register("loop_1khz", "as loop_500hz at 1 kHz for 10 s",
         lambda: loop_bench.wall_loop_process(1000.0, 10.0))
register("loop_1khz_normal_scheduling", "as loop_1khz without SCHED_FIFO (the machine's other "
         "load preempts the loop)", lambda: loop_bench.wall_loop_process(1000.0, 10.0,
                                                                          realtime=False))
register("stack", {
    "lockstep_speed_x_realtime": "vehicle s per wall s: serve --lockstep + onboard run + a "
                                 "pymavlink GCS (processes), GUIDED 3 m/s, median of 3 x 10 s",
    "stack_tick_compute_us_p50": "us, the onboard loop's compute per tick in that full stack "
                                 "(onboard log compute_us): includes the wait for the CPU "
                                 "while the simulator process runs on 2 cores",
    "stack_tick_compute_us_p99": "us, as stack_tick_compute_us_p50, 99th percentile",
}, _stack)
register("realtime_stack", {
    "realtime_runs_completed": "completed without a disarm / flown: serve --realtime + onboard "
                               "run (as deployed) + spherepilot-gcs run, experiment 1 "
                               "F-AIHSMC and experiment 2 HSMC (bench/realtime_check.py)",
    "realtime_late_per_1000": "encoder frames arriving over FS_ENC_LATE (10 ms) after the "
                              "previous one, per 1000, both runs",
    "realtime_period_p99_us": "us, the onboard loop's period p99 over the whole run (onboard "
                              "log mono_s), readers active in the loop thread; worse run",
    "realtime_period_max_us": "us, the longest period of the onboard loop (its own timer); "
                              "worse run",
}, realtime_check.bench)
register("reader_delay_ms", "ms from a child process's send to the stamp in this process, 500 "
         "Hz loop with a 0.6 ms Python tick and a thread working 1 ms at 20 Hz, SCHED_FIFO when "
         "granted (bench/gil_bench.py): thread = a reader thread (interpreter lock), poll = the "
         "loop reads in its wait; p50/p99/max per variant and switch interval",
         lambda: {f"{r['variant']}_{r['switch_us']}us": {k: r[k] for k in
                                                        ("delay_ms_p50", "delay_ms_p99",
                                                         "delay_ms_max")}
                  for r in (gil_bench.measure(v, s) for v, s in
                            (("thread", 0.005), ("thread", 0.001), ("poll", 0.001)))})
register("serve_lockstep_x_realtime", "simulated s per wall s of serve --lockstep driven by a "
         "client that only sends torque and waits for the encoder frame (no onboard work)",
         _serve_alone)
register("lockstep_hop_us", "us per lockstep period, p50/p90 (bench/lockstep_hops.py): "
         "serve_step_us = the simulator's work in one process (receive the torque frame, "
         "Simulation.step, pty writes, the wait until readable, encode the encoder frames); "
         "hop_trace = serve --lockstep + a client sending torque: period, inbound (torque "
         "sent -> the simulator's encoder frames encoded, by the wire's sender stamps), "
         "outbound (encoded -> received)", lockstep_hops.run)
register("can", {
    "can_rtt_us_p50": "us, virtual CAN round trip between two processes via the hub (4 hops)",
    "can_rtt_us_p99": "us, as can_rtt_us_p50, 99th percentile",
    "can_throughput_frames_per_s": "classic frames/s one way through the hub",
    "round_trips": "round trips measured (after 300 of warm-up)",
}, vcan_bench.run)
register("mavlink_msgs_per_s", "MAVLink messages/s the onboard endpoint sustains: send = "
         "telemetry built and sent (pack + UDP sendto), receive = GCS HEARTBEAT datagrams "
         "parsed and dispatched; medians of 3 x 2 s", mavlink_bench.run)
# tune_evals_per_min: bench/tune_bench.py (sim_bridge/tuning), null until it is importable
optional("tune_evals_per_min", "bench.tune_bench", "tune_evals_per_min",
         "cost evaluations per wall minute of spherepilot-sim tune with 2 worker processes: "
         "NAME a short tuning run, full_NAME surviving candidates, cpu_NAME from the workers' "
         "processor time (bench/tune_bench.py)")


# --- runner -------------------------------------------------------------------------------------
def _flat(prefix: str, value: Any) -> list[tuple[str, Any]]:
    if isinstance(value, Mapping):
        return [row for k, v in value.items() for row in _flat(f"{prefix}.{k}", v)]
    return [(prefix, value)]


def main(argv: list[str] | None = None) -> int:
    wanted = list(sys.argv[1:] if argv is None else argv) or list(FIGURES)
    unknown = [w for w in wanted if w not in FIGURES]
    if unknown:
        print(f"unknown figure(s) {', '.join(unknown)}; known: {', '.join(FIGURES)}")
        return 2
    previous: dict[str, Any] = {}
    if RESULTS_PATH.exists() and len(wanted) < len(FIGURES):
        previous = json.loads(RESULTS_PATH.read_text(encoding="utf-8"))
    results: dict[str, Any] = {k: v for k, v in previous.items()
                               if k not in ("machine", "units", "errors", "seconds")}
    units: dict[str, str] = {}
    errors: dict[str, str] = dict(previous.get("errors", {}))
    seconds: dict[str, float] = dict(previous.get("seconds", {}))
    for fig in FIGURES.values():
        units.update(fig.units)
    print(f"{'figure':<44} {'value':>12}  (units in results.json)")
    for name in wanted:
        fig = FIGURES[name]
        errors.pop(name, None)
        t0 = time.perf_counter()
        try:
            values = dict(fig.measure())
        except Exception as exc:  # noqa: BLE001 - one broken benchmark must not lose the rest
            values = dict.fromkeys(fig.units)
            errors[name] = f"{type(exc).__name__}: {exc}"
            if not isinstance(exc, _MissingError):
                traceback.print_exc()
        seconds[name] = round(time.perf_counter() - t0, 1)
        results.update(values)
        for key, value in values.items():
            for label, v in _flat(key, value):
                shown = f"{v:>12.1f}" if isinstance(v, float | int) else f"{v!s:>12}"
                print(f"{label:<44} {shown}")
        if name in errors:
            print(f"{name:<44} {'--':>12}  {errors[name]}")
    out = {"machine": {"python": platform.python_version(), "processor": platform.machine(),
                       "cpus": _cpus(), "load_avg_1min_at_end": _load()},
           "units": units, **results, "errors": errors, "seconds": seconds}
    RESULTS_PATH.write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {RESULTS_PATH}")
    return 0


def _cpus() -> int | None:
    import os

    return os.cpu_count()


def _load() -> float | None:
    try:
        return round(float(Path("/proc/loadavg").read_text().split()[0]), 2)
    except (OSError, ValueError, IndexError):
        return None


if __name__ == "__main__":
    sys.exit(main())
