"""Gains files with values of every TOML type for every setting of every controller (issue 20):
a file is either read with every value in its parameter's range (and then converts to an onboard
parameter file) or refused in ONE line naming the file and the setting; never a traceback."""

from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from onboard.control.gains_file import load_gains_file
from onboard.control.registry import CONTROLLER_NAMES, make_controller
from onboard.control.setting_check import setting_names
from onboard.control.setting_table import GAIN_ROWS, ControllerConfigError
from onboard.support.errors import ConfigError
from sim_bridge.tuning.output import onboard_params

FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _toml(value: Any) -> str:
    """A TOML literal of ``value`` (floats written so that they read back exactly)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007f")  # TOML escapes
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return "{ " + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + " }"


SCALARS = st.one_of(st.floats(), st.integers(-(2**63), 2**63 - 1), st.booleans(),
                    st.text(max_size=12))
TOML_VALUES = st.one_of(
    SCALARS, st.lists(SCALARS, max_size=3),
    st.dictionaries(st.sampled_from(["n", "cfe_order", "memory_s", "band_rad_s", "x"]),
                    st.one_of(SCALARS, st.lists(st.floats(), min_size=2, max_size=2)),
                    max_size=2),
)


def _load(text: str) -> tuple[Path, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "gains.toml"
        path.write_text(text, encoding="utf-8")
        try:
            return path, load_gains_file(path)
        except ControllerConfigError as exc:
            return path, exc


@pytest.mark.parametrize("controller", CONTROLLER_NAMES)
@FAST
@given(data=st.data())
def test_given_a_gains_file_with_any_value_then_read_in_range_or_one_line(
    controller: str, data: st.DataObject
) -> None:
    name = data.draw(st.sampled_from(setting_names(controller)))
    value = data.draw(TOML_VALUES)
    table = "gains" if name in {r.field for r in GAIN_ROWS[controller]} else "variant"
    path, loaded = _load(f'controller = "{controller}"\n[{table}]\n{name} = {_toml(value)}\n')
    if isinstance(loaded, ControllerConfigError):
        message = str(loaded)
        assert message.startswith(f"gains file {path}: ") and "\n" not in message
        assert name in message
        return
    try:  # accepted: it builds (or a cross-field guard refuses) and converts to parameters
        make_controller(controller, preset=loaded.preset, settings=loaded.settings)
        onboard_params(loaded)
    except (ConfigError, ValueError) as exc:
        assert "\n" not in str(exc) and "must be a number in" not in str(exc)


@pytest.mark.parametrize("controller", CONTROLLER_NAMES)
@FAST
@given(data=st.data())
def test_given_an_in_range_gain_in_a_file_then_the_controller_gets_exactly_it(
    controller: str, data: st.DataObject
) -> None:
    row = data.draw(st.sampled_from(GAIN_ROWS[controller]))
    value = data.draw(st.floats(row.min, row.max))
    _path, loaded = _load(f'controller = "{controller}"\n[gains]\n{row.field} = {value!r}\n')
    assert not isinstance(loaded, Exception)
    assert loaded.settings == {row.field: value}
    try:
        built = make_controller(controller, settings=loaded.settings)
    except ValueError:  # cross-field guard
        return
    gains = built.config.gains if controller == "fai-hsmc" else built.gains  # type: ignore[attr-defined]
    assert getattr(gains, row.field) == value


@pytest.mark.parametrize(("body", "expected"), [
    ('[gains]\nk1 = "abc"\n', "k1 = 'abc': must be a number in [0.01, 20] 1/s"),
    ("[gains]\nk1 = -5\n", "k1 = -5: must be a number in [0.01, 20] 1/s"),
    ("[gains]\nk1 = [1]\n", "k1 = (1,): must be a number"),
    ("[gains]\nk1 = { a = 1 }\n", "k1 = (('a', 1),): must be a number"),
    ("[gains]\nk1 = true\n", "k1 = True: must be a number"),
    ("[gains]\nk1 = nan\n", "k1 = nan: must be a number"),
    ('[variant]\nfractional = "oustaloup"\nfractional_options = { n = 5.5 }\n',
     "fractional_options.n = 5.5: must be a whole number in [1, 20]"),
    ("[variant]\nfractional_options = { cfe_order = true }\n",
     "fractional_options.cfe_order = True: must be a whole number in [1, 10]"),
    ('preset = 3\n', "'preset' must be a string"),
])
def test_given_a_bad_fai_gains_file_then_one_line_with_the_range(body: str, expected: str) -> None:
    path, loaded = _load('controller = "fai-hsmc"\n' + body)
    assert isinstance(loaded, ControllerConfigError)
    assert str(loaded).startswith(f"gains file {path}: ") and expected in str(loaded)
