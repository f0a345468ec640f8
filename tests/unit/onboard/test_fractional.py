"""Streaming fractional operators (paper eq. 17-18, docs/paper.md section 4)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from onboard.fractional import (
    METHODS,
    CfeOperator,
    FractionalOperator,
    GrunwaldLetnikovOperator,
    OustaloupOperator,
    cfe_coefficients,
    make_operator,
)

T = 0.002  # 500 Hz
METHOD_NAMES = ("cfe", "oustaloup", "gl")

# 1 dB / 5 deg bands (rad/s) at T = 2 ms as documented in the modules, per |alpha| and valid for
# both signs; each is checked slightly inside its measured edges.
BANDS_RAD_S = {
    "cfe": {0.3: (38.0, 370.0), 0.65: (47.0, 184.0), 0.9: (25.0, 136.0)},
    "oustaloup": {0.3: (0.033, 760.0), 0.65: (0.073, 405.0), 0.9: (0.104, 295.0)},
    "gl": {0.3: (0.65, 289.0), 0.65: (0.75, 133.0), 0.9: (0.33, 96.0)},
}


def run(op: FractionalOperator, samples: np.ndarray) -> np.ndarray:
    """Outputs of ``op.step`` over ``samples``."""
    return np.array([op.step(float(x)) for x in samples])


def closed_form_cfe3(a: float, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Paper-notes section 4: P3/Q3 times (8/(7T))^a, normalised so a[0] == 1."""
    P = np.array(
        [
            5145,
            -(2940 * a + 6615),
            672 * a**2 + 2520 * a + 1827,
            -64 * a**3 - 288 * a**2 - 284 * a + 27,
        ]
    )
    Q = np.array(
        [5145, 2940 * a - 6615, 672 * a**2 - 2520 * a + 1827, 64 * a**3 - 288 * a**2 + 284 * a + 27]
    )
    return P / Q[0] * (8 / (7 * T)) ** a, Q / Q[0]


# --- cfe_coefficients ---------------------------------------------------------------------------


@pytest.mark.parametrize("alpha", [-1 + 1e-9, -0.65, -0.3, 1e-300, 0.2, 0.65, 0.99, 1 - 1e-9])
@pytest.mark.parametrize("period_s", [0.001, 0.002, 0.01])
def test_order3_coefficients_equal_closed_form(alpha: float, period_s: float) -> None:
    # given the closed form of docs/paper.md section 4; when computed for order 3; then they agree
    b, a = cfe_coefficients(alpha, 3, period_s)
    b_ref, a_ref = closed_form_cfe3(alpha, period_s)
    np.testing.assert_allclose(b, b_ref, rtol=0, atol=1e-11 * np.abs(b_ref).max())
    np.testing.assert_allclose(a, a_ref, rtol=0, atol=1e-11)


def test_order3_numeric_example_from_notes() -> None:
    b, a = cfe_coefficients(0.65, 3, 0.002)
    np.testing.assert_allclose(b, [61.947712, -102.656208, 45.13839, -3.574257], atol=1e-5)
    np.testing.assert_allclose(a, [1, -0.914286, 0.091918, 0.020893], atol=1e-5)


def test_order1_equals_closed_form() -> None:
    alpha = 0.4
    b, a = cfe_coefficients(alpha, 1, T)
    np.testing.assert_allclose(b, np.array([7, -(4 * alpha + 3)]) / 7 * (8 / (7 * T)) ** alpha)
    np.testing.assert_allclose(a, np.array([7, 4 * alpha - 3]) / 7)


@given(alpha=st.floats(-0.99, 0.99).filter(lambda a: abs(a) > 1e-3), order=st.integers(1, 10))
def test_any_order_is_the_diagonal_pade_approximant(alpha: float, order: int) -> None:
    # then Q(x) f(x) - P(x) = O(x^(2 order + 1)) for f = ((1 - x)/(1 + x/7))^alpha
    b, a = cfe_coefficients(alpha, order, T)
    p = b / (8 / (7 * T)) ** alpha
    x = 0.05
    f = ((1 - x) / (1 + x / 7)) ** alpha
    residual = np.polyval(a[::-1], x) * f - np.polyval(p[::-1], x)
    assert abs(residual) < 5 * x ** (2 * order + 1) + 1e-13


