"""Every setting of every controller, checked like its onboard parameter (issue 20): property
tests over in-range values (accepted and applied), out-of-range numbers, NaN, infinities, random
text and values of the wrong kind (refused in one line naming the setting, the value and the
range), and the parameter store agreeing with the desk on every value."""

from __future__ import annotations

import math
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from onboard.control.params import controller_params
from onboard.control.registry import CONTROLLER_NAMES, make_controller
from onboard.control.setting_check import checked_settings, setting_from_text, setting_names
from onboard.control.setting_table import (
    FAI_BANDS,
    FAI_ENUMS,
    FAI_OPTIONS,
    GAIN_ROWS,
    OPTIONS_FIELD,
    PREFIXES,
    ControllerConfigError,
    GainRow,
    presets_of,
)
from onboard.params import ParamStore

GAINS = [(name, row) for name in CONTROLLER_NAMES for row in GAIN_ROWS[name]]
GAIN_IDS = [f"{name}.{row.field}" for name, row in GAINS]
FAST = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])

WRONG_KINDS = st.one_of(
    st.text(max_size=30), st.booleans(), st.none(),
    st.lists(st.floats(allow_nan=False), max_size=3),
    st.dictionaries(st.text(max_size=5), st.integers(), max_size=2),
)
NON_FINITE = st.sampled_from([math.nan, math.inf, -math.inf])


def _applied(controller: Any, field: str) -> Any:
    """The value the built controller really uses for ``field``."""
    config = getattr(controller, "config", None)
    if config is None:
        return getattr(controller.gains, field)
    part = config.gains if hasattr(config.gains, field) else config.variant
    return getattr(part, field)


def _out_of_range(row: GainRow) -> st.SearchStrategy[float]:
    return st.one_of(st.floats(max_value=row.min, exclude_max=True, allow_nan=False),
                     st.floats(min_value=row.max, exclude_min=True, allow_nan=False), NON_FINITE)


def _refusal(controller: str, settings_: dict[str, Any]) -> str:
    with pytest.raises(ControllerConfigError) as info:
        make_controller(controller, settings=settings_)
    message = str(info.value)
    assert "\n" not in message and "Traceback" not in message
    return message


# --- numbers ------------------------------------------------------------------------------------
@pytest.mark.parametrize(("controller", "row"), GAINS, ids=GAIN_IDS)
@FAST
@given(data=st.data())
def test_given_an_in_range_gain_then_the_controller_runs_with_it(
    controller: str, row: GainRow, data: st.DataObject
) -> None:
    value = data.draw(st.floats(row.min, row.max))
    try:
        built = make_controller(controller, settings={row.field: value})
    except ValueError as exc:  # a cross-field guard (eta <= eta_max, denominator), not the range
        assert "must be a number in" not in str(exc) and "\n" not in str(exc)
        return
    assert _applied(built, row.field) == value


@pytest.mark.parametrize(("controller", "row"), GAINS, ids=GAIN_IDS)
@FAST
@given(data=st.data())
def test_given_an_out_of_range_gain_then_one_line_names_it_with_the_range(
    controller: str, row: GainRow, data: st.DataObject
) -> None:
    value = data.draw(st.one_of(_out_of_range(row), WRONG_KINDS))
    message = _refusal(controller, {row.field: value})
    units = f" {_param(controller, row).units}" if row.units else ""
    assert f"{controller} setting {row.field} = " in message
    assert f"[{row.min:g}, {row.max:g}]{units}" in message
    assert PREFIXES[controller] + row.suffix in message


@pytest.mark.parametrize(("controller", "row"), GAINS, ids=GAIN_IDS)
@FAST
@given(data=st.data())
def test_given_any_value_then_the_parameter_store_and_the_desk_agree(
    controller: str, row: GainRow, data: st.DataObject
) -> None:
    value = data.draw(st.one_of(st.floats(row.min - 1.0, row.max + 1.0), NON_FINITE,
                                st.integers(-100, 300)))
    store = ParamStore(controller_params())
    stored = store.set(PREFIXES[controller] + row.suffix, value).accepted
    try:
        checked_settings(controller, {row.field: value})
        desk = True
    except ControllerConfigError:
        desk = False
    if not math.isfinite(value) or not (
        math.isclose(value, row.min, rel_tol=1e-6) or math.isclose(value, row.max, rel_tol=1e-6)
    ):  # the store also takes a bound passed by REAL32 rounding
        assert stored == desk


def _param(controller: str, row: GainRow) -> Any:
    return ParamStore(controller_params()).param(PREFIXES[controller] + row.suffix)


# --- choices and operator options ---------------------------------------------------------------
@pytest.mark.parametrize("row", FAI_ENUMS, ids=[e.field for e in FAI_ENUMS])
@FAST
@given(data=st.data())
def test_given_a_variant_value_then_a_choice_is_applied_and_anything_else_refused(
    row: Any, data: st.DataObject
) -> None:
    valid = [c for c in row.choices if c is not None]
    value = data.draw(st.one_of(st.sampled_from(valid), st.text(max_size=12), st.floats(),
                                st.integers(-3, 5), WRONG_KINDS))
    if any(type(value) is type(c) and value == c for c in valid) or (
        isinstance(valid[0], float) and isinstance(value, int | float)
        and not isinstance(value, bool) and value in valid
    ):
        assert _applied(make_controller("fai-hsmc", settings={row.field: value}),
                        row.field) == value
        return
    message = _refusal("fai-hsmc", {row.field: value})
    assert f"setting {row.field} = " in message and "must be one of" in message
    assert "FAI_" + row.suffix in message


