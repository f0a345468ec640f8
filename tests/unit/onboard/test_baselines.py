"""Baseline controllers (HSMC, AHSMC, PID cascade) on a rigid 2-DOF plant.

The plant here is the corrected flat-ground model of docs/paper.md section 2 integrated with RK4
(``qdd = f + g tau`` from ``NominalModel.dynamics``), 500 Hz zero-order-hold control, 2 substeps.
Closed-loop tests against ``sim_bridge/plant`` are added separately.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cache

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from onboard.control import ahsmc, hsmc, pid
from onboard.control.base import Controller
from onboard.model import Dynamics, NominalModel
from onboard.msgs import PlanarState, Reference

CONTROL_DT_S = 0.002
SUBSTEPS = 2
SIM_S = 20.0
BAND_M = 0.05
HOLD_S = 1.0
SPEEDS = (3.0, 3.5, 4.0)
FACTORIES = {"hsmc": hsmc.Hsmc, "ahsmc": ahsmc.Ahsmc, "pid": pid.Pid}


@dataclass(frozen=True)
class Run:
    t_r_s: float | None
    ex_max_m: float
    tau_max_nm: float
    phi_max_rad: float
    all_finite: bool


def simulate(controller: Controller, speed_m_s: float, plant: NominalModel | None = None) -> Run:
    """From rest, ``x_d = v t``: RK4 on the rigid plant, the controller at 500 Hz."""
    plant = plant if plant is not None else NominalModel()
    controller.reset()
    x = xd = phi = phid = 0.0
    h = CONTROL_DT_S / SUBSTEPS

    def acc(v: float, p: float, w: float, tau: float) -> tuple[float, float]:
        d = plant.dynamics(v, p, w)
        return d.f1_m_s2 + d.g1_m_s2_per_nm * tau, d.f2_rad_s2 + d.g2_rad_s2_per_nm * tau

    n = round(SIM_S / CONTROL_DT_S)
    inside_since: float | None = None
    t_r: float | None = None
    ex_max = tau_max = phi_max = 0.0
    finite = True
    for i in range(n + 1):
        t = i * CONTROL_DT_S
        e_x = speed_m_s * t - x
        if abs(e_x) < BAND_M:
            inside_since = t if inside_since is None else inside_since
            if t_r is None and t - inside_since >= HOLD_S:
                t_r = inside_since
        else:
            inside_since = None
            t_r = None  # left the band again: not converged yet
        tau, _ = controller.step(
            PlanarState(x, xd, phi, phid), Reference(speed_m_s * t, speed_m_s, 0.0), CONTROL_DT_S
        )
        finite = finite and math.isfinite(tau)
        ex_max = max(ex_max, abs(e_x))
        tau_max, phi_max = max(tau_max, abs(tau)), max(phi_max, abs(phi))
        if i == n or abs(phi) > 3.0:
            break
        for _ in range(SUBSTEPS):
            a1, b1 = acc(xd, phi, phid, tau)
            a2, b2 = acc(xd + 0.5 * h * a1, phi + 0.5 * h * phid, phid + 0.5 * h * b1, tau)
            p2 = phid + 0.5 * h * b1
            a3, b3 = acc(xd + 0.5 * h * a2, phi + 0.5 * h * p2, phid + 0.5 * h * b2, tau)
            p3 = phid + 0.5 * h * b2
            a4, b4 = acc(xd + h * a3, phi + h * p3, phid + h * b3, tau)
            p4 = phid + h * b3
            x += h / 6 * (xd + 2 * (xd + 0.5 * h * a1) + 2 * (xd + 0.5 * h * a2) + xd + h * a3)
            xd += h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
            phi += h / 6 * (phid + 2 * p2 + 2 * p3 + p4)
            phid += h / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
    return Run(t_r, ex_max, tau_max, phi_max, finite)


@cache
def default_run(name: str, speed_m_s: float) -> Run:
    return simulate(FACTORIES[name](), speed_m_s)


CASES = [(name, v) for name in FACTORIES for v in SPEEDS]


@pytest.mark.parametrize(("name", "speed"), CASES)
def test_default_gains_converge_from_rest(name: str, speed: float) -> None:
    # given the default gains, the robot at rest and x_d = v t; when 20 s are simulated
    run = default_run(name, speed)
    # then |x_d - x| < 0.05 m is entered, held for 1 s and never left again
    assert run.t_r_s is not None and run.t_r_s + HOLD_S <= SIM_S, run


@pytest.mark.parametrize(("name", "speed"), CASES)
def test_torque_and_pendulum_stay_within_limits(name: str, speed: float) -> None:
    # given the same runs; then the torque respects 8 N m and the pendulum stays below 70 deg
    run = default_run(name, speed)
    assert run.all_finite
    assert run.tau_max_nm <= 8.0 + 1e-12
    assert run.phi_max_rad < math.radians(70.0)


@pytest.mark.parametrize("name", list(FACTORIES))
def test_first_torque_swings_pendulum_forward(name: str) -> None:
    # given the robot at rest and a forward reference (non-minimum phase: lean first)
    ctrl = FACTORIES[name]()
    # when one step is taken; then the torque is positive (pendulum forward)
    tau, _ = ctrl.step(PlanarState(0.0, 0.0, 0.0, 0.0), Reference(0.0, 3.0, 0.0), CONTROL_DT_S)
    assert tau > 0.0


@pytest.mark.parametrize("name", list(FACTORIES))
def test_custom_torque_limit_is_applied(name: str) -> None:
    # given a 3 N m limit passed by keyword like the registry does
    ctrl = FACTORIES[name](model=NominalModel(), torque_limit_nm=3.0)
    # when far from the reference; then the command is exactly at the limit
    tau, diag = ctrl.step(PlanarState(0.0, 0.0, 0.0, 0.0), Reference(-5.0, -4.0, 0.0), 0.002)
    assert tau == -3.0 and diag["sat"] == 1.0


@pytest.mark.parametrize("name", list(FACTORIES))
def test_diagnostics_are_short_named_plain_floats(name: str) -> None:
    ctrl = FACTORIES[name]()
    _, diag = ctrl.step(PlanarState(0.1, 1.0, 0.05, 0.1), Reference(0.2, 3.0, 0.0), 0.002)
    assert diag and all(len(k) <= 10 and type(v) is float for k, v in diag.items())
    assert ctrl.name == name


@pytest.mark.parametrize(("name", "presets"), [
    ("hsmc", hsmc.PRESETS), ("ahsmc", ahsmc.PRESETS), ("pid", pid.PRESETS),
])
def test_presets_have_a_default_used_by_the_constructor(name: str, presets: dict) -> None:
    assert "default" in presets
    assert FACTORIES[name]().gains == presets["default"]  # type: ignore[attr-defined]


@pytest.mark.parametrize("name", list(FACTORIES))
def test_reset_restores_a_fresh_controller(name: str) -> None:
    # given a controller that has run for a while
    ctrl = FACTORIES[name]()
    for i in range(500):
        ctrl.step(PlanarState(0.0, 0.0, 0.0, 0.0), Reference(3.0 * i * 0.002, 3.0, 0.0), 0.002)
    # when reset; then it answers like a new one
    ctrl.reset()
    probe = (PlanarState(0.3, 2.0, 0.1, 0.0), Reference(1.0, 3.0, 0.0), 0.002)
    assert ctrl.step(*probe) == FACTORIES[name]().step(*probe)


# --- non-finite input: torque 0, fault flag, state untouched --------------------------------------
BAD = [math.nan, math.inf, -math.inf]


@pytest.mark.parametrize("name", list(FACTORIES))
@pytest.mark.parametrize("field", range(8))
@pytest.mark.parametrize("bad", BAD)
def test_non_finite_input_gives_zero_torque_and_no_state_change(
    name: str, field: int, bad: float
) -> None:
    ctrl, fresh = FACTORIES[name](), FACTORIES[name]()
    values = [0.2, 1.5, 0.1, 0.3, 0.5, 3.0, 0.0, 0.002]
    values[field] = bad
    # when one input is not finite
    tau, diag = ctrl.step(PlanarState(*values[:4]), Reference(*values[4:7]), values[7])
    # then torque 0 (pendulum hangs passively), the fault flag, and nothing remembered
    assert tau == 0.0 and diag["fault"] == 1.0
    probe = (PlanarState(0.2, 1.5, 0.1, 0.3), Reference(0.5, 3.0, 0.0), 0.002)
    assert ctrl.step(*probe) == fresh.step(*probe)


anything = st.floats(allow_nan=True, allow_infinity=True)


@pytest.mark.parametrize("name", list(FACTORIES))
@settings(max_examples=150, deadline=None)
@given(values=st.lists(anything, min_size=8, max_size=8))
def test_output_is_always_finite_and_bounded(name: str, values: list[float]) -> None:
    ctrl = FACTORIES[name]()
    tau, _ = ctrl.step(PlanarState(*values[:4]), Reference(*values[4:7]), values[7])
    assert math.isfinite(tau) and abs(tau) <= ctrl.torque_limit_nm


# --- HSMC denominator guard -------------------------------------------------------------------
class _ShiftedInputGain(NominalModel):
    """The nominal model with ``g`` replaced, to drive ``a g1 + g2`` to zero, negative or NaN."""

    def __init__(self, g1: float, g2: float) -> None:
        super().__init__()
        self.g = (g1, g2)

    def dynamics(self, xd_m_s: float, phi_rad: float, phid_rad_s: float) -> Dynamics:
        d = super().dynamics(xd_m_s, phi_rad, phid_rad_s)
        if xd_m_s == 0.0:
            return d  # the constructor's check (at rest speed) sees the real model
        return replace(d, g1_m_s2_per_nm=self.g[0], g2_rad_s2_per_nm=self.g[1])


@pytest.mark.parametrize("g1", [-9.04 / 4.5, -3.0, math.nan])
def test_denominator_guard_keeps_torque_finite_and_bounded(g1: float) -> None:
    # given a model whose a g1 + g2 is zero, negative or NaN away from rest
    ctrl = hsmc.Hsmc(model=_ShiftedInputGain(g1, 9.04))
    # when stepping there; then the denominator is held at den_min and the torque saturates
    tau, diag = ctrl.step(PlanarState(0.0, 1.0, 0.2, 0.0), Reference(0.5, 3.0, 0.0), 0.002)
    assert diag["den"] == ctrl.gains.den_min_rad_s2_nm
    assert math.isfinite(tau) and abs(tau) <= 8.0


def test_gains_with_a_vanishing_denominator_at_rest_are_refused() -> None:
    # a g1 + g2 = 9.04 - 0.246 a at rest: zero near a = 37
    with pytest.raises(ValueError, match="reduce a"):
        hsmc.Hsmc(hsmc.HsmcGains(a_rad_per_m=36.0))


@settings(max_examples=200, deadline=None)
@given(
    phi=st.floats(-3.1, 3.1), xd=st.floats(-8.0, 8.0), phid=st.floats(-10.0, 10.0),
    a=st.floats(0.1, 30.0),
)
def test_denominator_stays_above_the_checked_swing_minimum(
    phi: float, xd: float, phid: float, a: float
) -> None:
    # the guard's premise: the constructor's minimum over the swing bounds a g1 + g2 everywhere
    ctrl = hsmc.Hsmc(hsmc.HsmcGains(a_rad_per_m=a))
    d = ctrl.model.dynamics(xd, phi, phid)
    den = a * d.g1_m_s2_per_nm + d.g2_rad_s2_per_nm
    assert den >= 0.99 * ctrl.den_swing_min > 0.0


# --- anti-windup --------------------------------------------------------------------------------
def _stuck(ctrl: Controller, seconds: float) -> list[float]:
    """The robot held at rest 20 m behind a reference driving away at 3 m/s: torque saturated."""
    taus = []
    for i in range(round(seconds / CONTROL_DT_S)):
        ref = Reference(20.0 + 3.0 * i * CONTROL_DT_S, 3.0, 0.0)
        tau, _ = ctrl.step(PlanarState(0.0, 0.0, 0.0, 0.0), ref, CONTROL_DT_S)
        taus.append(tau)
    return taus


def test_ahsmc_eta_frozen_while_saturated() -> None:
    ctrl = ahsmc.Ahsmc()
    # given 10 s of saturated torque with |S| far outside the boundary layer
    taus = _stuck(ctrl, 10.0)
    # then the estimate has not moved
    assert all(t == 8.0 for t in taus)
    assert ctrl.eta_hat_rad_s2 == ctrl.gains.eta_rad_s2


def test_ahsmc_eta_projected_to_its_upper_bound() -> None:
    # given a torque limit that never binds and |S| outside the layer for 10 s
    ctrl = ahsmc.Ahsmc(torque_limit_nm=1e9)
    _stuck(ctrl, 10.0)
    # then eta_hat has grown but not beyond eta_max
    assert ctrl.eta_hat_rad_s2 == ctrl.gains.eta_max_rad_s2


def test_ahsmc_eta_grows_only_outside_the_layer() -> None:
    ctrl = ahsmc.Ahsmc()
    phi_d = ctrl.model.balance_angle_rad(3.0)
    for _ in range(1000):
        _, diag = ctrl.step(PlanarState(0.0, 3.0, phi_d, 0.0), Reference(0.0, 3.0, 0.0), 0.002)
    assert abs(diag["S"]) < ctrl.gains.layer_rad_s
    assert ctrl.eta_hat_rad_s2 == ctrl.gains.eta_rad_s2


def test_pid_integrator_does_not_wind_up_during_long_saturation() -> None:
    ctrl = pid.Pid()
    # given 10 s with the robot stuck (lean and torque saturated forward)
    _stuck(ctrl, 10.0)
    # then the integrator has not integrated the huge speed error
    assert abs(ctrl.i_rad) < 1e-3
    # and once the robot is back on its (speed) reference the command leaves saturation at once
    v_ref = ctrl.v_ref_m_s
    phi = ctrl.lean_rad(v_ref, 0.0)
    tau, diag = ctrl.step(PlanarState(0.0, v_ref, phi, 0.0), Reference(0.0, v_ref, 0.0), 0.002)
    assert diag["sat"] == 0.0 and abs(tau) < 1.0


def test_pid_integrator_clamped_when_not_saturated() -> None:
    # given a small persistent speed error that never saturates anything, for 60 s
    ctrl = pid.Pid(torque_limit_nm=1e9, gains=replace(pid.PRESETS["default"], lean_max_rad=1.5))
    for _ in range(30000):
        ctrl.step(PlanarState(0.0, 2.5, 0.0, 0.0), Reference(0.0, 3.0, 0.0), 0.002)
    # then the integral term is held at its clamp
    assert ctrl.i_rad == pytest.approx(ctrl.gains.i_max_rad)


def test_pid_lean_feedforward_is_the_steady_lean() -> None:
    ctrl = pid.Pid()
    m = ctrl.model
    # at zero acceleration it is the balance angle
    assert ctrl.lean_rad(4.0, 0.0) == pytest.approx(m.balance_angle_rad(4.0), abs=1e-12)
    # at 3 m/s^2 it is ~32 deg (docs/paper.md section 6; 34 with rolling resistance and drag)
    assert math.degrees(ctrl.lean_rad(0.0, 3.0)) == pytest.approx(32.2, abs=0.1)
    phi = ctrl.lean_rad(2.0, 3.0)
    assert 32.0 < math.degrees(phi) < 35.0
    # and it holds the pendulum still (phidd = 0) while the shell accelerates at 3 m/s^2
    d = m.dynamics(2.0, phi, 0.0)
    tau = (3.0 - d.f1_m_s2) / d.g1_m_s2_per_nm
    assert d.f2_rad_s2 + d.g2_rad_s2_per_nm * tau == pytest.approx(0.0, abs=1e-9)
