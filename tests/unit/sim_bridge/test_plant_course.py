"""The paper course (D1 ramp, D2 sponge, D3 wedge and drop) survived at 4 m/s."""

from __future__ import annotations

import math

import pytest

from sim_bridge.plant import Course, Plant, PlantParams, PlantState


def _airborne(states: list[PlantState], course: Course, dt_s: float) -> tuple[float, float]:
    """Longest airborne interval (s) and highest clearance above the terrain top (m)."""
    longest = run = 0
    height = 0.0
    r = PlantParams().radius_m
    for s in states:
        if s.in_contact:
            run = 0
            continue
        run += 1
        longest = max(longest, run)
        height = max(height, s.z_m - r - course.height_m(s.x_m))
    return longest * dt_s, height


@pytest.mark.parametrize("height_scale", [1.0, 0.5, 1.5])
def test_paper_course_is_survived_at_4_m_s(drive, height_scale: float) -> None:
    # given: the paper course, the robot rolling at 4 m/s ahead of D1
    course = Course.paper(height_scale)
    plant = Plant(course=course)
    plant.reset(x_m=40.0, xd_m_s=4.0)
    # when: a simple speed controller drives on
    states = drive(plant, 4.0, 8.0, stop_x_m=56.0)
    # then: finite everywhere, past 55 m, pendulum never beyond 90 deg, and it flew somewhere
    assert all(math.isfinite(s.x_m + s.z_m + s.phi_rad + s.theta_rad) for s in states)
    assert states[-1].x_m > 55.0
    assert max(abs(s.phi_rad) for s in states) < math.radians(90.0)
    air_s, air_m = _airborne(states, course, 0.002)
    assert air_s > 0.02
    assert 0.0 < air_m < 0.5
    assert all(s.z_m > 0.15 for s in states)  # never sank through the floor


def test_full_run_from_rest_at_one_millisecond(drive) -> None:
    # given: the experiment's start (rest at x = 0) stepped at 1 kHz
    course = Course.paper()
    plant = Plant(course=course)
    plant.reset()
    # when: 4 m/s demanded for 20 s
    states = drive(plant, 4.0, 20.0, dt_s=0.001, stop_x_m=56.0)
    # then: it crosses all three disturbances
    assert states[-1].x_m > 55.0
    assert max(abs(s.phi_rad) for s in states) < math.radians(90.0)
    assert _airborne(states, course, 0.001)[0] > 0.02


def test_torque_noise_does_not_blow_up() -> None:
    # given: bang-bang torque (the worst a controller can do) across the ramp at speed
    course = Course.paper()
    plant = Plant(course=course)
    plant.reset(x_m=44.0, xd_m_s=4.0)
    # when
    s = plant.state
    for i in range(2000):
        s = plant.step(8.0 if (i // 7) % 2 else -8.0, 0.002)
        assert math.isfinite(s.x_m + s.z_m + s.phi_rad)
    # then: still a rigid sphere above the floor
    assert 0.15 < s.z_m < 1.0
