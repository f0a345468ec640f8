"""Desk experiments: a controller wired to the simulated robot in-process (no sockets, no
clocks).

The composition root for in-process runs: a rig of :mod:`sim_bridge.desk.rigs` (the plant with
ideal sensing, or the emulated robot seen through the onboard Kalman filter), a controller of
:mod:`onboard.control`, and the indicators of :mod:`paper.indicators`, always computed on
the TRUE motion; a noisy run also reports its estimate against the truth
(:mod:`sim_bridge.desk.estimation_error`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from onboard.control.base import Controller
from onboard.model import NominalModel
from onboard.msgs import Reference
from paper.course import PAPER_FEATURES
from paper.experiments import EXPERIMENTS, Experiment
from paper.indicators import Band, Trace, indicators, reach_time_s
from sim_bridge.desk.estimation_error import EstimationErrorLog
from sim_bridge.desk.rigs import IdealRig, Rig, SensedRig
from sim_bridge.plant import Course, PlantParams
from sim_bridge.service.simulation import SimConfig

LOST_PHI_RAD = math.radians(150.0)


@dataclass(frozen=True, slots=True)
class DeskRun:
    """What one desk experiment produced: the time series and the indicator report."""

    trace: Trace
    speed_m_s: np.ndarray
    diagnostics: dict[str, np.ndarray]
    report: dict[str, object]
    lost: bool


@dataclass(frozen=True, slots=True)
class DeskSetup:
    """Everything but the controller: experiment number, course, rate and convergence band."""

    experiment: int = 1
    course: str = "paper"
    rate_hz: float = 500.0
    band: Band = field(default_factory=Band)
    plant_params: PlantParams = field(default_factory=PlantParams)
    height_scale: float = 1.0
    sensors: str = "ideal"
    """"ideal" (true state) or "noisy" (emulated devices + the onboard estimator)."""
    seed: int = 0
    """Seeds the emulated sensors' noise (noisy sensing only)."""
    speed_m_s: float | None = None
    """None: the paper's experiment ``experiment``; else ``x_d = speed_m_s t`` over the same
    20 s (see :func:`experiment_at_speed`)."""


PAPER_D1_X_M = PAPER_FEATURES["D1"]
"""Where the paper's first disturbance (D1) starts: stage 1 of a speed sweep ends there."""
LONGEST_STAGE1_S = 12.0
"""The paper's longest stage 1 (experiment 2)."""


def experiment_at_speed(speed_m_s: float) -> Experiment:
    """The desk experiment at reference speed ``speed_m_s`` (m/s, > 0).

    A paper speed (3, 3.5, 4 m/s) gives the paper's experiment. Any other speed gives experiment
    number 0 whose stage 1 ends when the reference reaches D1 (45 m / v, as experiment 3's
    11.25 s), but no later than 12 s (experiment 2's value): 12 s below 3.75 m/s, 9 s at
    5 m/s, 5.6 s at 8 m/s."""
    if not (math.isfinite(speed_m_s) and speed_m_s > 0.0):
        raise ValueError(f"the reference speed must be > 0 m/s, got {speed_m_s}")
    for exp in EXPERIMENTS.values():
        if math.isclose(exp.speed_mps, speed_m_s):
            return exp
    return Experiment(0, float(speed_m_s), min(LONGEST_STAGE1_S, PAPER_D1_X_M / speed_m_s))


def desk_experiment(setup: DeskSetup) -> Experiment:
    """The experiment ``setup`` runs: the paper's ``setup.experiment`` or one at a speed."""
    if setup.speed_m_s is None:
        return EXPERIMENTS[setup.experiment]
    return experiment_at_speed(setup.speed_m_s)


def make_rig(setup: DeskSetup, course: Course) -> Rig:
    """The rig for ``setup.sensors``."""
    if setup.sensors == "ideal":
        return IdealRig(setup.plant_params, course)
    if setup.sensors == "noisy":
        config = SimConfig(rate_hz=setup.rate_hz, course=setup.course, seed=setup.seed,
                           plant=setup.plant_params, course_height_scale=setup.height_scale)
        return SensedRig(config)
    raise ValueError(f"unknown sensors {setup.sensors!r}: choose 'ideal' or 'noisy'")


def run_experiment(controller: Controller, setup: DeskSetup | None = None) -> DeskRun:
    """Run experiment ``setup.experiment`` (``x_d = v t`` from rest; ``setup.speed_m_s`` for
    another speed) and compute its indicators.

    The pendulum reference for the indicators is the nominal balance angle at the reference speed
    (corrected eq. 13 with drag), the same for every controller. A robot whose pendulum passes
    150 deg is declared lost and the run stops there (reported as not converged)."""
    setup = setup or DeskSetup()
    exp = desk_experiment(setup)
    course = Course.named(setup.course, setup.height_scale)
    rig = make_rig(setup, course)
    controller.reset()
    dt_s = 1.0 / setup.rate_hz
    n = int(round(exp.duration_s * setup.rate_hz))
    speed = exp.speed_mps
    phi_ref = NominalModel().balance_angle_rad(speed)
    x0_m = rig.observe().x_m
    samples: list[tuple[float, float, float, float, float]] = []  # arrays at the end: a list
    diag_rows: list[dict[str, float]] = []  # append per step is cheaper than five array stores
    lost = False
    started = time.perf_counter()
    count = n
    estimator = rig.estimator if isinstance(rig, SensedRig) else None
    errors = EstimationErrorLog() if estimator is not None else None
    for k in range(n):
        time_s = k * dt_s
        reference = Reference(x0_m + speed * time_s, speed, 0.0)
        tau, diag = controller.step(rig.observe(), reference, dt_s)
        state = rig.truth()
        if estimator is not None and errors is not None:
            errors.record(estimator.estimate(), state)
        samples.append((time_s, state.x_m, state.xd_m_s, state.phi_rad, tau))
        diag_rows.append(diag)
        if not math.isfinite(state.phi_rad) or abs(state.phi_rad) > LOST_PHI_RAD:
            lost, count = True, k + 1
            break
        rig.apply(tau, dt_s)
    wall_s = time.perf_counter() - started
    table = np.array(samples, dtype=float).reshape(-1, 5)
    t, x, xd, phi, torque = (table[:, i].copy() for i in range(5))
    t, x, xd, phi, torque = t[:count], x[:count], xd[:count], phi[:count], torque[:count]
    trace = Trace(
        t_s=t,
        x_m=x,
        x_ref_m=x0_m + speed * t,
        phi_rad=phi,
        phi_ref_rad=np.full(count, phi_ref),
        torque_nm=torque,
    )
    features = {f.name: f.start_x_m for f in course.features}
    reached = {name: reach_time_s(t, x, start_m) for name, start_m in features.items()}
    report = indicators(
        trace,
        exp,
        features=features,
        band=setup.band,
        controller=controller.name,
        source="desk",
        extra={
            "wall_s": round(wall_s, 3),
            "course": setup.course,
            "rate_hz": setup.rate_hz,
            "lost": lost,
            "feature_reached_s": reached,
            "sensors": setup.sensors,
        },
    )
    if lost:
        report["converged"] = False
    if errors is not None:
        report["estimation_error"] = errors.summary()
    return DeskRun(trace, xd, _columns(diag_rows), report, lost)


def _columns(rows: list[dict[str, float]]) -> dict[str, np.ndarray]:
    """Diagnostics rows as one array per key (keys missing in a row read as NaN)."""
    keys = sorted({key for row in rows for key in row})
    return {key: np.array([row.get(key, math.nan) for row in rows]) for key in keys}
