"""At steady speed the pendulum leans by the balance angle (docs/paper.md s. 2 and s. 9)."""

from __future__ import annotations

import math
from statistics import mean

import pytest

from sim_bridge.plant import Course, Plant, PlantParams, Surface

LEAN_REL_TOL = 0.02
"""Relative tolerance on the steady lean (the speed loop has settled to ~1e-4 m/s^2)."""

FOAM_FLOOR = Course("foam floor", (Surface("foam", ((-1.0e6, 0.0), (1.0e6, 0.0))),), ())


@pytest.mark.parametrize(
    ("course", "speed_m_s", "delta_m", "lean_deg"),
    [
        (Course.flat(), 4.0, 0.0015, 1.8),
        (Course.flat(), 2.0, 0.0015, 1.2),
        (FOAM_FLOOR, 1.0, 0.010, 6.8),
    ],
    ids=["hard 4 m/s", "hard 2 m/s", "foam 1 m/s"],
)
def test_steady_lean_is_the_balance_angle(
    drive, course: Course, speed_m_s: float, delta_m: float, lean_deg: float
) -> None:
    # given: the robot rolling at the target speed on a level floor
    params = PlantParams()
    plant = Plant(params, course)
    plant.reset(xd_m_s=speed_m_s, phi_rad=params.balance_lean_rad(speed_m_s, delta_m))
    # when: a speed PI + lean PD holds the speed for 12 s
    states = drive(plant, speed_m_s, 12.0)
    tail = [s for s in states if s.time_s > 10.0]
    # then: the speed has settled and the lean is asin((delta M g + R F_drag) / (m3 g L))
    speed = mean(s.xd_m_s for s in tail)
    assert speed == pytest.approx(speed_m_s, abs=0.01)
    lean = mean(s.phi_rad for s in tail)
    expected = params.balance_lean_rad(speed, delta_m)
    assert lean == pytest.approx(expected, rel=LEAN_REL_TOL)
    assert math.degrees(expected) == pytest.approx(lean_deg, abs=0.1)


def test_joint_friction_changes_torque_not_lean(drive) -> None:
    # given: two robots differing only in joint friction
    from dataclasses import replace

    leans = []
    torques = []
    for zeta in (0.0, 0.05):
        params = replace(PlantParams(), joint_viscous_nm_s_rad=zeta)
        plant = Plant(params)
        plant.reset(xd_m_s=3.0, phi_rad=params.balance_lean_rad(3.0))
        tail = [s for s in drive(plant, 3.0, 12.0) if s.time_s > 10.0]
        leans.append(mean(s.phi_rad for s in tail))
        torques.append(mean(s.motor_torque_nm for s in tail))
    # then: same lean, torque larger by zeta * (thetad + phid) = 0.05 * 15 rad/s
    assert leans[1] == pytest.approx(leans[0], rel=LEAN_REL_TOL)
    assert torques[1] - torques[0] == pytest.approx(0.05 * 3.0 / 0.2, rel=0.05)
