"""The compiled plant kernel reproduces the Python reference bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_bridge.plant import Course, Plant, PlantParams, kernel


def _trajectory(jit: bool, monkeypatch: pytest.MonkeyPatch, course: str, steps: int) -> np.ndarray:
    monkeypatch.setenv("SPHEREPILOT_JIT", "1" if jit else "0")
    plant = Plant(PlantParams(), Course.named(course))
    plant.reset()
    rows = []
    for k in range(steps):
        tau = 3.0 * math.sin(0.003 * k) + (2.0 if k % 700 < 300 else -1.0)
        s = plant.step(tau, 0.002)
        rows.append((s.x_m, s.xd_m_s, s.z_m, s.zd_m_s, s.theta_rad, s.thetad_rad_s, s.phi_rad,
                     s.phid_rad_s, s.motor_torque_nm, s.normal_force_n))
    assert (plant._dyn._kernel is not None) == jit
    return np.array(rows)


@pytest.mark.skipif(not kernel.enabled(), reason="numba not installed")
@pytest.mark.parametrize(("course", "steps"), [("paper", 15000), ("flat", 2000)])
def test_given_a_torque_profile_then_kernel_and_python_agree_exactly(
    monkeypatch: pytest.MonkeyPatch, course: str, steps: int
) -> None:
    # given the same plant and torque profile (30 s over the paper course: ramps, foam, a drop
    # with airborne steps), when stepped by the Python reference and by the kernel
    python = _trajectory(False, monkeypatch, course, steps)
    compiled = _trajectory(True, monkeypatch, course, steps)
    # then every state value is identical
    assert np.array_equal(python, compiled)
    if course == "paper":
        assert np.any(python[:, 9] == 0.0)  # the run did leave the ground


@pytest.mark.skipif(not kernel.enabled(), reason="numba not installed")
def test_given_a_reset_then_the_friction_memory_is_cleared_in_the_kernel(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv("SPHEREPILOT_JIT", "1")
    plant = Plant(PlantParams(), Course.named("flat"))
    first = [plant.step(2.0, 0.002).x_m for _ in range(200)]
    plant.reset()
    again = [plant.step(2.0, 0.002).x_m for _ in range(200)]
    assert first == again
