"""Rest, the non-minimum-phase torque response, and the motor's limit and lag."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from sim_bridge.plant import Course, Plant, PlantParams


def _rest_xdd_per_nm(p: PlantParams) -> float:
    """``g1 = (M22 - M12) / det`` of the flat-ground 2-DOF model at rest (docs/paper.md s. 3)."""
    m11 = p.total_mass_kg * p.radius_m + p.i1_kg_m2 / p.radius_m
    m12 = p.m3_kg * p.radius_m * p.arm_m
    m21 = p.m3_kg * p.arm_m
    m22 = p.m3_kg * p.arm_m**2 + p.i2_kg_m2 + p.i3_kg_m2
    return (m22 - m12) / (m11 * m22 - m12 * m21)


@pytest.mark.parametrize("x_m", [0.0, 48.0], ids=["hard floor", "on the sponge"])
def test_robot_at_rest_stays_at_rest(x_m: float) -> None:
    # given: the robot placed at rest on the paper course
    plant = Plant(course=Course.paper())
    s0 = plant.reset(x_m=x_m)
    # when: 5 s with zero torque
    for _ in range(2500):
        s = plant.step(0.0, 0.002)
    # then: it has not moved (static equilibrium of the contact)
    assert s.in_contact
    assert abs(s.x_m - s0.x_m) < 1e-6
    assert abs(s.z_m - s0.z_m) < 1e-6
    assert abs(s.phi_rad) < 1e-6
    assert s.normal_force_n == pytest.approx(plant.params.total_mass_kg * 9.81, rel=1e-4)


def test_sinkage_on_the_sponge_follows_the_foam_stiffness() -> None:
    # given / when: resting on the sponge (top at 30 mm)
    p = PlantParams()
    s = Plant(p, Course.paper()).reset(x_m=48.0)
    # then: sunk by M g / k_foam
    sink = 0.030 + p.radius_m - s.z_m
    assert sink == pytest.approx(p.total_mass_kg * p.gravity_m_s2 / p.foam.stiffness_n_m, rel=1e-6)


def test_torque_step_first_rolls_backwards() -> None:
    # given: the robot at rest, an ideal (lag-free) motor, no rolling resistance (it would
    # oppose the first millimetres of roll through its regularisation near zero speed)
    p = replace(PlantParams(), motor_time_constant_s=0.0, rolling_resistance=False)
    plant = Plant(p)
    plant.reset()
    expected = _rest_xdd_per_nm(p)
    assert expected == pytest.approx(-0.246, abs=0.002)
    # when: +1 N m for 10 ms
    for _ in range(10):
        s = plant.step(1.0, 0.001)
    # then: the shell accelerated backwards at ~-0.246 m/s^2 per N m (non-minimum phase) ...
    assert s.xd_m_s / s.time_s == pytest.approx(expected, rel=0.02)
    assert s.x_m < 0.0
    # ... and only later forwards, once the pendulum leans
    for _ in range(1000):
        s = plant.step(1.0, 0.001)
    assert s.xd_m_s > 0.1


def test_torque_is_limited() -> None:
    # given
    plant = Plant()
    plant.reset()
    # when: an absurd command for 20 ms
    for _ in range(10):
        s = plant.step(100.0, 0.002)
    # then: the applied torque sits at the limit
    lim = plant.params.torque_limit_nm
    assert s.motor_torque_nm == pytest.approx(lim, abs=1e-6)
    assert max(abs(plant.step(100.0, 0.002).motor_torque_nm) for _ in range(10)) <= lim
    for _ in range(10):
        s = plant.step(-100.0, 0.002)
    assert s.motor_torque_nm == pytest.approx(-lim, abs=1e-6)


@pytest.mark.parametrize("dt_s", [0.001, 0.002])
def test_torque_lags_by_the_current_loop_time_constant(dt_s: float) -> None:
    # given: a motor with a 1 ms current loop
    plant = Plant()
    plant.reset()
    tm = plant.params.motor_time_constant_s
    # when: a 2 N m step held for one step
    s = plant.step(2.0, dt_s)
    # then: first-order response 2 (1 - exp(-t / T))
    assert s.motor_torque_nm == pytest.approx(2.0 * (1.0 - math.exp(-dt_s / tm)), rel=1e-9)


def test_motor_switch_off_applies_no_torque() -> None:
    # given / when
    plant = Plant(replace(PlantParams(), motor=False))
    plant.reset()
    s = plant.step(5.0, 0.002)
    # then
    assert s.motor_torque_nm == 0.0


def test_nan_command_is_refused() -> None:
    plant = Plant()
    plant.reset()
    with pytest.raises(ValueError, match="NaN"):
        plant.step(math.nan, 0.002)
    assert plant.step(math.inf, 0.002).motor_torque_nm > 0.0
