"""Builds any controller by name from a preset plus overrides: the one place that knows them all.

Gain sets are data: each controller module has a frozen gains dataclass and ``PRESETS``;
``settings`` replaces fields by name (for F-AIHSMC gain AND variant fields), so the CLI, gains
files, the tuner and the parameter store share one path, where every value is checked against its
onboard parameter's declaration (:func:`onboard.control.setting_check.checked_settings`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import Any

from onboard.control import ahsmc, faihsmc, hsmc, pid
from onboard.control.base import Controller
from onboard.control.setting_check import checked_settings
from onboard.control.setting_check import setting_names as checked_setting_names
from onboard.control.setting_table import ControllerConfigError
from onboard.model import BYQ_GS, NominalModel, RobotParams
from paper.experiments import CONTROLLERS

CONTROLLER_NAMES: tuple[str, ...] = CONTROLLERS
"""Every controller, in ``CTL_TYPE`` order (:mod:`onboard.control.params`): the project's one
list, :data:`paper.experiments.CONTROLLERS`, which the ground station numbers by too."""
_BASELINES: dict[str, tuple[Any, Mapping[str, Any]]] = {
    "hsmc": (hsmc.Hsmc, hsmc.PRESETS),
    "ahsmc": (ahsmc.Ahsmc, ahsmc.PRESETS),
    "pid": (pid.Pid, pid.PRESETS),
}

__all__ = ["CONTROLLER_NAMES", "ControllerConfigError", "make_controller", "preset_names",
           "setting_names"]


def preset_names(controller: str) -> tuple[str, ...]:
    """The built-in presets of ``controller``."""
    _check_name(controller)
    if controller == "fai-hsmc":
        return tuple(faihsmc.PRESETS)
    return tuple(_BASELINES[controller][1])


def setting_names(controller: str) -> tuple[str, ...]:
    """Field names ``settings`` may set for ``controller`` (gains, and F-AIHSMC's variant)."""
    _check_name(controller)
    return checked_setting_names(controller)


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
    settings = checked_settings(name, settings, preset)
    if name == "fai-hsmc":
        if gravity_factor is not None:
            settings["gravity_factor"] = gravity_factor
        config = faihsmc.config_with(faihsmc.PRESETS[preset], **settings)
        return faihsmc.FaiHsmc(config, params=params)
    cls, presets = _BASELINES[name]
    gains = replace(presets[preset], **settings)
    model = NominalModel(params, gravity_factor=1.0 if gravity_factor is None else gravity_factor)
    return cls(gains=gains, model=model, torque_limit_nm=params.torque_limit_nm)


def _check_name(name: str) -> None:
    if name not in CONTROLLER_NAMES:
        raise ControllerConfigError(
            f"unknown controller {name!r}: choose from {', '.join(CONTROLLER_NAMES)}"
        )