def test_alpha_zero_is_the_identity() -> None:
    b, a = cfe_coefficients(0.0, 3, T)
    assert list(b) == [1.0] and list(a) == [1.0]


@pytest.mark.parametrize("alpha", [-1.0, 1.0, 1.2, -3.0, math.nan, math.inf])
def test_alpha_outside_open_unit_interval_is_rejected(alpha: float) -> None:
    with pytest.raises(ValueError, match=r"\(-1, 1\)"):
        cfe_coefficients(alpha, 3, T)


@pytest.mark.parametrize(("order", "period_s"), [(0, T), (-1, T), (11, T), (3, 0.0), (3, -T)])
def test_bad_order_or_period_is_rejected(order: int, period_s: float) -> None:
    with pytest.raises(ValueError):
        cfe_coefficients(0.5, order, period_s)


@settings(max_examples=200)
@given(alpha=st.floats(-0.999999, 0.999999).filter(lambda a: a != 0.0), order=st.integers(1, 10))
def test_cfe_is_stable_and_minimum_phase_inside_the_unit_interval(alpha: float, order: int) -> None:
    b, a = cfe_coefficients(alpha, order, T)
    assert np.abs(np.roots(a)).max() < 1.0
    assert np.abs(np.roots(b)).max() < 1.0


# --- accuracy -----------------------------------------------------------------------------------


@pytest.mark.parametrize("method", METHOD_NAMES)
@pytest.mark.parametrize("magnitude", [0.3, 0.65, 0.9])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_frequency_response_within_1db_5deg_in_documented_band(
    method: str, magnitude: float, sign: float
) -> None:
    # given an operator of order alpha; when its response is compared with (jw)^alpha in band
    alpha = sign * magnitude
    low, high = BANDS_RAD_S[method][magnitude]
    w = np.logspace(np.log10(low), np.log10(high), 300)
    ratio = METHODS[method](alpha, T).frequency_response(w) / (1j * w) ** alpha
    # then it is within 1 dB and 5 deg
    assert np.abs(20 * np.log10(np.abs(ratio))).max() <= 1.0
    assert np.abs(np.degrees(np.angle(ratio))).max() <= 5.0


@pytest.mark.parametrize(("method", "w_rad_s"), [("cfe", 100.0), ("oustaloup", 20.0), ("gl", 20.0)])
def test_frequency_response_describes_what_step_runs(method: str, w_rad_s: float) -> None:
    # given a sine streamed through step for 4 s; then the last second is the predicted sine
    op = METHODS[method](0.65, T)
    t = np.arange(int(4.0 / T)) * T
    y = run(op, np.sin(w_rad_s * t))
    h = op.frequency_response(np.array([w_rad_s]))[0]
    steady = np.abs(h) * np.sin(w_rad_s * t + np.angle(h))
    assert np.abs(y - steady)[t > 3.0].max() < 1e-3 * np.abs(h)


def test_cfe3_is_nearly_a_constant_gain_below_its_band() -> None:
    # docs/paper.md section 4: DC gain 4.31 for alpha = 0.65, so D^-alpha has no integral action
    dc_gain = CfeOperator(0.65, T).frequency_response(np.array([1e-6, 1.0]))
    np.testing.assert_allclose(np.abs(dc_gain), 4.31, rtol=0.01)


def test_cfe3_streams_the_closed_form_filter() -> None:
    x = np.random.default_rng(0).standard_normal(2000)
    b, a = closed_form_cfe3(0.65, T)
    np.testing.assert_allclose(run(CfeOperator(0.65, T), x), signal.lfilter(b, a, x), atol=1e-9)


