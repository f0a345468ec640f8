"""The "d-alpha" second layer of F-AIHSMC (docs/fractional.md): S = c1 D^a S1 + c2 D^a S2."""

from __future__ import annotations

import copy
import math

import pytest

from onboard.control.faihsmc import PRESETS, FaiHsmc, config_with
from onboard.control.faihsmc_surfaces import (
    DAlphaSurfaceChain,
    FractionalSurfaceChain,
    IntegerSurfaceChain,
)
from onboard.msgs import PlanarState, Reference

DT_S = 0.002
K = 0.697


def _drive(chain: object, steps: int, signal: object) -> tuple[float, float]:
    """Feed ``signal(t) -> (e, e', e'')``; the last (D^a S or S', its derivative at u = 0)."""
    e, ed, edd = signal(0.0)  # type: ignore[operator]
    chain.start(e, ed, edd)  # type: ignore[attr-defined]
    out = (0.0, 0.0)
    for n in range(steps):
        e, ed, edd = signal(n * DT_S)  # type: ignore[operator]
        values = chain.evaluate(e, ed, (edd, 0.0), (edd, 0.0))  # type: ignore[attr-defined]
        chain.commit(e, edd, integrate=True)  # type: ignore[attr-defined]
        out = (values.s_dot[0], values.s_ddot[0])
    return out


def _sine(t: float) -> tuple[float, float, float]:
    return math.sin(t), math.cos(t), -math.sin(t)


def test_given_alpha_near_1_then_the_layer_approaches_the_integer_one() -> None:
    steps = round(3.0 / DT_S)
    integer = _drive(IntegerSurfaceChain(K, DT_S), steps, _sine)
    near = _drive(DAlphaSurfaceChain(K, 0.999, DT_S, "gl", {"memory_s": 3.0}), steps, _sine)
    assert near[0] == pytest.approx(integer[0], abs=0.01)
    assert near[1] == pytest.approx(integer[1], abs=0.02)


def test_given_alpha_1_then_both_second_layers_give_the_same_torques() -> None:
    base = PRESETS["default"]
    a = FaiHsmc(base)
    b = FaiHsmc(config_with(base, second_layer="d-alpha"))
    for n in range(500):
        state = PlanarState(0.9 * n * DT_S, 0.9, 0.02 * math.sin(n * DT_S), 0.0)
        ref = Reference(n * DT_S, 1.0)
        assert a.step(state, ref, DT_S)[0] == b.step(state, ref, DT_S)[0]


@pytest.mark.parametrize("method", ["cfe", "oustaloup", "gl"])
def test_given_a_held_position_error_then_only_d_alpha_keeps_its_stiffness(method: str) -> None:
    def held(t: float) -> tuple[float, float, float]:
        return 1.0, 0.0, 0.0

    steps = round(5.0 / DT_S)
    layer = _drive(DAlphaSurfaceChain(K, 0.65, DT_S, method, {}), steps, held)[0]
    assert layer == pytest.approx(K * K, rel=1e-9)
    paper = _drive(FractionalSurfaceChain(K, 0.65, DT_S, method, {}), steps, held)[0]
    assert abs(paper) < 1e-6  # S' of a constant error is 0 whatever the operator


def test_given_the_affine_rate_then_it_is_what_the_operators_produce_for_that_torque() -> None:
    chain = DAlphaSurfaceChain(K, 0.65, DT_S, "oustaloup", {})
    _drive(chain, 200, _sine)
    e, ed, _ = _sine(200 * DT_S)
    edd0, edd_u, u = -0.3, -0.25, 1.7
    twin = copy.deepcopy(chain)
    values = chain.evaluate(e, ed, (edd0, edd_u), (edd0, edd_u))
    edd = edd0 + edd_u * u
    p_edd, q_edd = twin._accel
    direct = p_edd.step(edd) + 2.0 * K * q_edd.step(edd) + K * K * ed
    assert values.s_ddot[0] + values.s_ddot[1] * u == pytest.approx(direct, rel=1e-12)


def test_given_fractional_preset_then_it_is_fractional_and_d_alpha() -> None:
    config = PRESETS["fractional"]
    assert config.gains.alpha < 1.0
    assert config.variant.second_layer == "d-alpha"


@pytest.mark.parametrize("method", ["cfe", "oustaloup", "gl"])
def test_given_huge_or_wild_errors_then_torque_is_bounded(method: str) -> None:
    controller = FaiHsmc(config_with(PRESETS["fractional"], fractional=method,
                                     fractional_options=()))
    for n in range(400):
        state = PlanarState(0.0, 5.0 * math.sin(0.1 * n), 1.2 * math.sin(0.07 * n),
                            8.0 * math.cos(0.05 * n))
        tau, diag = controller.step(state, Reference(50.0 + n, 4.0), DT_S)
        assert math.isfinite(tau) and abs(tau) <= 8.0
        assert math.isfinite(diag["S"])
