"""Shared helpers for the plant tests: a deliberately simple speed controller.

The controller is written here, independent of ``onboard``: a speed PI gives an acceleration
demand, which becomes a lean reference through the steady-lean relation
``sin(phi_ref) = (a (M R + I1/R) + delta M g + R k_D v|v|) / (m3 g L)``, and a lean PD (with
gravity feed-forward ``m3 g L sin(phi_ref)``) gives the motor torque.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import pytest

from sim_bridge.plant import Plant, PlantParams, PlantState


@dataclass
class SpeedLeanController:
    """Speed PI -> lean reference -> lean PD; torque in N m."""

    params: PlantParams
    speed_ref_m_s: float
    kv_1_s: float = 2.0
    ki_1_s2: float = 1.0
    kp_nm_rad: float = 40.0
    kd_nm_s_rad: float = 4.0
    integral_limit_m_s: float = 5.0
    _integral_m_s: float = 0.0

    def __call__(self, s: PlantState, dt_s: float) -> float:
        p = self.params
        m3gl = p.m3_kg * p.gravity_m_s2 * p.arm_m
        m11 = p.total_mass_kg * p.radius_m + p.i1_kg_m2 / p.radius_m
        ev = self.speed_ref_m_s - s.xd_m_s
        lim = self.integral_limit_m_s
        self._integral_m_s = max(-lim, min(lim, self._integral_m_s + ev * dt_s))
        accel = self.kv_1_s * ev + self.ki_1_s2 * self._integral_m_s
        resist = (
            p.hard_floor.rolling_resistance_m * p.total_mass_kg * p.gravity_m_s2
            + p.radius_m * p.drag_coeff_kg_m * s.xd_m_s * abs(s.xd_m_s)
        )
        sin_ref = max(-0.8, min(0.8, (accel * m11 + resist) / m3gl))
        phi_ref = math.asin(sin_ref)
        lean_err = phi_ref - s.phi_rad
        return m3gl * sin_ref + self.kp_nm_rad * lean_err - self.kd_nm_s_rad * s.phid_rad_s


Drive = Callable[..., list[PlantState]]


@pytest.fixture
def drive() -> Drive:
    """``drive(plant, speed_ref_m_s, duration_s, dt_s=0.002, stop_x_m=inf) -> states``."""

    def run(
        plant: Plant,
        speed_ref_m_s: float,
        duration_s: float,
        dt_s: float = 0.002,
        stop_x_m: float = math.inf,
    ) -> list[PlantState]:
        ctl = SpeedLeanController(plant.params, speed_ref_m_s)
        s = plant.state
        out = []
        for _ in range(round(duration_s / dt_s)):
            s = plant.step(ctl(s, dt_s), dt_s)
            out.append(s)
            if s.x_m > stop_x_m:
                break
        return out

    return run