@pytest.mark.parametrize("method", ["cfe", "oustaloup"])
@pytest.mark.parametrize("alpha", [0.3, 0.65, 0.9])
def test_derivative_then_integral_reproduces_the_input_exactly(method: str, alpha: float) -> None:
    # CFE: Q(a) = P(-a); Oustaloup: the poles of D^a are the zeros of D^-a. Both cancel exactly.
    x = np.random.default_rng(1).standard_normal(3000)
    y = run(make_operator(-alpha, T, method), run(make_operator(alpha, T, method), x))
    np.testing.assert_allclose(y, x, atol=1e-6)


@pytest.mark.parametrize("alpha", [0.3, 0.65, 0.9])
def test_gl_derivative_then_integral_reproduces_an_in_band_sine(alpha: float) -> None:
    # given sin(10 t) (in band); when D^a then D^-a (GL, 2 s memory); then within 3 % after 4 s
    t = np.arange(int(6.0 / T)) * T
    x = np.sin(10.0 * t)
    y = run(make_operator(-alpha, T, "gl"), run(make_operator(alpha, T, "gl"), x))
    assert np.abs(y - x)[t > 4.0].max() < 0.03


@pytest.mark.parametrize("alpha", [0.3, 0.65, 0.9, -0.3, -0.65, -0.9])
def test_gl_matches_the_analytic_derivative_of_a_ramp(alpha: float) -> None:
    # given x = t from t = 0; then D^a t = t^(1-a)/Gamma(2-a) within 0.5 % for 0.5 s <= t <= 2 s
    t = np.arange(int(2.0 / T) + 1) * T
    y = run(make_operator(alpha, T, "gl"), t)
    exact = t ** (1 - alpha) / math.gamma(2 - alpha)
    late = t >= 0.5
    np.testing.assert_allclose(y[late], exact[late], rtol=5e-3)


# --- the streaming contract ---------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(
    method=st.sampled_from(METHOD_NAMES),
    order=st.floats(-2.5, 2.5),
    history=st.lists(st.floats(-10, 10), max_size=20),
    value=st.floats(-1e3, 1e3),
    initial=st.floats(-5, 5),
)
def test_preview_gain_now_step_contract(
    method: str, order: float, history: list[float], value: float, initial: float
) -> None:
    op = make_operator(order, T, method)
    assert isinstance(op, FractionalOperator)
    op.reset(initial)
    for sample in history:
        op.step(sample)
    # when previewing; then it is affine in the value with slope gain_now, and changes nothing
    free = op.preview(0.0)
    predicted = op.gain_now * value + free
    previewed = op.preview(value)
    assert abs(previewed - predicted) <= 1e-9 * (abs(op.gain_now * value) + abs(free) + 1.0)
    assert op.preview(value) == previewed
    assert op.step(value) == previewed


@pytest.mark.parametrize("method", METHOD_NAMES)
@pytest.mark.parametrize("order", [0.3, 0.65, 0.9, 1.0, 1.65, 2.0, 2.65])
def test_caputo_start_constant_input_gives_zero_output(method: str, order: float) -> None:
    op = make_operator(order, T, method)
    op.step(5.0)  # some history to forget
    op.reset(initial_value=3.7)
    assert np.all(run(op, np.full(300, 3.7)) == 0.0)


@pytest.mark.parametrize("method", METHOD_NAMES)
def test_integrals_do_not_subtract_the_initial_value(method: str) -> None:
    op = make_operator(-0.65, T, method)
    op.reset(initial_value=2.0)
    assert op.step(2.0) == pytest.approx(op.gain_now * 2.0) and op.gain_now > 0.0


@pytest.mark.parametrize("method", METHOD_NAMES)
def test_reset_forgets_history(method: str) -> None:
    x = np.random.default_rng(2).standard_normal(200)
    op = make_operator(1.65, T, method)
    first = run(op, x)
    op.reset()
    np.testing.assert_array_equal(run(op, x), first)


# --- composed and integer orders ----------------------------------------------------------------


