"""F-AIHSMC (eq. 19-42) as a unit: presets, variants, the solved law, limits and safety."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from onboard.control.faihsmc import (
    PRESETS,
    PRINTED_VARIANT,
    FaiHsmc,
    _solve,
    config_with,
)
from onboard.msgs import PlanarState, Reference

DT_S = 0.002
REST = PlanarState(0.0, 0.0, 0.0, 0.0)


def test_given_paper_preset_then_it_holds_the_papers_exact_parameters() -> None:
    gains = PRESETS["paper"].gains
    assert (gains.k1, gains.k2, gains.c1, gains.c2, gains.eps1, gains.eps2) == (
        0.697, 2.187, 5.896, 3.434, 10.103, 0.117,
    )
    assert (gains.rho1, gains.rho2, gains.kappa1, gains.kappa2) == (17.3, 21.8, 12.2, 14.9)
    assert gains.alpha == 0.65
    assert PRESETS["default"].gains.alpha == 1.0
    assert PRESETS["paper-alpha1"].gains == replace(gains, alpha=1.0)
    assert PRESETS["paper-printed"].variant == PRINTED_VARIANT


def test_given_rest_when_stepping_then_denominator_is_about_134() -> None:
    _, diag = FaiHsmc(PRESETS["paper-alpha1"]).step(REST, Reference(0.0, 0.0), DT_S)
    assert diag["den"] == pytest.approx(134.0, abs=1.0)


@pytest.mark.parametrize("preset", ["default", "paper", "paper-printed"])
def test_given_robot_on_reference_at_rest_then_torque_is_zero(preset: str) -> None:
    controller = FaiHsmc(PRESETS[preset])
    for _ in range(50):
        tau, _ = controller.step(REST, Reference(0.0, 0.0), DT_S)
    assert tau == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("preset", ["default", "paper", "paper-printed"])
def test_given_a_huge_error_then_torque_saturates_and_adaptation_freezes(preset: str) -> None:
    controller = FaiHsmc(PRESETS[preset])
    history = []
    for k in range(300):
        tau, diag = controller.step(REST, Reference(100.0 + k, 50.0), DT_S)
        assert abs(tau) <= 8.0
        history.append(diag)
    assert all(d["sat"] == 1.0 for d in history[-50:])
    estimates = {(d["mu1"], d["mu2"], d["eta1"], d["eta2"]) for d in history[-50:]}
    assert len(estimates) == 1


def test_given_non_finite_state_then_torque_is_zero_and_flagged() -> None:
    controller = FaiHsmc()
    tau, diag = controller.step(PlanarState(math.nan, 0.0, 0.0, 0.0), Reference(0.0, 3.0), DT_S)
    assert tau == 0.0 and diag == {"invalid": 1.0}
    tau, _ = controller.step(REST, Reference(math.inf, 3.0), DT_S)
    assert tau == 0.0


def test_given_torque_limit_option_then_output_respects_it() -> None:
    controller = FaiHsmc(torque_limit_nm=2.0)
    taus = [controller.step(REST, Reference(50.0, 20.0), DT_S)[0] for _ in range(300)]
    assert max(abs(t) for t in taus) == pytest.approx(2.0)


def test_given_bad_alpha_or_setting_then_clear_errors() -> None:
    with pytest.raises(ValueError, match="alpha"):
        FaiHsmc(config_with(PRESETS["paper"], alpha=1.5))
    with pytest.raises(ValueError, match="unknown F-AIHSMC setting"):
        config_with(PRESETS["paper"], k3=1.0)


def test_given_config_with_then_gain_and_variant_fields_are_replaced() -> None:
    config = config_with(PRESETS["default"], k1=0.8, fractional="oustaloup")
    assert config.gains.k1 == 0.8 and config.variant.fractional == "oustaloup"
    assert PRESETS["default"].gains.k1 == 0.969454  # unchanged


@pytest.mark.parametrize("variant", ["drag", "rolling", "printed"])
def test_given_balance_variant_then_sign_follows_the_reading(variant: str) -> None:
    controller = FaiHsmc(config_with(PRESETS["default"], balance=variant))
    angle = controller.balance_angle_rad(3.0)
    assert angle < 0.0 if variant == "printed" else angle > 0.0
    if variant == "drag":
        rolling = FaiHsmc(config_with(PRESETS["default"], balance="rolling"))
        assert angle > rolling.balance_angle_rad(3.0)


def _smooth_law(u: float) -> tuple[float, float]:
    t = math.tanh(u)
    return 3.0 - 2.0 * u - 0.5 * t, -2.0 - 0.5 * (1.0 - t * t)


@pytest.mark.parametrize("guess", [-8.0, 0.0, 5.0])
def test_given_a_bracketed_root_when_solving_then_it_is_found(guess: float) -> None:
    root = _solve(_smooth_law, -8.0, 8.0, guess)
    assert _smooth_law(root)[0] == pytest.approx(0.0, abs=1e-6)


def test_given_a_root_outside_the_limits_when_solving_then_nearest_end() -> None:
    assert _solve(lambda u: (100.0 - u, -1.0), -8.0, 8.0, 0.0) == 8.0
    assert _solve(lambda u: (-100.0 - u, -1.0), -8.0, 8.0, 0.0) == -8.0


def test_given_a_discontinuous_residual_when_solving_then_it_brackets_the_jump() -> None:
    root = _solve(lambda u: (-1.0 if u > 0.5 else 1.0, 0.0), -8.0, 8.0, 0.0)
    assert root == pytest.approx(0.5, abs=1e-6)


def test_given_a_newton_cycle_when_solving_then_the_bracket_takes_over() -> None:
    """``atan`` makes plain Newton from far away overshoot and diverge."""
    root = _solve(lambda u: (-math.atan(u - 1.0), -1.0 / (1.0 + (u - 1.0) ** 2)), -8.0, 8.0, 7.0)
    assert root == pytest.approx(1.0, abs=1e-6)


def test_given_reset_then_the_run_repeats_exactly() -> None:
    controller = FaiHsmc(PRESETS["paper"])

    def run() -> list[float]:
        controller.reset()
        state = PlanarState(0.01, 0.2, 0.05, 0.1)
        return [controller.step(state, Reference(0.006 * k, 3.0), DT_S)[0] for k in range(30)]

    assert run() == run()
