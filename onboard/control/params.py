"""Controller parameters (``CTL_TYPE``, ``FAI_``, ``AHSMC_``, ``HSMC_``, ``PID_``) derived from the
controllers' gains dataclasses.

The tables below map each gains/variant field to a MAVLink name and give its range, units and
doc; DEFAULTS ARE NOT IN THE TABLES: they are read from each controller's ``PRESETS["default"]``
(and, for the fractional-operator options, from the operators' constructor signatures), so the
numbers live in one place. :func:`controller_params` refuses to build if a gains field has no row
(or a row names a field that does not exist), so a new gain cannot silently miss its parameter.

Ranges are sanity bounds against typos and sign errors (negative gains are refused), not a
stability proof: a zero where the law would divide by it or degenerate is excluded by a small
positive minimum; cross-field constraints (HSMC's denominator guard, AHSMC ``eta <= eta_max``) are
checked when the controller is built (:func:`make_controller_from_params` -> ConfigError).
Presets are not a parameter: :func:`preset_params` gives a preset as parameter values (save them
as a parameter file, or ``set`` them).
"""

from __future__ import annotations

import inspect
import typing
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from onboard.control import ahsmc, faihsmc, hsmc, pid
from onboard.control.base import Controller
from onboard.control.registry import CONTROLLER_NAMES, ControllerConfigError, make_controller
from onboard.errors import ConfigError
from onboard.fractional import METHODS
from onboard.fractional.cfe import MAX_CFE_ORDER
from onboard.model import BYQ_GS, RobotParams
from onboard.params import Param, ParamStore

CTL_TYPE = "CTL_TYPE"
CTL_TYPES: tuple[str, ...] = ("fai-hsmc", "ahsmc", "hsmc", "pid")  # value -> name; never reorder
PREFIXES: Mapping[str, str] = {
    "fai-hsmc": "FAI_", "ahsmc": "AHSMC_", "hsmc": "HSMC_", "pid": "PID_",
}


@dataclass(frozen=True, slots=True)
class GainRow:
    """A float gain field -> ``PREFIX + suffix`` with range ``[min, max]``."""

    field: str
    suffix: str
    min: float
    max: float
    units: str
    doc: str


@dataclass(frozen=True, slots=True)
class EnumRow:
    """A string variant field -> integer parameter; value ``i`` selects ``choices[i]``."""

    field: str
    suffix: str
    choices: tuple[Any, ...]
    doc: str
    labels: tuple[str, ...] = ()  # doc text per valid choice (default: the choice itself)


@dataclass(frozen=True, slots=True)
class OptionRow:
    """A fractional-operator option (``FaiHsmcVariant.fractional_options``) of one method;
    default from the operator's constructor signature."""

    method: str
    option: str
    suffix: str
    min: float
    max: float
    units: str
    doc: str
    integer: bool


