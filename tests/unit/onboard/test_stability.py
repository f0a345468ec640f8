"""The linearised closed loop (onboard/control/stability.py) of the baseline controllers."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from onboard.control import ahsmc, hsmc, pid
from onboard.control.stability import damping_ratios, linearise, settling_time_s
from onboard.model import NominalModel, RobotParams

SPEEDS = (3.0, 3.5, 4.0)
# sponge-like rolling resistance and a lighter, more inertial pendulum than the controller assumes
MISMATCHED = NominalModel(
    RobotParams(rolling_resistance_m=0.005, pendulum_mass_kg=6.5, pendulum_inertia_kg_m2=0.025,
                shell_inertia_kg_m2=0.05)
)


@pytest.mark.parametrize("speed", SPEEDS)
@pytest.mark.parametrize("factory", [hsmc.Hsmc, ahsmc.Ahsmc, pid.Pid])
def test_default_closed_loop_is_stable_and_damped(factory: type, speed: float) -> None:
    # given the default gains; when linearised about x_d = v t
    lin = linearise(factory(), speed)
    # then every mode decays, none faster than 0.5 /s is lacking, and damping is at least 0.6
    assert lin.stable
    assert lin.slowest_rate_1_s > 0.5
    assert lin.min_damping > 0.6
    # and steady motion is tracked with no offset on the nominal model
    assert np.allclose(lin.equilibrium[:4], 0.0, atol=1e-9)


@pytest.mark.parametrize("eta_hat", [0.0, 5.0, ahsmc.PRESETS["default"].eta_max_rad_s2])
def test_ahsmc_is_stable_over_its_whole_projection_interval(eta_hat: float) -> None:
    ctrl = ahsmc.Ahsmc()
    ctrl.reset(eta_hat_rad_s2=eta_hat)
    for speed in SPEEDS:
        lin = linearise(ctrl, speed)
        assert lin.stable and lin.min_damping > 0.6


def test_hsmc_splits_into_reaching_pole_and_sliding_dynamics() -> None:
    # with the exact model inverse, S' = -(k + eta/Phi) S: one pole set by k, three by the surfaces
    g = hsmc.PRESETS["default"]
    lin_a = linearise(hsmc.Hsmc(g), 4.0)
    lin_b = linearise(hsmc.Hsmc(replace(g, k_per_s=7.0)), 4.0)
    reach_a = -(g.k_per_s + g.eta_rad_s2 / g.layer_rad_s)
    assert np.min(np.abs(lin_a.eigenvalues - reach_a)) < 1e-5
    assert np.min(np.abs(lin_b.eigenvalues - (reach_a - 5.0))) < 1e-5
    slide_a = np.sort_complex(lin_a.eigenvalues[np.abs(lin_a.eigenvalues - reach_a) > 1e-5])
    slide_b = np.sort_complex(lin_b.eigenvalues[np.abs(lin_b.eigenvalues - reach_a + 5.0) > 1e-5])
    assert np.allclose(slide_a, slide_b, atol=1e-5)


def test_prototype_gains_of_the_notes_have_the_slow_pair_behind_their_6_s() -> None:
    # docs/paper.md section 9: (c1, c2, a, k) = (1, 20, 5, 2) converged in 5.8-6.2 s
    lin = linearise(hsmc.Hsmc(hsmc.PRESETS["proto"]), 4.0)
    slow = lin.eigenvalues[np.argmax(lin.eigenvalues.real)]
    assert slow.real == pytest.approx(-0.82, abs=0.02)
    assert abs(slow.imag) == pytest.approx(1.0, abs=0.02)
    # and the default is faster
    assert linearise(hsmc.Hsmc(), 4.0).slowest_rate_1_s > 1.0


def test_an_unstable_loop_is_reported_unstable() -> None:
    # a pendulum PD with the wrong sign pushes the pendulum away from its reference
    lin = linearise(pid.Pid(replace(pid.PRESETS["default"], kp_phi_nm_rad=-20.0)), 3.0)
    assert not lin.stable


@pytest.mark.parametrize("factory", [hsmc.Hsmc, ahsmc.Ahsmc, pid.Pid])
def test_defaults_stay_stable_on_a_mismatched_plant(factory: type) -> None:
    for speed in SPEEDS:
        assert linearise(factory(), speed, plant=MISMATCHED).stable


def test_only_the_pid_integrator_removes_the_offset_of_a_mismatched_plant() -> None:
    # HSMC has no integral action: S = 0 with phi off the true balance angle parks e1 != 0
    e1_hsmc = linearise(hsmc.Hsmc(), 4.0, plant=MISMATCHED).equilibrium[0]
    e1_pid = linearise(pid.Pid(), 4.0, plant=MISMATCHED).equilibrium[0]
    assert abs(e1_hsmc) > 0.05
    assert abs(e1_pid) < 1e-9


def test_helpers() -> None:
    assert damping_ratios(np.array([-1.0 + 0.0j, -1.0 + 1.0j]))[1] == pytest.approx(math.sqrt(0.5))
    assert settling_time_s(1.0, 3.0) == pytest.approx(math.log(60.0))
    assert settling_time_s(0.0, 3.0) == math.inf
