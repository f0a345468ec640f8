"""Builds any controller by name from a preset plus overrides: the one place that knows them all.

Gain sets are data: each controller module has a frozen gains dataclass and ``PRESETS``;
``settings`` replaces fields by name (for F-AIHSMC gain AND variant fields), so the CLI, gains
files, the tuner and (later) the parameter store share one path.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import fields, replace
from typing import Any

from onboard.control import ahsmc, faihsmc, hsmc, pid
from onboard.control.base import Controller
from onboard.errors import ConfigError
from onboard.model import BYQ_GS, NominalModel, RobotParams

CONTROLLER_NAMES = ("fai-hsmc", "ahsmc", "hsmc", "pid")
_BASELINES: dict[str, tuple[Any, Mapping[str, Any]]] = {
    "hsmc": (hsmc.Hsmc, hsmc.PRESETS),
    "ahsmc": (ahsmc.Ahsmc, ahsmc.PRESETS),
    "pid": (pid.Pid, pid.PRESETS),
}


class ControllerConfigError(ConfigError, ValueError):
    """An unknown controller, preset or setting (the message says which and what exists)."""


def preset_names(controller: str) -> tuple[str, ...]:
    """The built-in presets of ``controller``."""
    _check_name(controller)
    if controller == "fai-hsmc":
        return tuple(faihsmc.PRESETS)
    return tuple(_BASELINES[controller][1])


def setting_names(controller: str) -> tuple[str, ...]:
    """Field names ``settings`` may set for ``controller``."""
    _check_name(controller)
    if controller == "fai-hsmc":
        return tuple(f.name for f in fields(faihsmc.FaiHsmcGains)) + tuple(
            f.name for f in fields(faihsmc.FaiHsmcVariant)
        )
    return tuple(f.name for f in fields(type(_BASELINES[controller][1]["default"])))


def make_controller(
    name: str,
    *,
    preset: str = "default",
    settings: Mapping[str, Any] | None = None,
    params: RobotParams = BYQ_GS,
    gravity_factor: float | None = None,
) -> Controller:
    """A fresh controller ``name`` from ``preset`` with ``settings`` applied.

    ``gravity_factor`` (1 correct, 2 as printed) sets the nominal model of every controller."""
    _check_name(name)
    settings = dict(settings or {})
    if preset not in preset_names(name):
        raise ControllerConfigError(
            f"unknown preset {preset!r} for {name}: choose from {', '.join(preset_names(name))}"
        )
    unknown = sorted(set(settings) - set(setting_names(name)))
    if unknown:
        raise ControllerConfigError(
            f"unknown {name} setting(s) {', '.join(unknown)}; "
            f"known: {', '.join(setting_names(name))}"
        )
    _check_types(name, _base_values(name, preset), settings)
    if name == "fai-hsmc":
        if gravity_factor is not None:
            settings["gravity_factor"] = gravity_factor
        config = faihsmc.config_with(faihsmc.PRESETS[preset], **settings)
        return faihsmc.FaiHsmc(config, params=params)
    cls, presets = _BASELINES[name]
    gains = replace(presets[preset], **settings)
    model = NominalModel(params, gravity_factor=1.0 if gravity_factor is None else gravity_factor)
    return cls(gains=gains, model=model, torque_limit_nm=params.torque_limit_nm)


def _base_values(name: str, preset: str) -> dict[str, Any]:
    """Every settable field of ``preset`` with its value (gains, and F-AIHSMC's variant)."""
    if name == "fai-hsmc":
        config = faihsmc.PRESETS[preset]
        parts: tuple[Any, ...] = (config.gains, config.variant)
    else:
        parts = (_BASELINES[name][1][preset],)
    return {f.name: getattr(part, f.name) for part in parts for f in fields(part)}


def _check_types(name: str, base: Mapping[str, Any], settings: Mapping[str, Any]) -> None:
    """Each setting has its field's kind: a finite number for a number, a flag for a flag,
    text for text, a table for options (a gains file may hold anything)."""
    for key, value in settings.items():
        default = base[key]
        if isinstance(default, bool):
            ok, kind = isinstance(value, bool), "true or false"
        elif isinstance(default, int | float):
            ok = (isinstance(value, int | float) and not isinstance(value, bool)
                  and math.isfinite(value))
            kind = "a finite number"
        elif isinstance(default, str):
            ok, kind = isinstance(value, str), "a string"
        else:
            ok, kind = isinstance(value, tuple), "a table"
        if not ok:
            raise ControllerConfigError(f"{name} setting {key} must be {kind}, not {value!r}")


def _check_name(name: str) -> None:
    if name not in CONTROLLER_NAMES:
        raise ControllerConfigError(
            f"unknown controller {name!r}: choose from {', '.join(CONTROLLER_NAMES)}"
        )