_HSMC_ROWS: tuple[GainRow, ...] = (
    GainRow("c1_per_s", "C1", 0.01, 20.0, "1/s", "position surface slope: s1 = c1 e1 + e2"),
    GainRow("c2_per_s", "C2", 0.01, 100.0, "1/s", "swing surface slope: s2 = c2 e3 + e4"),
    GainRow("a_rad_per_m", "A", 0.01, 30.0, "rad/m",
            "weight of s1 in S = a s1 + s2 (too large is refused by the denominator guard)"),
    GainRow("k_per_s", "K", 0.0, 50.0, "1/s", "reaching rate k of S' = -k S - eta sat(S/Phi)"),
    GainRow("eta_rad_s2", "ETA", 0.0, 50.0, "rad/s/s", "switching gain eta"),
    GainRow("layer_rad_s", "LAYER", 0.0, 10.0, "rad/s",
            "boundary layer Phi of sat(S/Phi); 0 = pure sgn"),
    GainRow("den_min_rad_s2_nm", "DEN_MIN", 0.01, 10.0, "rad/s/s/N.m",
            "floor of the control denominator a g1 + g2"),
)
_AHSMC_ROWS: tuple[GainRow, ...] = (
    *(r for r in _HSMC_ROWS if r.field not in ("eta_rad_s2", "layer_rad_s")),
    GainRow("eta_rad_s2", "ETA", 0.0, 50.0, "rad/s/s",
            "initial switching gain estimate eta_hat (<= ETA_MAX)"),
    GainRow("layer_rad_s", "LAYER", 0.001, 10.0, "rad/s",
            "boundary layer Phi; adaptation runs only outside it"),
    GainRow("gamma_per_s2", "GAMMA", 0.0, 20.0, "1/s/s",
            "adaptation rate: eta_hat' = gamma max(|S| - Phi, 0)"),
    GainRow("eta_max_rad_s2", "ETA_MAX", 0.0, 100.0, "rad/s/s", "upper bound of eta_hat"),
)
_PID_ROWS: tuple[GainRow, ...] = (
    GainRow("kx_per_s", "KX", 0.0, 10.0, "1/s", "position error -> speed command"),
    GainRow("ka_per_s", "KA", 0.01, 50.0, "1/s", "speed error -> reference acceleration"),
    GainRow("accel_max_m_s2", "ACC_MAX", 0.1, 10.0, "m/s/s", "reference acceleration limit"),
    GainRow("speed_max_m_s", "SPD_MAX", 0.1, 20.0, "m/s", "speed command limit"),
    GainRow("kp_rad_s_m", "KP", 0.0, 5.0, "rad.s/m", "speed error -> lean (proportional)"),
    GainRow("ki_rad_m", "KI", 0.0, 5.0, "rad/m", "speed error -> lean (integral)"),
    GainRow("i_max_rad", "I_MAX", 0.0, 1.5, "rad", "speed integrator limit"),
    GainRow("lean_max_rad", "LEAN_MAX", 0.05, 1.5, "rad", "lean (pendulum angle) command limit"),
    GainRow("kp_phi_nm_rad", "KP_PHI", 0.0, 200.0, "N.m/rad", "pendulum angle P gain"),
    GainRow("kd_phi_nm_s_rad", "KD_PHI", 0.0, 50.0, "N.m.s/rad", "pendulum rate D gain"),
)
_FAI_ROWS: tuple[GainRow, ...] = (
    GainRow("k1", "K1", 0.01, 20.0, "1/s", "position surface gain k1 (eq. 21; s^-alpha)"),
    GainRow("k2", "K2", 0.01, 20.0, "1/s", "swing surface gain k2 (eq. 21; s^-alpha)"),
    GainRow("c1", "C1", 0.01, 50.0, "", "weight of S1' in S = c1 S1' + c2 S2' (eq. 30)"),
    GainRow("c2", "C2", 0.01, 50.0, "", "weight of S2' in S (eq. 30)"),
    GainRow("eps1", "EPS1", 0.0, 100.0, "1/s", "exponential reaching rate (eq. 32)"),
    GainRow("eps2", "EPS2", 0.0, 100.0, "", "constant reaching gain (eq. 32, tanh)"),
    GainRow("rho1", "RHO1", 0.0, 200.0, "", "adaptation rate of mu1 (eq. 28)"),
    GainRow("rho2", "RHO2", 0.0, 200.0, "", "adaptation rate of mu2 (eq. 28)"),
    GainRow("kappa1", "KAPPA1", 0.0, 200.0, "", "adaptation rate of eta1 (eq. 28)"),
    GainRow("kappa2", "KAPPA2", 0.0, 200.0, "", "adaptation rate of eta2 (eq. 28)"),
    GainRow("alpha", "ALPHA", 0.05, 1.0, "", "fractional order (1 = integer surfaces, eq. 20)"),
    GainRow("sat_boundary", "SAT_BND", 0.001, 10.0, "", "boundary varpi of sat (eq. 42)"),
    GainRow("mu_max", "MU_MAX", 0.0, 100.0, "", "projection bound of mu_i"),
    GainRow("eta_max", "ETA_MAX", 0.0, 100.0, "", "projection bound of eta_i"),
    GainRow("mu0", "MU0", 0.0, 100.0, "", "initial (or fixed, adaptation off) mu_i"),
    GainRow("eta0", "ETA0", 0.0, 100.0, "", "initial (or fixed, adaptation off) eta_i"),
    GainRow("adapt_deadzone", "ADAPT_DZ", 0.0, 100.0, "", "adaptation dead zone Phi on S "
            "(laws use S - Phi sat(S/Phi)); 0 off"),
    GainRow("leak_per_s", "LEAK", 0.0, 10.0, "1/s", "leakage sigma of the adaptive laws "
            "(- sigma (mu_i - mu0)); 0 off"),
)
_FAI_ENUMS: tuple[EnumRow, ...] = (  # choice order is the wire value: append, never reorder
    EnumRow("fractional", "FRAC", ("cfe", "oustaloup", "gl"), "fractional operator"),
    EnumRow("torque_solve", "SOLVE", ("current", "previous"), "torque used in e''"),
    EnumRow("adaptation", "ADAPT", ("lyapunov", "printed", "off"), "adaptive law"),
    EnumRow("feedforward", "FF", ("model", "printed", "off"), "friction feed-forward"),
    EnumRow("balance", "BALANCE", ("drag", "rolling", "printed"), "balance angle phi_d"),
    EnumRow("switching", "SWITCH", ("smooth", "sign"), "switching function"),
    EnumRow("gravity_factor", "GRAV", (None, 1.0, 2.0), "gravity factor of the model",
            ("correct", "as printed")),
)
_FAI_OPTIONS: tuple[OptionRow, ...] = (
    OptionRow("cfe", "cfe_order", "CFE_ORD", 1, MAX_CFE_ORDER, "", "CFE approximation order", True),
    OptionRow("oustaloup", "n", "OUST_N", 1, 20, "", "Oustaloup pole-zero pairs per side", True),
    OptionRow("gl", "memory_s", "GL_MEM", 0.01, 10.0, "s", "Grunwald-Letnikov memory", False),
)
_GAIN_ROWS: Mapping[str, tuple[GainRow, ...]] = {
    "fai-hsmc": _FAI_ROWS, "ahsmc": _AHSMC_ROWS, "hsmc": _HSMC_ROWS, "pid": _PID_ROWS,
}
_GAINS_TYPES: Mapping[str, type] = {
    "fai-hsmc": faihsmc.FaiHsmcGains, "ahsmc": ahsmc.AhsmcGains,
    "hsmc": hsmc.HsmcGains, "pid": pid.PidGains,
}
_FAI_VARIANT_OPTIONS_FIELD = "fractional_options"


