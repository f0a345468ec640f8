"""Controller settings checked against their onboard parameter declarations.

Every path that configures a controller (``--set``, gains files, the tuner, the parameter store)
goes through :func:`checked_settings`: each value is parsed to its field's type (a finite number,
a whole number, one of the choices, a table of operator options) and must lie in the range of
the parameter :func:`~onboard.control.setting_table.declared_params` declares for it. A refusal
is ONE line naming the controller, the setting, the value and what is allowed (range and units,
or the choices). :func:`setting_from_text` turns the text of ``--set NAME=VALUE`` into that type.
"""

from __future__ import annotations

import json
import math
import numbers
import tomllib
from collections.abc import Mapping, Sequence
from typing import Any

from onboard.control.setting_table import (
    FAI_BANDS,
    FAI_ENUMS,
    FAI_OPTIONS,
    GAIN_ROWS,
    OPTIONS_FIELD,
    PREFIXES,
    BandRow,
    ControllerConfigError,
    EnumRow,
    declared_params,
    known_controller,
    preset_of,
)
from onboard.params import Param

_SHOWN_MAX_CHARS = 40


def setting_names(controller: str) -> tuple[str, ...]:
    """The names ``settings`` may hold for ``controller``, in table order."""
    names = tuple(r.field for r in GAIN_ROWS[known_controller(controller)])
    if controller == "fai-hsmc":
        names += tuple(e.field for e in FAI_ENUMS) + (OPTIONS_FIELD,)
    return names


def checked_settings(
    controller: str, settings: Mapping[str, Any], preset: str = "default"
) -> dict[str, Any]:
    """``settings`` with every value parsed to its field's type and checked against its
    parameter's range; ControllerConfigError (one line) for an unknown controller, preset or
    name, or a refused value. Operator options are checked for the method ``settings`` (or,
    without ``fractional``, the preset) selects."""
    base = preset_of(controller, preset)
    names = setting_names(controller)
    unknown = [key for key in settings if key not in names]
    if unknown:
        raise ControllerConfigError(
            f"unknown {controller} setting(s) {', '.join(_shown(k) for k in unknown)}; "
            f"valid: {', '.join(names)}"
        )
    params = {p.name: p for p in declared_params(controller)}
    prefix = PREFIXES[controller]
    out: dict[str, Any] = {}
    for row in GAIN_ROWS[controller]:
        if row.field in settings:
            param = params[prefix + row.suffix]
            out[row.field] = _number(controller, row.field, settings[row.field], param)
    for enum in FAI_ENUMS if controller == "fai-hsmc" else ():
        if enum.field in settings:
            param = params[prefix + enum.suffix]
            out[enum.field] = _choice(controller, enum, settings[enum.field], param)
    if OPTIONS_FIELD in settings:
        method = out.get("fractional", base.variant.fractional)
        out[OPTIONS_FIELD] = _options(controller, method, settings[OPTIONS_FIELD], params)
    return {key: out[key] for key in settings}


def setting_from_text(controller: str, key: str, text: str) -> Any:
    """The value of ``--set key=text`` as its field's type: a number for a gain (``"abc"``
    stays text and is refused by :func:`checked_settings`), the text for a choice (quotes
    optional), a table (TOML inline table or JSON object) for the operator options."""
    text = text.strip()
    if controller == "fai-hsmc" and key == OPTIONS_FIELD:
        return _table_from_text(text)
    if controller == "fai-hsmc" and key in {e.field for e in FAI_ENUMS if e.suffix != "GRAV"}:
        return text[1:-1] if len(text) >= 2 and text[0] == text[-1] and text[0] in "'\"" else text
    try:
        return float(text)
    except ValueError:
        return text


# --- one value ----------------------------------------------------------------------------------
def _number(controller: str, key: str, value: Any, param: Param) -> float | int:
    """``value`` as a float (an int for an integer parameter) inside ``param``'s range."""
    if _is_number(value) and not param.check(value):
        return int(value) if param.integer else float(value)
    kind = "a whole number" if param.integer else "a number"
    units = f" {param.units}" if param.units else ""
    raise ControllerConfigError(
        f"{controller} setting {key} = {_shown(value)}: must be {kind} in "
        f"[{param.min:g}, {param.max:g}]{units} (as parameter {param.name})"
    )


