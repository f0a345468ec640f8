"""The compiled operators (onboard/fractional/kernel.py) against their Python forms: the same
output of every ``preview`` and ``step`` and the same ``gain_now``, bit for bit, for each method
and the orders F-AIHSMC's chains use (with integer parts), over a step, a sine, restarts, a
change of period and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.fractional import FractionalOperator, kernel, make_operator
from onboard.fractional.kernel import CompiledOperator, pack

ALPHA = 0.795944  # the fractional preset's
ORDERS = (ALPHA, -ALPHA, 2 * ALPHA - 1, ALPHA - 1, 0.65, -0.65, 1.65, -1.35, 1.0, -1.0, 0.0)
METHODS = ("cfe", "oustaloup", "gl")


def _same(a: float, b: float) -> bool:
    """Bit-identical, NaN included."""
    return bool(np.float64(a).tobytes() == np.float64(b).tobytes())


def _feed(python: FractionalOperator, compiled: CompiledOperator, values: list[float]) -> int:
    """Both fed ``values`` (a preview, then the step, of each); the steps compared."""
    assert _same(python.gain_now, compiled.gain_now)
    for n, value in enumerate(values):
        assert _same(python.preview(value), compiled.preview(value)), n
        assert _same(python.preview(0.0), compiled.preview(0.0)), n
        assert _same(python.step(value), compiled.step(value)), n
    return len(values)


def _signal(steps: int, dt_s: float) -> list[float]:
    """A unit step at 0.1 s on a 2 rad/s sine."""
    return [math.sin(2.0 * n * dt_s) + (1.0 if n * dt_s >= 0.1 else 0.0) for n in range(steps)]


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("order", ORDERS)
def test_steps_sines_and_restarts_are_bit_identical(method: str, order: float) -> None:
    python = make_operator(order, 0.002, method)
    compiled = CompiledOperator(python)
    assert compiled.order == python.order
    _feed(python, compiled, _signal(1500, 0.002))
    for initial in (0.7, 0.0, -2.5):  # restarts, Caputo offset (orders > 0) or not
        python.reset(initial)
        compiled.reset(initial)
        _feed(python, compiled, [initial + v for v in _signal(700, 0.002)])


@pytest.mark.parametrize("method", METHODS)
def test_a_new_period_is_a_new_operator_alike(method: str) -> None:
    for dt_s in (0.002, 0.001, 0.004):
        python = make_operator(ALPHA, dt_s, method, **({"memory_s": 0.5} if method == "gl"
                                                          else {}))  # fmt: skip
        compiled = CompiledOperator(python)
        python.reset(0.3)
        compiled.reset(0.3)
        _feed(python, compiled, _signal(800, dt_s))


@pytest.mark.parametrize("method", METHODS)
def test_bad_input_poisons_both_alike_until_a_reset(method: str) -> None:
    python = make_operator(-ALPHA, 0.002, method, **({"memory_s": 0.2} if method == "gl"
                                                      else {}))  # fmt: skip
    compiled = CompiledOperator(python)
    _feed(python, compiled, _signal(50, 0.002) + [math.nan, 1.0, math.inf, -math.inf, 2.0, 1e308,
                                                   1e308, 0.5])  # fmt: skip
    assert math.isnan(python.step(1.0))
    python.reset(0.0)
    compiled.reset(0.0)
    _feed(python, compiled, _signal(200, 0.002))


def test_a_bank_holds_operators_of_every_method_apart() -> None:
    operators = [make_operator(order, 0.002, method) for method in METHODS for order in ORDERS]
    index, coef, state = pack(operators)
    assert index.shape == (len(operators), 5)
    twins = [make_operator(order, 0.002, method) for method in METHODS for order in ORDERS]
    for k in range(len(operators)):
        kernel.reset(index, coef, state, k, 0.4)
        twins[k].reset(0.4)
    for value in _signal(300, 0.002):
        for k, twin in enumerate(twins):
            assert _same(kernel.step(index, coef, state, k, value), twin.step(value))