def controller_params() -> list[Param]:
    """``CTL_TYPE`` and every controller's parameters, defaults from the "default" presets."""
    _check_coverage()
    out = [
        Param(CTL_TYPE, 0, 0, len(CTL_TYPES) - 1, "", "controller: " + _enum_doc(CTL_TYPES),
              integer=True, structural=True),
    ]
    for controller in CTL_TYPES:
        defaults = preset_params(controller, "default")
        out.extend(_declare(controller, defaults))
    return out


def param_fields(controller: str) -> dict[str, str]:
    """``{parameter name: settings key}`` of ``controller`` (gains, variant, operator option)."""
    prefix = PREFIXES[_known(controller)]
    out = {prefix + r.suffix: r.field for r in _GAIN_ROWS[controller]}
    if controller == "fai-hsmc":
        out.update({prefix + r.suffix: r.field for r in _FAI_ENUMS})
        out.update({prefix + r.suffix: f"{r.method}.{r.option}" for r in _FAI_OPTIONS})
    return out


def preset_params(controller: str, preset: str = "default") -> dict[str, float]:
    """The parameter values of a built-in preset (``CTL_TYPE`` included)."""
    _known(controller)
    prefix = PREFIXES[controller]
    values: dict[str, float] = {CTL_TYPE: float(CTL_TYPES.index(controller))}
    if controller == "fai-hsmc":
        config = _preset(faihsmc.PRESETS, controller, preset)
        gains, variant = config.gains, config.variant
        for e in _FAI_ENUMS:
            values[prefix + e.suffix] = float(e.choices.index(getattr(variant, e.field)))
        options = dict(variant.fractional_options)
        for o in _FAI_OPTIONS:
            values[prefix + o.suffix] = float(options.get(o.option, _option_default(o)))
    else:
        gains = _preset(_baseline_presets(controller), controller, preset)
    for r in _GAIN_ROWS[controller]:
        values[prefix + r.suffix] = float(getattr(gains, r.field))
    return values


def settings_from_params(store: ParamStore, controller_name: str) -> dict[str, Any]:
    """``make_controller`` settings for ``controller_name`` from the values in ``store``.
    Fractional-operator options are passed only for the selected method and only when they
    differ from the operator's default (so the default store rebuilds the preset exactly)."""
    prefix = PREFIXES[_known(controller_name)]
    settings: dict[str, Any] = {
        r.field: store.get(prefix + r.suffix) for r in _GAIN_ROWS[controller_name]
    }
    if controller_name == "fai-hsmc":
        for e in _FAI_ENUMS:
            settings[e.field] = e.choices[int(store.get(prefix + e.suffix))]
        options = []
        for o in _FAI_OPTIONS:
            value = store.get(prefix + o.suffix)
            if o.method == settings["fractional"] and value != _option_default(o):
                options.append((o.option, int(value) if o.integer else value))
        settings[_FAI_VARIANT_OPTIONS_FIELD] = tuple(options)
    return settings


