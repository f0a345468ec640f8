"""Controller parameters: derived from the gains dataclasses, building every CTL_TYPE."""

from __future__ import annotations

import math
import typing
from collections.abc import Mapping
from dataclasses import fields

import pytest

from onboard.control import ahsmc, faihsmc, hsmc, pid
from onboard.control.params import (
    CTL_TYPE,
    CTL_TYPES,
    PREFIXES,
    controller_params,
    make_controller_from_params,
    param_fields,
    preset_params,
    settings_from_params,
)
from onboard.control.registry import CONTROLLER_NAMES
from onboard.msgs import PlanarState, Reference
from onboard.params import ParamStore
from onboard.support.errors import ConfigError

GAINS = {
    "fai-hsmc": faihsmc.FaiHsmcGains, "ahsmc": ahsmc.AhsmcGains,
    "hsmc": hsmc.HsmcGains, "pid": pid.PidGains,
}
PRESETS: dict[str, Mapping[str, object]] = {
    "fai-hsmc": faihsmc.PRESETS, "ahsmc": ahsmc.PRESETS, "hsmc": hsmc.PRESETS, "pid": pid.PRESETS,
}


def store() -> ParamStore:
    return ParamStore(controller_params())


def built_gains(s: ParamStore) -> object:
    controller = make_controller_from_params(s)
    if isinstance(controller, faihsmc.FaiHsmc):
        return controller.config
    return controller.gains  # type: ignore[attr-defined]


def test_names_are_unique_short_and_prefixed() -> None:
    params = controller_params()
    names = [p.name for p in params]
    assert len(names) == len(set(names))
    assert all(len(n) <= 16 for n in names)
    for name in names:
        assert name == CTL_TYPE or name.startswith(tuple(PREFIXES.values())), name
    assert CTL_TYPES == CONTROLLER_NAMES == ("fai-hsmc", "ahsmc", "hsmc", "pid")


@pytest.mark.parametrize("controller", CTL_TYPES)
def test_every_gains_field_has_exactly_one_parameter(controller: str) -> None:
    mapped = list(param_fields(controller).values())
    assert len(mapped) == len(set(mapped))
    gain_fields = {f.name for f in fields(GAINS[controller])}
    assert gain_fields <= set(mapped)
    assert all(n.startswith(PREFIXES[controller]) for n in param_fields(controller))


def test_every_fai_variant_field_has_a_parameter_and_enums_match_the_literals() -> None:
    mapped = set(param_fields("fai-hsmc").values())
    variant_fields = {f.name for f in fields(faihsmc.FaiHsmcVariant)}
    assert variant_fields - {"fractional_options"} <= mapped
    assert {m.split(".")[0] for m in mapped if "." in m} == {"cfe", "oustaloup", "gl"}
    hints = typing.get_type_hints(faihsmc.FaiHsmcVariant)
    docs = {p.name: p.doc for p in controller_params()}
    for name, field in param_fields("fai-hsmc").items():
        if typing.get_origin(hints.get(field)) is typing.Literal:
            for value in typing.get_args(hints[field]):
                assert f" {value}" in docs[name]
    assert docs["FAI_FRAC"].endswith("0 cfe, 1 oustaloup, 2 gl")
    assert docs["FAI_SOLVE"].endswith("0 current, 1 previous")


@pytest.mark.parametrize("controller", CTL_TYPES)
def test_given_the_default_store_then_each_ctl_type_builds_its_default_preset(
    controller: str,
) -> None:
    s = store()
    assert s.set(CTL_TYPE, CTL_TYPES.index(controller)).accepted
    built = make_controller_from_params(s)
    assert built.name == controller
    assert built_gains(s) == PRESETS[controller]["default"]


@pytest.mark.parametrize(
    ("controller", "preset"),
    [(c, p) for c in CTL_TYPES for p in PRESETS[c]],
)
def test_every_preset_is_representable_as_parameters(controller: str, preset: str) -> None:
    s = store()
    for name, value in preset_params(controller, preset).items():
        assert s.set(name, value).accepted, name
    assert built_gains(s) == PRESETS[controller][preset]