@pytest.mark.parametrize("method", METHOD_NAMES)
def test_order_1_65_is_d0_65_of_the_derivative(method: str) -> None:
    # given x = 1 - cos(w t) (x(0) = x'(0) = 0); then D^1.65 x ~ D^0.65 (w sin w t); the backward
    # difference lags by half a sample, an error of about w T / 2 = 1 % of the peak
    w = 10.0
    t = np.arange(int(2.0 / T)) * T
    composed = run(make_operator(1.65, T, method), 1.0 - np.cos(w * t))
    reference = run(make_operator(0.65, T, method), w * np.sin(w * t))
    assert np.abs(composed - reference)[t > 0.1].max() < 1.5 * (w * T / 2) * np.abs(reference).max()


@pytest.mark.parametrize("method", METHOD_NAMES)
def test_order_minus_1_35_is_d_minus_0_35_of_the_integral(method: str) -> None:
    # given x = 1 - cos(w t); then D^-1.35 x ~ D^-0.35 (t - sin(w t)/w) (rectangular integral)
    w = 10.0
    t = np.arange(int(2.0 / T)) * T
    composed = run(make_operator(-1.35, T, method), 1.0 - np.cos(w * t))
    reference = run(make_operator(-0.35, T, method), t - np.sin(w * t) / w)
    assert np.abs(composed - reference).max() < 2e-3 * np.abs(reference).max()


@pytest.mark.parametrize("method", METHOD_NAMES)
def test_integer_orders_are_differences_and_integrators(method: str) -> None:
    x = np.random.default_rng(3).standard_normal(100)
    first = make_operator(1, T, method)
    first.reset(initial_value=x[0])
    expected = np.diff(x, prepend=x[0]) / T
    np.testing.assert_allclose(run(first, x), expected, atol=1e-12 * np.abs(expected).max())
    expected = np.diff(np.diff(x, prepend=0.0), prepend=0.0) / T**2
    second = run(make_operator(2, T, method), x)
    np.testing.assert_allclose(second, expected, atol=1e-12 * np.abs(expected).max())
    expected = T * np.cumsum(x)
    integral = run(make_operator(-1, T, method), x)
    np.testing.assert_allclose(integral, expected, atol=1e-12 * np.abs(expected).max())


@pytest.mark.parametrize("method", METHOD_NAMES)
def test_order_zero_is_the_identity(method: str) -> None:
    x = np.random.default_rng(4).standard_normal(20)
    np.testing.assert_allclose(run(make_operator(0.0, T, method), x), x)


# --- construction -------------------------------------------------------------------------------


def test_make_operator_builds_the_named_method_with_options() -> None:
    assert isinstance(make_operator(0.65, T), CfeOperator)
    cfe = make_operator(0.65, T, "cfe", cfe_order=5)
    assert isinstance(cfe, CfeOperator) and cfe.cfe_order == 5
    oustaloup = make_operator(0.65, T, "oustaloup", n=7, band_rad_s=(0.01, 500.0))
    assert isinstance(oustaloup, OustaloupOperator) and oustaloup.n == 7
    gl = make_operator(0.65, T, "gl", memory_s=0.5)
    assert isinstance(gl, GrunwaldLetnikovOperator) and gl.memory_s == pytest.approx(0.5)
    assert isinstance(make_operator(-1.35, T, "oustaloup"), OustaloupOperator)


def test_unknown_method_names_the_valid_ones() -> None:
    with pytest.raises(ValueError, match="cfe, gl, oustaloup"):
        make_operator(0.65, T, "tustin")


@pytest.mark.parametrize("method", METHOD_NAMES)
@pytest.mark.parametrize(("order", "period_s"), [(math.nan, T), (math.inf, T), (0.5, 0.0)])
def test_bad_order_or_period_is_rejected_by_every_method(
    method: str, order: float, period_s: float
) -> None:
    with pytest.raises(ValueError):
        make_operator(order, period_s, method)


@pytest.mark.parametrize(
    ("method", "options"),
    [("oustaloup", {"band_rad_s": (300.0, 0.1)}), ("oustaloup", {"n": 0}), ("gl", {"memory_s": 0})],
)
def test_bad_method_options_are_rejected(method: str, options: dict[str, object]) -> None:
    with pytest.raises(ValueError):
        make_operator(0.5, T, method, **options)