def _choice(controller: str, row: EnumRow, value: Any, param: Param) -> Any:
    """``value`` if it is one of ``row``'s choices (a number for the gravity factor)."""
    valid = [c for c in row.choices if c is not None]
    for choice in valid:
        if type(value) is type(choice) and value == choice:
            return choice
        if isinstance(choice, float) and _is_number(value) and value == choice:
            return choice
    raise ControllerConfigError(
        f"{controller} setting {row.field} = {_shown(value)}: must be one of "
        f"{', '.join(f'{c:g}' if isinstance(c, float) else str(c) for c in valid)} "
        f"(as parameter {param.name})"
    )


def _options(
    controller: str, method: str, value: Any, params: Mapping[str, Param]
) -> tuple[tuple[str, Any], ...]:
    """The operator options of ``method`` as ``(key, value)`` pairs, each value checked."""
    rows = {o.option: params[PREFIXES[controller] + o.suffix]
            for o in FAI_OPTIONS if o.method == method}
    bands = {b.option: b for b in FAI_BANDS if b.method == method}
    valid = ", ".join((*rows, *bands)) or "none"
    pairs = _pairs(value)
    if pairs is None:
        raise ControllerConfigError(
            f"{controller} setting {OPTIONS_FIELD} = {_shown(value)}: must be a table of "
            f"{method} operator options ({valid})"
        )
    out: list[tuple[str, Any]] = []
    for key, item in pairs:
        name = f"{OPTIONS_FIELD}.{key}"
        if key in rows:
            out.append((key, _number(controller, name, item, rows[key])))
        elif key in bands:
            out.append((key, _band(controller, name, item, bands[key])))
        else:
            raise ControllerConfigError(
                f"{controller} setting {OPTIONS_FIELD}: {_shown(key)} is not an option of the "
                f"{method} operator; valid: {valid}"
            )
    if len({k for k, _v in out}) != len(out):
        raise ControllerConfigError(f"{controller} setting {OPTIONS_FIELD}: an option is "
                                    "given twice")
    return tuple(out)


def _band(controller: str, key: str, value: Any, row: BandRow) -> tuple[float, float]:
    """``(low, high)`` with ``row.min <= low``, ``high <= row.max``, ``high >= ratio low``."""
    if (isinstance(value, Sequence) and not isinstance(value, str) and len(value) == 2
            and all(_is_number(v) and row.min <= v <= row.max for v in value)
            and value[1] >= row.min_ratio * value[0]):
        return float(value[0]), float(value[1])
    raise ControllerConfigError(
        f"{controller} setting {key} = {_shown(value)}: must be two numbers low, high in "
        f"[{row.min:g}, {row.max:g}] {row.units} with high >= {row.min_ratio:g} low "
        "(no onboard parameter)"
    )


# --- helpers ------------------------------------------------------------------------------------
def _is_number(value: Any) -> bool:
    """A finite real number that fits a float (not a bool)."""
    if not isinstance(value, numbers.Real) or isinstance(value, bool):
        return False
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False


def _pairs(value: Any) -> list[tuple[str, Any]] | None:
    """A mapping or a sequence of ``(str, value)`` pairs as a list of pairs, else None."""
    if isinstance(value, Mapping):
        value = list(value.items())
    if isinstance(value, str) or not isinstance(value, Sequence):
        return None
    pairs = []
    for item in value:
        if not (isinstance(item, Sequence) and not isinstance(item, str) and len(item) == 2
                and isinstance(item[0], str)):
            return None
        pairs.append((item[0], item[1]))
    return pairs


def _table_from_text(text: str) -> Any:
    """A JSON object or a TOML inline table (``{ n = 5 }``) as a mapping; else the text."""
    try:
        return json.loads(text)
    except ValueError:
        pass
    try:
        document = tomllib.loads(f"value = {text}")
    except tomllib.TOMLDecodeError:
        return text
    return document["value"] if set(document) == {"value"} else text


def _shown(value: Any) -> str:
    """``repr(value)`` cut to a readable length."""
    text = repr(value)
    return text if len(text) <= _SHOWN_MAX_CHARS else text[: _SHOWN_MAX_CHARS - 3] + "..."
