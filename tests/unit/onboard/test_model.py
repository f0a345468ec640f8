"""The nominal model (eq. 1-13, corrected) against independently derived values."""

from __future__ import annotations

import math

import pytest

from onboard.model import BYQ_GS, GRAVITY_M_S2, NominalModel


def test_given_rest_when_mass_matrix_then_matches_hand_values() -> None:
    m11, m12, m21, m22 = NominalModel().mass_matrix(0.0)
    assert m11 == pytest.approx(2.215, abs=1e-3)
    assert m12 == pytest.approx(6.9 * 0.2 * 0.124)
    assert m21 == pytest.approx(6.9 * 0.124)
    assert m22 == pytest.approx(0.134, abs=1e-3)


def test_given_rest_when_dynamics_then_input_gains_are_non_minimum_phase() -> None:
    dyn = NominalModel(with_friction=False).dynamics(0.0, 0.0, 0.0)
    assert dyn.g1_m_s2_per_nm == pytest.approx(-0.246, abs=1e-3)
    assert dyn.g2_rad_s2_per_nm == pytest.approx(9.04, rel=2e-3)
    assert dyn.f1_m_s2 == 0.0 and dyn.f2_rad_s2 == 0.0


def test_given_phi_when_g1_then_it_crosses_zero_near_38_deg() -> None:
    model = NominalModel(with_friction=False)
    g1 = [model.dynamics(0.0, math.radians(a), 0.0).g1_m_s2_per_nm for a in (38.0, 39.0)]
    assert g1[0] < 0.0 < g1[1]


def test_given_gravity_factor_when_nonlinear_terms_then_row_two_scales() -> None:
    printed = NominalModel(gravity_factor=2.0).nonlinear_terms(0.3, 0.0)[1]
    correct = NominalModel().nonlinear_terms(0.3, 0.0)[1]
    assert printed == pytest.approx(2.0 * correct)
    assert correct == pytest.approx(6.9 * GRAVITY_M_S2 * 0.124 * math.sin(0.3))


@pytest.mark.parametrize("speed_m_s", [1.0, 3.0, 4.0, 8.0])
def test_given_steady_speed_when_balance_torque_applied_then_no_acceleration(
    speed_m_s: float,
) -> None:
    """At the balance angle, the torque holding the pendulum there keeps the robot steady."""
    model = NominalModel(sign_width_m_s=1e-6)
    phi = model.balance_angle_rad(speed_m_s)
    m3gl_nm = BYQ_GS.pendulum_mass_kg * GRAVITY_M_S2 * BYQ_GS.arm_m
    tau = m3gl_nm * math.sin(phi) - model.joint_friction_nm(speed_m_s, 0.0)
    dyn = model.dynamics(speed_m_s, phi, 0.0)
    assert dyn.f1_m_s2 + dyn.g1_m_s2_per_nm * tau == pytest.approx(0.0, abs=1e-9)
    assert dyn.f2_rad_s2 + dyn.g2_rad_s2_per_nm * tau == pytest.approx(0.0, abs=1e-9)


def test_given_4_m_s_when_balance_angle_then_about_1_8_deg_with_drag() -> None:
    model = NominalModel()
    assert math.degrees(model.balance_angle_rad(4.0)) == pytest.approx(1.8, abs=0.05)
    without_drag = model.balance_angle_rad(4.0, include_drag=False)
    expected = math.asin(
        BYQ_GS.rolling_resistance_m * BYQ_GS.total_mass_kg / (BYQ_GS.pendulum_mass_kg * 0.124)
    )
    assert without_drag == pytest.approx(expected, rel=1e-6)
    assert model.balance_angle_rad(-4.0) == pytest.approx(-model.balance_angle_rad(4.0))


def test_given_motion_when_compensation_torque_then_opposes_motion() -> None:
    model = NominalModel()
    assert model.compensation_torque_nm(3.0, 0.0, 0.0) < 0.0
    assert model.compensation_torque_nm(-3.0, 0.0, 0.0) > 0.0