@pytest.mark.parametrize("row", FAI_OPTIONS, ids=[o.option for o in FAI_OPTIONS])
@FAST
@given(data=st.data())
def test_given_an_operator_option_then_in_range_applied_and_the_rest_refused(
    row: Any, data: st.DataObject
) -> None:
    inside = (st.integers(int(row.min), int(row.max)) if row.integer
              else st.floats(row.min, row.max))
    value = data.draw(st.one_of(inside, st.floats(), st.integers(-50, 50), WRONG_KINDS))
    settings_ = {"alpha": 0.65, "fractional": row.method, OPTIONS_FIELD: {row.option: value}}
    ok = (isinstance(value, int | float) and not isinstance(value, bool)
          and row.min <= value <= row.max and (not row.integer or float(value).is_integer()))
    if not ok:
        message = _refusal("fai-hsmc", settings_)
        assert f"{OPTIONS_FIELD}.{row.option} = " in message and "FAI_" + row.suffix in message
        return
    try:
        built = make_controller("fai-hsmc", settings=settings_)
    except ValueError as exc:  # the operator's own limit (a CFE order unstable in float64)
        assert "must be a" not in str(exc)
        return
    assert dict(_applied(built, OPTIONS_FIELD))[row.option] == value


@FAST
@given(band=st.one_of(st.tuples(st.floats(), st.floats()),
                     st.tuples(st.floats(1e-4, 1e5), st.floats(1e-4, 1e5))))
def test_given_an_oustaloup_band_then_only_an_in_range_pair_a_decade_wide_is_applied(
    band: tuple[float, float],
) -> None:
    row = FAI_BANDS[0]
    settings_ = {"alpha": 0.65, "fractional": "oustaloup", OPTIONS_FIELD: {row.option: band}}
    if row.min <= band[0] and band[1] <= row.max and band[1] >= row.min_ratio * band[0]:
        built = make_controller("fai-hsmc", settings=settings_)
        assert dict(_applied(built, OPTIONS_FIELD))[row.option] == band
    else:
        assert "must be two numbers low, high in" in _refusal("fai-hsmc", settings_)


@FAST
@given(value=st.one_of(WRONG_KINDS, st.floats(), st.lists(st.tuples(st.text(max_size=9),
                                                                     st.integers()))))
def test_given_operator_options_of_the_wrong_shape_then_one_line(value: Any) -> None:
    if value and isinstance(value, list) and all(
        isinstance(p, tuple) and p[0] == "cfe_order" for p in value
    ):
        return  # a valid shape: covered above
    if value == [] or value == {}:
        assert make_controller("fai-hsmc", settings={OPTIONS_FIELD: value})
        return
    assert OPTIONS_FIELD in _refusal("fai-hsmc", {OPTIONS_FIELD: value})


# --- names, text, presets -----------------------------------------------------------------------
@pytest.mark.parametrize("controller", CONTROLLER_NAMES)
@FAST
@given(name=st.text(min_size=1, max_size=20))
def test_given_an_unknown_name_then_one_line_lists_the_valid_names(
    controller: str, name: str
) -> None:
    if name in setting_names(controller):
        return
    message = _refusal(controller, {name: 1.0})
    assert f"unknown {controller} setting" in message
    assert "valid: " + ", ".join(setting_names(controller)) in message


@pytest.mark.parametrize("controller", CONTROLLER_NAMES)
@FAST
@given(data=st.data())
def test_given_any_text_after_set_then_a_value_or_one_line_never_a_traceback(
    controller: str, data: st.DataObject
) -> None:
    name = data.draw(st.sampled_from(setting_names(controller)))
    text = data.draw(st.one_of(st.text(max_size=40), st.floats().map(repr),
                               st.sampled_from(["nan", "-inf", "1e400", "true", "[1]", "{}"])))
    value = setting_from_text(controller, name, text)
    try:
        checked = checked_settings(controller, {name: value})
    except ControllerConfigError as exc:
        assert "\n" not in str(exc) and f"{name}" in str(exc)
        return
    assert name in checked


@pytest.mark.parametrize(("controller", "row"), GAINS, ids=GAIN_IDS)
@FAST
@given(data=st.data())
def test_given_an_in_range_number_as_text_then_set_applies_exactly_it(
    controller: str, row: GainRow, data: st.DataObject
) -> None:
    value = data.draw(st.floats(row.min, row.max))
    assert checked_settings(controller, {row.field: setting_from_text(controller, row.field,
                                                                      repr(value))}) == {
        row.field: value}


@pytest.mark.parametrize("controller", CONTROLLER_NAMES)
def test_every_preset_lies_inside_the_parameter_ranges(controller: str) -> None:
    for preset, config in presets_of(controller).items():
        parts = (config.gains, config.variant) if controller == "fai-hsmc" else (config,)
        values = {name: getattr(part, name) for part in parts for name in setting_names(controller)
                  if hasattr(part, name)}
        assert checked_settings(controller, values, preset) == values
