"""Desk experiments: a controller wired to the simulated plant in-process (no sockets, no clocks).

The composition root for in-process runs: the plant and course of :mod:`sim_bridge.plant`, a
controller of :mod:`onboard.control`, and the indicators of :mod:`ground.analysis.metrics`.
Sensors are ideal here (the controller sees the true planar state).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ground.analysis.metrics import EXPERIMENTS, Band, Trace, indicators
from onboard.control.base import Controller
from onboard.model import NominalModel
from onboard.msgs import PlanarState, Reference
from sim_bridge.plant import Course, Plant, PlantParams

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


def run_experiment(controller: Controller, setup: DeskSetup | None = None) -> DeskRun:
    """Run experiment ``setup.experiment`` (``x_d = v t`` from rest) and compute its indicators.

    The pendulum reference for the indicators is the nominal balance angle at the reference speed
    (corrected eq. 13 with drag), the same for every controller. A robot whose pendulum passes
    150 deg is declared lost and the run stops there (reported as not converged)."""
    setup = setup or DeskSetup()
    exp = EXPERIMENTS[setup.experiment]
    course = Course.named(setup.course, setup.height_scale)
    plant = Plant(setup.plant_params, course)
    state = plant.reset()
    controller.reset()
    dt_s = 1.0 / setup.rate_hz
    n = int(round(exp.duration_s * setup.rate_hz))
    speed = exp.speed_mps
    phi_ref = NominalModel().balance_angle_rad(speed)
    t = np.zeros(n)
    x = np.zeros(n)
    xd = np.zeros(n)
    phi = np.zeros(n)
    torque = np.zeros(n)
    diag_rows: list[dict[str, float]] = []
    lost = False
    started = time.perf_counter()
    count = n
    for k in range(n):
        time_s = k * dt_s
        planar = PlanarState(state.x_m, state.xd_m_s, state.phi_rad, state.phid_rad_s)
        tau, diag = controller.step(planar, Reference(speed * time_s, speed, 0.0), dt_s)
        t[k], x[k], xd[k], phi[k], torque[k] = time_s, state.x_m, state.xd_m_s, state.phi_rad, tau
        diag_rows.append(diag)
        if not math.isfinite(state.phi_rad) or abs(state.phi_rad) > LOST_PHI_RAD:
            lost, count = True, k + 1
            break
        state = plant.step(tau, dt_s)
    wall_s = time.perf_counter() - started
    t, x, xd, phi, torque = t[:count], x[:count], xd[:count], phi[:count], torque[:count]
    trace = Trace(
        t_s=t,
        x_m=x,
        x_ref_m=speed * t,
        phi_rad=phi,
        phi_ref_rad=np.full(count, phi_ref),
        torque_nm=torque,
    )
    features = {f.name: f.start_x_m for f in course.features}
    reached = {name: _first_time_at(t, x, start_m) for name, start_m in features.items()}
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
        },
    )
    if lost:
        report["converged"] = False
    return DeskRun(trace, xd, _columns(diag_rows), report, lost)


def _first_time_at(t_s: np.ndarray, x_m: np.ndarray, position_m: float) -> float | None:
    """First sample time at which ``x`` reaches ``position_m`` (None if never)."""
    hits = np.flatnonzero(x_m >= position_m)
    return float(t_s[hits[0]]) if hits.size else None


def _columns(rows: list[dict[str, float]]) -> dict[str, np.ndarray]:
    """Diagnostics rows as one array per key (keys missing in a row read as NaN)."""
    keys = sorted({key for row in rows for key in row})
    return {key: np.array([row.get(key, math.nan) for row in rows]) for key in keys}
