"""Tuning search spaces, gains files and onboard parameters: no simulation, fast."""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.control.gains_file import GainsFile, load_gains_file
from onboard.control.params import (
    controller_params,
    param_fields,
    params_from_settings,
    settings_from_params,
)
from onboard.control.registry import CONTROLLER_NAMES, make_controller
from onboard.params import ParamStore
from onboard.support.errors import ConfigError
from sim_bridge.tuning.cost import Evaluation
from sim_bridge.tuning.driver import Record, TuneResult, initial_population, population_size
from sim_bridge.tuning.output import gains_toml, onboard_params
from sim_bridge.tuning.space import ALPHA_INTEGER_FROM, search_space


def _config(controller: object) -> object:
    return getattr(controller, "config", None) or controller.gains  # type: ignore[attr-defined]


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_given_the_preset_coords_when_decoded_then_the_preset_is_rebuilt(name: str) -> None:
    space = search_space(name)
    settings = space.decode(space.preset_coords())
    assert _config(make_controller(name, settings=settings)) == _config(make_controller(name))


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_every_bound_lies_inside_the_onboard_parameter_range(name: str) -> None:
    params = {p.name: p for p in controller_params()}
    fields = {v: k for k, v in param_fields(name).items()}
    for dim in search_space(name).dims:
        if dim.scale in ("log", "linear") and dim.name in fields:
            p = params[fields[dim.name]]
            high = 1.0 if dim.name == "alpha" else dim.high  # coordinates above 0.97 run 1.0
            assert p.min <= dim.low < high <= p.max, dim.name


def test_alpha_near_one_is_the_integer_law_and_keeps_the_preset_operator() -> None:
    space = search_space("fai-hsmc")
    coords = space.preset_coords()
    i = space.names.index("alpha")
    coords[i] = ALPHA_INTEGER_FROM + 0.01
    coords[space.names.index("fractional")] = 1  # oustaloup, unused at alpha = 1
    settings = space.decode(coords)
    assert settings["alpha"] == 1.0
    assert (settings["fractional"], settings["fractional_options"]) == ("cfe", ())
    coords[i] = 0.7
    settings = space.decode(coords)
    assert settings["fractional"] == "oustaloup"
    assert dict(settings["fractional_options"])["n"] == 5
    make_controller("fai-hsmc", settings=settings)  # the options are the operator's


def test_given_a_seed_the_initial_population_is_reproducible_and_starts_at_the_preset() -> None:
    space = search_space("fai-hsmc")
    a, b = initial_population(space, 8, 3), initial_population(space, 8, 3)
    assert np.array_equal(a, b)
    assert np.array_equal(a[0], space.preset_coords())
    assert not np.array_equal(a, initial_population(space, 8, 4))
    assert population_size(8, 6) == 5 and population_size(300, 6) == 30


def _result(controller: str, settings: dict[str, object]) -> TuneResult:
    space = search_space(controller)
    ev = Evaluation(1.5, settings, {1: {"lost": False, "cost": 1.5, "t_r_s": None,
                                        "ex_rmse1_m": 1.0, "ex_rmse2_m": 0.1,
                                        "ephi_rmse1_rad": 0.2, "ephi_rmse2_rad": 0.1,
                                        "tau_tv_nm_per_s": 5.0, "tau_max_nm": 8.0}})
    record = Record(space.preset_coords(), ev)
    return TuneResult(controller, "default", 1, 0, space, (record,), 1.0, "process", 2, 0, 5)


def test_a_fai_gains_file_with_an_oustaloup_band_reads_back_to_the_same_controller(
    tmp_path: object,
) -> None:
    settings = {"k1": 0.8, "alpha": 0.7, "fractional": "oustaloup",
                "fractional_options": (("n", 6), ("band_rad_s", (0.002, 900.0)))}
    path = tmp_path / "fai.toml"  # type: ignore[operator]
    path.write_text(gains_toml(_result("fai-hsmc", settings)), encoding="utf-8")
    loaded = load_gains_file(path)
    assert loaded.controller == "fai-hsmc" and loaded.preset == "default"
    rebuilt = make_controller("fai-hsmc", settings=loaded.settings)
    assert _config(rebuilt) == _config(make_controller("fai-hsmc", settings=settings))
    with pytest.raises(ConfigError, match="band_rad_s"):
        onboard_params(loaded)  # the band has no onboard parameter


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_tuned_settings_become_parameters_that_rebuild_the_same_controller(name: str) -> None:
    space = search_space(name, onboard=True)
    coords = initial_population(space, 6, 11)[3]
    if name == "fai-hsmc":
        coords[space.names.index("alpha")] = 0.75
    settings = space.decode(coords)
    values = onboard_params(GainsFile(name, "default", settings))
    store = ParamStore(controller_params())
    for key, value in values.items():
        assert store.set(key, value).accepted
    rebuilt = make_controller(name, settings=settings_from_params(store, name))
    expected = make_controller(name, settings=settings)
    if name == "fai-hsmc":
        assert rebuilt.config.gains == expected.config.gains  # type: ignore[attr-defined]
        got, want = rebuilt.config.variant, expected.config.variant  # type: ignore[attr-defined]
        assert got.fractional == want.fractional
        assert dict(got.fractional_options).items() <= dict(want.fractional_options).items()
    else:
        assert rebuilt.gains == expected.gains  # type: ignore[attr-defined]
    assert values["CTL_TYPE"] == float(CONTROLLER_NAMES.index(name))


def test_a_setting_without_a_parameter_is_refused_with_one_line() -> None:
    with pytest.raises(ConfigError) as info:
        params_from_settings("hsmc", {"nonsense": 1.0})
    assert "\n" not in str(info.value)
    assert math.isfinite(params_from_settings("pid", {"kx_per_s": 2.0})["PID_KX"])


def test_a_fractional_only_space_never_decodes_to_the_integer_law() -> None:
    space = search_space("fai-hsmc", fractional_only=True)
    alpha = space.names.index("alpha")
    lows, highs = zip(*space.bounds(), strict=True)
    assert highs[alpha] < ALPHA_INTEGER_FROM
    start = space.preset_coords()  # the alpha = 1 default, clipped into the bounds
    assert np.all(start >= lows) and np.all(start <= highs)
    for coords in initial_population(space, 20, seed=0):
        assert 0.5 <= space.decode(coords)["alpha"] < 1.0
    with pytest.raises(ConfigError, match="fai-hsmc"):
        search_space("hsmc", fractional_only=True)
