"""Energy bookkeeping of the plant: with every loss and the motor off, T + V is conserved."""

from __future__ import annotations

import math
from statistics import mean

import pytest

from sim_bridge.plant import Plant, PlantParams

BAND_REL = 0.005
"""Allowed max |E(t) - E(0)|, relative to the energy of motion E(0) - E_rest (symplectic Euler
keeps a bounded O(h) band: measured 0.05-0.27 % at h = 0.5 ms)."""
DRIFT_REL = 0.001
"""Allowed change of the mean energy from the first to the last second (measured <= 0.02 %)."""


def _run(xd_m_s: float, phi_deg: float, seconds: float, dt_s: float) -> tuple[float, float, bool]:
    """Relative energy band and drift of a lossless free run, and whether it stayed grounded."""
    params = PlantParams().lossless()
    e_rest = Plant(params).energy_j()
    plant = Plant(params)
    plant.reset(xd_m_s=xd_m_s, phi_rad=math.radians(phi_deg))
    e0 = plant.energy_j()
    energies = []
    grounded = True
    for _ in range(round(seconds / dt_s)):
        grounded &= plant.step(0.0, dt_s).in_contact
        energies.append(plant.energy_j())
    motion = e0 - e_rest
    band = max(abs(e - e0) for e in energies) / motion
    n = round(1.0 / dt_s)
    drift = abs(mean(energies[-n:]) - mean(energies[:n])) / motion
    return band, drift, grounded


@pytest.mark.parametrize(
    ("xd_m_s", "phi_deg", "dt_s"),
    [(1.0, 30.0, 0.002), (0.0, 45.0, 0.002), (0.0, 45.0, 0.001), (2.0, 60.0, 0.002)],
    ids=["roll 1 m/s swing 30 deg", "swing 45 deg", "swing 45 deg at 1 kHz", "roll+swing 60"],
)
def test_lossless_motion_conserves_energy(xd_m_s: float, phi_deg: float, dt_s: float) -> None:
    # given: a lossless robot on flat ground, pendulum released at phi_deg while rolling
    # when: 10 s of free motion (rolling without slip needs contact friction, which stays on)
    band, drift, grounded = _run(xd_m_s, phi_deg, 10.0, dt_s)
    # then: kinetic + gravity + contact-spring energy stays in a tight band, without drift
    assert grounded
    assert band < BAND_REL
    assert drift < DRIFT_REL


def test_pure_rolling_keeps_speed_when_lossless() -> None:
    # given: rolling at 2 m/s, pendulum hanging, no losses
    plant = Plant(PlantParams().lossless())
    plant.reset(xd_m_s=2.0)
    # when
    for _ in range(1000):
        s = plant.step(0.0, 0.002)
    # then: it rolls on at the same speed without slipping, x = R theta
    assert abs(s.xd_m_s - 2.0) < 1e-6
    assert abs(s.x_m - 4.0) < 1e-6
    assert abs(s.x_m - plant.params.radius_m * s.theta_rad) < 1e-6


def test_losses_only_remove_energy() -> None:
    # given: the default (lossy) robot swinging and rolling, motor idle
    plant = Plant()
    plant.reset(xd_m_s=1.0, phi_rad=math.radians(30.0))
    e0 = plant.energy_j()
    # when
    for _ in range(2500):
        plant.step(0.0, 0.002)
    # then: energy went down by a clear margin (rolling resistance, drag, joint friction)
    assert plant.energy_j() < e0 - 0.1