def test_given_fai_k1_minus_5_then_it_is_refused_and_unchanged() -> None:
    s = store()
    before = s.get("FAI_K1")
    result = s.set("FAI_K1", -5.0)
    assert not result.accepted and result.value == before
    assert s.get("FAI_K1") == before
    assert not s.set("FAI_ALPHA", 0.0).accepted and not s.set("FAI_ALPHA", 1.2).accepted
    assert not s.set("CTL_TYPE", 4).accepted and not s.set("CTL_TYPE", 1.5).accepted
    assert not s.set("FAI_FRAC", 3).accepted and not s.set("FAI_GRAV", 0).accepted


def test_given_fai_k1_0_8_then_the_built_controller_uses_it() -> None:
    s = store()
    assert s.set("FAI_K1", 0.8).accepted
    controller = make_controller_from_params(s)
    assert isinstance(controller, faihsmc.FaiHsmc)
    assert controller.config.gains.k1 == 0.8


@pytest.mark.parametrize("controller", CTL_TYPES)
def test_given_each_gain_changed_then_the_built_controller_holds_the_new_value(
    controller: str,
) -> None:
    s = store()
    s.set(CTL_TYPE, CTL_TYPES.index(controller))
    for name, field in param_fields(controller).items():
        if "." in field or field in {f.name for f in fields(faihsmc.FaiHsmcVariant)}:
            continue
        p = s.param(name)
        value = p.default + 0.1 * (p.max - p.default) if p.default < p.max else p.default - 0.1
        assert s.set(name, value).accepted, name
        gains = built_gains(s)
        if isinstance(gains, faihsmc.FaiHsmcConfig):
            gains = gains.gains
        assert getattr(gains, field) == value, name
        s.set(name, p.default)


def test_given_variant_params_then_the_variant_follows() -> None:
    s = store()
    for name, value in (("FAI_FRAC", 2), ("FAI_SOLVE", 1), ("FAI_ADAPT", 2), ("FAI_FF", 1),
                        ("FAI_BALANCE", 1), ("FAI_SWITCH", 1), ("FAI_GRAV", 2),
                        ("FAI_GL_MEM", 0.5), ("FAI_CFE_ORD", 5), ("FAI_ALPHA", 0.65)):
        assert s.set(name, value).accepted, name
    variant = built_gains(s).variant  # type: ignore[attr-defined]
    assert variant == faihsmc.FaiHsmcVariant(
        fractional="gl", fractional_options=(("memory_s", 0.5),), gravity_factor=2.0,
        torque_solve="previous", adaptation="off", feedforward="printed", balance="rolling",
        switching="sign",
    )  # the CFE order is not passed to GL
    s.set("FAI_FRAC", 0)
    assert settings_from_params(s, "fai-hsmc")["fractional_options"] == (("cfe_order", 5),)
    s.set("FAI_FRAC", 1)
    s.set("FAI_OUST_N", 7)
    assert settings_from_params(s, "fai-hsmc")["fractional_options"] == (("n", 7),)


@pytest.mark.parametrize(("frac", "alpha"), [(0, 0.65), (1, 0.65), (2, 0.65), (0, 1.0)])
def test_given_params_then_the_built_controller_steps_to_a_finite_torque(
    frac: int, alpha: float
) -> None:
    s = store()
    s.set("FAI_FRAC", frac)
    s.set("FAI_ALPHA", alpha)
    controller = make_controller_from_params(s)
    tau, _diag = controller.step(PlanarState(0.0, 0.0, 0.0, 0.0), Reference(0.1, 0.5), 0.002)
    assert math.isfinite(tau)


@pytest.mark.parametrize(
    ("ctl", "values", "match"),
    [(1, {"AHSMC_ETA": 20.0}, "ahsmc refuses its AHSMC_"),  # above AHSMC_ETA_MAX
     (2, {"HSMC_A": 30.0, "HSMC_DEN_MIN": 5.0}, "hsmc refuses")],  # denominator guard
)
def test_given_a_combination_the_controller_refuses_then_build_raises_one_line(
    ctl: int, values: dict[str, float], match: str
) -> None:
    s = store()
    s.set(CTL_TYPE, ctl)
    for name, value in values.items():
        assert s.set(name, value).accepted  # each in range on its own
    with pytest.raises(ConfigError, match=match) as info:
        make_controller_from_params(s)
    assert "\n" not in str(info.value)


def test_given_unknown_controller_or_preset_then_config_error() -> None:
    with pytest.raises(ConfigError, match="unknown preset"):
        preset_params("hsmc", "nope")
    with pytest.raises(ConfigError, match="unknown controller"):
        settings_from_params(store(), "lqr")
