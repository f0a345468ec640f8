"""Controller parameters (``CTL_TYPE``, ``FAI_``, ``AHSMC_``, ``HSMC_``, ``PID_``) declared from
the one settings table (:mod:`onboard.control.setting_table`: names, ranges, units; defaults
from each controller's ``PRESETS["default"]``), and the conversions between parameter values and
``make_controller`` settings.

Ranges are sanity bounds, not a stability proof; cross-field constraints (HSMC's denominator
guard, AHSMC ``eta <= eta_max``) are checked when the controller is built
(:func:`make_controller_from_params` -> ConfigError). Presets are not a parameter:
:func:`preset_params` gives a preset as parameter values (save them as a parameter file, or
``set`` them). The desk and the gains files check their settings against the same declarations
(:mod:`onboard.control.setting_check`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from onboard.control import faihsmc
from onboard.control.base import Controller
from onboard.control.registry import CONTROLLER_NAMES, ControllerConfigError, make_controller
from onboard.control.setting_check import checked_settings
from onboard.control.setting_table import (
    FAI_ENUMS,
    FAI_OPTIONS,
    GAIN_ROWS,
    OPTIONS_FIELD,
    PREFIXES,
    check_coverage,
    declared_params,
    enum_doc,
    known_controller,
    option_default,
)
from onboard.control.setting_table import preset_params as _table_preset_params
from onboard.model import BYQ_GS, RobotParams
from onboard.params import Param, ParamStore
from onboard.support.errors import ConfigError

CTL_TYPE = "CTL_TYPE"
CTL_TYPES = CONTROLLER_NAMES  # CTL_TYPE value -> controller name (the registry's order)
__all__ = ["CTL_TYPE", "CTL_TYPES", "PREFIXES", "controller_params", "make_controller_from_params",
           "param_fields", "params_from_settings", "preset_params", "settings_from_params"]


def controller_params() -> list[Param]:
    """``CTL_TYPE`` and every controller's parameters, defaults from the "default" presets."""
    check_coverage()
    out = [
        Param(CTL_TYPE, 0, 0, len(CTL_TYPES) - 1, "", "controller: " + enum_doc(CTL_TYPES),
              integer=True, structural=True),
    ]
    for controller in CTL_TYPES:
        out.extend(declared_params(controller))
    return out


def param_fields(controller: str) -> dict[str, str]:
    """``{parameter name: settings key}`` of ``controller`` (gains, variant, operator option)."""
    prefix = PREFIXES[known_controller(controller)]
    out = {prefix + r.suffix: r.field for r in GAIN_ROWS[controller]}
    if controller == "fai-hsmc":
        out.update({prefix + r.suffix: r.field for r in FAI_ENUMS})
        out.update({prefix + r.suffix: f"{r.method}.{r.option}" for r in FAI_OPTIONS})
    return out


def preset_params(controller: str, preset: str = "default") -> dict[str, float]:
    """The parameter values of a built-in preset (``CTL_TYPE`` included)."""
    values = {CTL_TYPE: float(CTL_TYPES.index(known_controller(controller)))}
    values.update(_table_preset_params(controller, preset))
    return values


def settings_from_params(store: ParamStore, controller_name: str) -> dict[str, Any]:
    """``make_controller`` settings for ``controller_name`` from the values in ``store``.
    Fractional-operator options are passed only for the selected method and only when they
    differ from the operator's default (so the default store rebuilds the preset exactly)."""
    prefix = PREFIXES[known_controller(controller_name)]
    settings: dict[str, Any] = {
        r.field: store.get(prefix + r.suffix) for r in GAIN_ROWS[controller_name]
    }
    if controller_name == "fai-hsmc":
        for e in FAI_ENUMS:
            settings[e.field] = e.choices[int(store.get(prefix + e.suffix))]
        options = []
        for o in FAI_OPTIONS:
            value = store.get(prefix + o.suffix)
            if o.method == settings["fractional"] and value != option_default(o):
                options.append((o.option, int(value) if o.integer else value))
        settings[OPTIONS_FIELD] = tuple(options)
    return settings


def params_from_settings(
    controller: str, settings: Mapping[str, Any], preset: str = "default"
) -> dict[str, float]:
    """The parameter values (``CTL_TYPE`` included) for ``make_controller(controller,
    preset=preset, settings=settings)``: the inverse of :func:`settings_from_params` (a gains
    file -> a parameter file). ConfigError for a value the parameters refuse, or a setting that
    has no parameter (an Oustaloup ``band_rad_s``)."""
    settings = checked_settings(controller, settings, preset)
    prefix = PREFIXES[controller]
    values = preset_params(controller, preset)
    gains = {r.field: r for r in GAIN_ROWS[controller]}
    enums = {e.field: e for e in FAI_ENUMS} if controller == "fai-hsmc" else {}
    for key, value in settings.items():
        if key in gains:
            values[prefix + gains[key].suffix] = float(value)
        elif key in enums:
            row = enums[key]
            values[prefix + row.suffix] = float(row.choices.index(value))
    if enums and OPTIONS_FIELD in settings:
        method = settings.get("fractional", faihsmc.PRESETS[preset].variant.fractional)
        rows = {o.option: o for o in FAI_OPTIONS if o.method == method}
        for option, value in settings[OPTIONS_FIELD]:
            if option not in rows:
                raise ConfigError(
                    f"the {method} operator option {option!r} has no onboard parameter"
                )
            values[prefix + rows[option].suffix] = float(value)
    return values


def make_controller_from_params(
    store: ParamStore, *, params: RobotParams = BYQ_GS
) -> Controller:
    """The controller ``CTL_TYPE`` selects, configured by the store's values; ConfigError (one
    line) when the controller refuses the combination."""
    name = CTL_TYPES[int(store.get(CTL_TYPE))]
    try:
        return make_controller(name, settings=settings_from_params(store, name), params=params)
    except (ControllerConfigError, ValueError) as exc:
        raise ConfigError(
            f"{name} refuses its {PREFIXES[name]}* parameters: {exc}; fix them with param set"
        ) from exc
