"""Gains files: TOML that names a controller, a base preset and the settings to change.

    controller = "fai-hsmc"      # required
    preset = "default"           # optional base preset
    [gains]                      # gain fields (any of the controller's gains dataclass)
    k1 = 0.8
    [variant]                    # F-AIHSMC only: variant fields, e.g. fractional = "oustaloup"

Written by ``spherepilot-sim tune``; read by ``spherepilot-sim experiment --gains FILE``,
``ablate --gains FILE``, the desk studies and ``make results`` from a gains directory
(``--gains-dir``, ``docs/gains/<controller>.toml``), and by ``tune --convert``, which turns it
into an onboard parameter file (how ``spherepilot-gcs demo --gains`` flies it). Every value
is checked when the file is read, against the range of its onboard parameter
(:func:`onboard.control.setting_check.checked_settings`): a string, an array, a table or a
boolean where a number belongs, NaN, an infinity or an out-of-range number is refused with one
line naming the file, the setting, the value and the allowed range.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from onboard.control.setting_check import checked_settings
from onboard.control.setting_table import ControllerConfigError


@dataclass(frozen=True, slots=True)
class GainsFile:
    """The parsed content of a gains file."""

    controller: str
    preset: str
    settings: dict[str, Any]


def load_gains_file(path: str | Path) -> GainsFile:
    """Parse and check a gains file; raises :class:`ControllerConfigError` naming the file and
    the fault."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ControllerConfigError(f"cannot read gains file {path}: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise ControllerConfigError(f"gains file {path} is not UTF-8 text (byte {exc.start}): "
                                    "a TOML file is expected") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ControllerConfigError(f"gains file {path} is not valid TOML: {exc}") from exc
    unknown = sorted(set(data) - {"controller", "preset", "gains", "variant", "meta"})
    if unknown:
        raise ControllerConfigError(f"gains file {path}: unknown key(s) {', '.join(unknown)}")
    controller = data.get("controller")
    if not isinstance(controller, str):
        raise ControllerConfigError(f"gains file {path}: 'controller' (a string) is required")
    settings: dict[str, Any] = {}
    for table in ("gains", "variant"):
        section = data.get(table, {})
        if not isinstance(section, dict):
            raise ControllerConfigError(f"gains file {path}: [{table}] must be a table")
        for key, value in section.items():
            settings[key] = _frozen(value)
    preset = data.get("preset", "default")
    if not isinstance(preset, str):
        raise ControllerConfigError(f"gains file {path}: 'preset' must be a string")
    try:
        settings = checked_settings(controller, settings, preset)
    except ControllerConfigError as exc:
        raise ControllerConfigError(f"gains file {path}: {exc}") from None
    return GainsFile(controller, preset, settings)


def _frozen(value: Any) -> Any:
    """TOML tables and arrays as hashable tuples (variant options are ``(key, value)`` pairs)."""
    if isinstance(value, dict):
        return tuple((k, _frozen(v)) for k, v in value.items())
    if isinstance(value, list):
        return tuple(_frozen(v) for v in value)
    return value