def params_from_settings(
    controller: str, settings: Mapping[str, Any], preset: str = "default"
) -> dict[str, float]:
    """The parameter values (``CTL_TYPE`` included) for ``make_controller(controller,
    preset=preset, settings=settings)``: the inverse of :func:`settings_from_params` (a gains
    file -> a parameter file). ConfigError names a setting that has no parameter (e.g. an
    Oustaloup ``band_rad_s``) or a variant value no parameter value selects."""
    prefix = PREFIXES[_known(controller)]
    values = preset_params(controller, preset)
    gains = {r.field: r for r in _GAIN_ROWS[controller]}
    enums = {e.field: e for e in _FAI_ENUMS} if controller == "fai-hsmc" else {}
    for key, value in settings.items():
        if key in gains:
            values[prefix + gains[key].suffix] = float(value)
        elif key in enums:
            row = enums[key]
            if value not in row.choices or value is None:
                raise ConfigError(f"{controller} {key} = {value!r} has no {prefix}{row.suffix}")
            values[prefix + row.suffix] = float(row.choices.index(value))
        elif key != _FAI_VARIANT_OPTIONS_FIELD or not enums:
            raise ConfigError(f"{controller} setting {key!r} has no onboard parameter")
    if enums and _FAI_VARIANT_OPTIONS_FIELD in settings:
        method = settings.get("fractional", faihsmc.PRESETS[preset].variant.fractional)
        rows = {o.option: o for o in _FAI_OPTIONS if o.method == method}
        for option, value in settings[_FAI_VARIANT_OPTIONS_FIELD]:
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


# --- internals ----------------------------------------------------------------------------------
def _declare(controller: str, defaults: Mapping[str, float]) -> list[Param]:
    prefix = PREFIXES[controller]
    out = [
        Param(prefix + r.suffix, defaults[prefix + r.suffix], r.min, r.max, r.units, r.doc)
        for r in _GAIN_ROWS[controller]
    ]
    if controller == "fai-hsmc":
        for e in _FAI_ENUMS:
            valid = [i for i, c in enumerate(e.choices) if c is not None]
            out.append(Param(prefix + e.suffix, defaults[prefix + e.suffix], min(valid),
                             max(valid), "", f"{e.doc}: {_enum_doc(e.choices, e.labels)}",
                             integer=True, structural=True))
        for o in _FAI_OPTIONS:
            out.append(Param(prefix + o.suffix, defaults[prefix + o.suffix], o.min, o.max,
                             o.units, f"{o.doc} (FAI_FRAC = {o.method})", integer=o.integer,
                             structural=True))
    return out


def _enum_doc(choices: tuple[Any, ...], labels: tuple[str, ...] = ()) -> str:
    """``"0 cfe, 1 oustaloup, 2 gl"`` (ArduPilot's @Values), skipping unused values."""
    valid = [(i, c) for i, c in enumerate(choices) if c is not None]
    names = labels or tuple(str(c) for _i, c in valid)
    return ", ".join(f"{i} {name}" for (i, _c), name in zip(valid, names, strict=True))


def _option_default(row: OptionRow) -> float:
    value = inspect.signature(METHODS[row.method]).parameters[row.option].default
    return float(value)


def _baseline_presets(controller: str) -> Mapping[str, Any]:
    presets: dict[str, Mapping[str, Any]] = {
        "ahsmc": ahsmc.PRESETS, "hsmc": hsmc.PRESETS, "pid": pid.PRESETS,
    }
    return presets[controller]


def _preset(presets: Mapping[str, Any], controller: str, preset: str) -> Any:
    try:
        return presets[preset]
    except KeyError:
        raise ConfigError(
            f"unknown preset {preset!r} for {controller}: choose from {', '.join(presets)}"
        ) from None


def _known(controller: str) -> str:
    if controller not in PREFIXES:
        raise ConfigError(f"unknown controller {controller!r}: choose from {', '.join(CTL_TYPES)}")
    return controller


def _check_coverage() -> None:
    """Every gains field (and F-AIHSMC variant field) has exactly one row, and vice versa."""
    if CTL_TYPES != CONTROLLER_NAMES:
        raise RuntimeError(f"CTL_TYPES {CTL_TYPES} disagree with the registry {CONTROLLER_NAMES}")
    for controller, rows in _GAIN_ROWS.items():
        _same(controller, {f.name for f in fields(_GAINS_TYPES[controller])},
              [r.field for r in rows])
    variant = {f.name for f in fields(faihsmc.FaiHsmcVariant)} - {_FAI_VARIANT_OPTIONS_FIELD}
    _same("fai-hsmc variant", variant, [e.field for e in _FAI_ENUMS])
    hints = typing.get_type_hints(faihsmc.FaiHsmcVariant)
    for e in _FAI_ENUMS:
        if typing.get_origin(hints[e.field]) is typing.Literal:
            _same(f"FAI_{e.suffix} choices", set(typing.get_args(hints[e.field])),
                  [c for c in e.choices if c is not None])
    if {o.method for o in _FAI_OPTIONS} - set(METHODS):
        raise RuntimeError("a fractional option row names an unknown method")


def _same(what: str, declared: set[str], rows: list[str]) -> None:
    if len(rows) != len(set(rows)) or declared != set(rows):
        raise RuntimeError(
            f"{what} parameter table out of date: missing {sorted(declared - set(rows))}, "
            f"stale {sorted(set(rows) - declared)}, rows {len(rows)}"
        )
