"""The one table of controller settings: for every gains and variant field of every controller,
its onboard parameter (``PREFIX + suffix``), type, range and units.

The parameter store declares the ``FAI_``, ``AHSMC_``, ``HSMC_`` and ``PID_`` parameters from
these rows (:func:`declared_params`, served by :mod:`onboard.control.params`), and the desk, the
gains files and the tuner check every setting against the SAME declarations
(:mod:`onboard.control.setting_check`), so a value the robot would refuse is refused everywhere.
DEFAULTS ARE NOT IN THE ROWS: they are read from each controller's ``PRESETS["default"]`` (and, for
the fractional-operator options, from the operators' constructor signatures).
:func:`check_coverage` refuses a gains field without a row (or a row naming no field), so a new
gain cannot silently miss its parameter or its range.

Ranges are sanity bounds against typos and sign errors (negative gains are refused), not a
stability proof: a zero where the law would divide by it or degenerate is excluded by a small
positive minimum; cross-field constraints (HSMC's denominator guard, AHSMC ``eta <= eta_max``) are
checked when the controller is built. Every bound of every numeric row, alone over the default
preset, runs the paper's experiment 1 without an error or a non-finite torque; stability still
depends on the whole gain set (with the default's other gains the robot is lost from ``k1`` 2.5,
``k2`` below 0.72, HSMC ``c1_per_s`` 6 or ``c2_per_s`` below 1.5: tuning, not a range).
"""

from __future__ import annotations

import inspect
import typing
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from onboard.control import ahsmc, faihsmc, hsmc, pid
from onboard.fractional import METHODS
from onboard.fractional.cfe import MAX_CFE_ORDER
from onboard.params import Param
from onboard.support.errors import ConfigError

PREFIXES: Mapping[str, str] = {
    "fai-hsmc": "FAI_", "ahsmc": "AHSMC_", "hsmc": "HSMC_", "pid": "PID_",
}
OPTIONS_FIELD = "fractional_options"
"""The F-AIHSMC variant field holding the fractional operator's options as ``(key, value)``."""


class ControllerConfigError(ConfigError, ValueError):
    """An unknown controller, preset or setting, or a refused value (one line saying which,
    the value and what is allowed)."""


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
    """A variant field -> integer parameter; value ``i`` selects ``choices[i]`` (``None``: a
    value no longer in use)."""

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


@dataclass(frozen=True, slots=True)
class BandRow:
    """A ``(low, high)`` operator option with no onboard parameter (desk and gains files only):
    both ends in ``[min, max]``, ``high >= min_ratio * low`` (a narrower band approximates
    nothing: at 1.0001 the operator is a constant gain, and (99999, 1e5) rad/s lost the robot)."""

    method: str
    option: str
    min: float
    max: float
    units: str
    doc: str
    min_ratio: float = 10.0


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
FAI_ENUMS: tuple[EnumRow, ...] = (  # choice order is the wire value: append, never reorder
    EnumRow("fractional", "FRAC", ("cfe", "oustaloup", "gl"), "fractional operator"),
    EnumRow("torque_solve", "SOLVE", ("current", "previous"), "torque used in e''"),
    EnumRow("adaptation", "ADAPT", ("lyapunov", "printed", "off"), "adaptive law"),
    EnumRow("feedforward", "FF", ("model", "printed", "off"), "friction feed-forward"),
    EnumRow("balance", "BALANCE", ("drag", "rolling", "printed"), "balance angle phi_d"),
    EnumRow("switching", "SWITCH", ("smooth", "sign"), "switching function"),
    EnumRow("gravity_factor", "GRAV", (None, 1.0, 2.0), "gravity factor of the model",
            ("correct", "as printed")),
    EnumRow("second_layer", "LAYER2", ("derivative", "d-alpha"), "second layer: S_i' (eq. 30) "
            "or D^alpha S_i"),
    EnumRow("implementation", "IMPL", ("python", "compiled"), "step: the Python form or the "
            "compiled kernel (alpha = 1, smooth, lyapunov, current; else Python)"),
)
FAI_OPTIONS: tuple[OptionRow, ...] = (
    OptionRow("cfe", "cfe_order", "CFE_ORD", 1, MAX_CFE_ORDER, "", "CFE approximation order", True),
    OptionRow("oustaloup", "n", "OUST_N", 1, 20, "", "Oustaloup pole-zero pairs per side", True),
    OptionRow("oustaloup", "w_low_rad_s", "OUST_WLO", 1e-4, 10.0, "rad/s",
              "Oustaloup lower band edge (upper: 2 pi / T)", False),
    OptionRow("gl", "memory_s", "GL_MEM", 0.01, 30.0, "s", "Grunwald-Letnikov memory", False),
)
FAI_BANDS: tuple[BandRow, ...] = (
    BandRow("oustaloup", "band_rad_s", 1e-4, 1e5, "rad/s", "Oustaloup design band (w_low, w_high)"),
)
GAIN_ROWS: Mapping[str, tuple[GainRow, ...]] = {
    "fai-hsmc": _FAI_ROWS, "ahsmc": _AHSMC_ROWS, "hsmc": _HSMC_ROWS, "pid": _PID_ROWS,
}
_GAINS_TYPES: Mapping[str, type] = {
    "fai-hsmc": faihsmc.FaiHsmcGains, "ahsmc": ahsmc.AhsmcGains,
    "hsmc": hsmc.HsmcGains, "pid": pid.PidGains,
}


def known_controller(controller: str) -> str:
    """``controller`` itself, or ControllerConfigError listing the controllers."""
    if controller not in PREFIXES:
        raise ControllerConfigError(
            f"unknown controller {controller!r}: choose from {', '.join(PREFIXES)}"
        )
    return controller


def presets_of(controller: str) -> Mapping[str, Any]:
    """The built-in presets of ``controller`` (gains dataclasses; FaiHsmcConfig for fai-hsmc)."""
    presets: dict[str, Mapping[str, Any]] = {
        "fai-hsmc": faihsmc.PRESETS, "ahsmc": ahsmc.PRESETS, "hsmc": hsmc.PRESETS,
        "pid": pid.PRESETS,
    }
    return presets[known_controller(controller)]


def preset_of(controller: str, preset: str) -> Any:
    """Preset ``preset`` of ``controller``; ControllerConfigError listing the presets."""
    presets = presets_of(controller)
    try:
        return presets[preset]
    except (KeyError, TypeError):
        raise ControllerConfigError(
            f"unknown preset {preset!r} for {controller}: choose from {', '.join(presets)}"
        ) from None


def option_default(row: OptionRow) -> float:
    """The operator's own default for option ``row``."""
    value = inspect.signature(METHODS[row.method]).parameters[row.option].default
    return float(value)


def preset_params(controller: str, preset: str = "default") -> dict[str, float]:
    """The parameter values of a built-in preset (without ``CTL_TYPE``)."""
    prefix = PREFIXES[known_controller(controller)]
    values: dict[str, float] = {}
    config = preset_of(controller, preset)
    gains = config
    if controller == "fai-hsmc":
        gains, variant = config.gains, config.variant
        for e in FAI_ENUMS:
            values[prefix + e.suffix] = float(e.choices.index(getattr(variant, e.field)))
        options = dict(variant.fractional_options)
        for o in FAI_OPTIONS:
            values[prefix + o.suffix] = float(options.get(o.option, option_default(o)))
    for r in GAIN_ROWS[controller]:
        values[prefix + r.suffix] = float(getattr(gains, r.field))
    return values


def declared_params(controller: str) -> list[Param]:
    """The parameters of ``controller`` (gains, variant choices, operator options), defaults
    from its "default" preset."""
    prefix = PREFIXES[known_controller(controller)]
    defaults = preset_params(controller, "default")
    out = [
        Param(prefix + r.suffix, defaults[prefix + r.suffix], r.min, r.max, r.units, r.doc)
        for r in GAIN_ROWS[controller]
    ]
    if controller == "fai-hsmc":
        for e in FAI_ENUMS:
            valid = [i for i, c in enumerate(e.choices) if c is not None]
            out.append(Param(prefix + e.suffix, defaults[prefix + e.suffix], min(valid),
                             max(valid), "", f"{e.doc}: {enum_doc(e.choices, e.labels)}",
                             integer=True, structural=True))  # swap the law: not while armed
        for o in FAI_OPTIONS:
            out.append(Param(prefix + o.suffix, defaults[prefix + o.suffix], o.min, o.max,
                             o.units, f"{o.doc} (FAI_FRAC = {o.method})", integer=o.integer,
                             structural=True))
    return out


def enum_doc(choices: tuple[Any, ...], labels: tuple[str, ...] = ()) -> str:
    """``"0 cfe, 1 oustaloup, 2 gl"`` (ArduPilot's @Values), skipping unused values."""
    valid = [(i, c) for i, c in enumerate(choices) if c is not None]
    names = labels or tuple(str(c) for _i, c in valid)
    return ", ".join(f"{i} {name}" for (i, _c), name in zip(valid, names, strict=True))


def check_coverage() -> None:
    """Every gains field (and F-AIHSMC variant field) has exactly one row, and vice versa."""
    for controller, rows in GAIN_ROWS.items():
        _same(controller, {f.name for f in fields(_GAINS_TYPES[controller])},
              [r.field for r in rows])
    variant = {f.name for f in fields(faihsmc.FaiHsmcVariant)} - {OPTIONS_FIELD}
    _same("fai-hsmc variant", variant, [e.field for e in FAI_ENUMS])
    hints = typing.get_type_hints(faihsmc.FaiHsmcVariant)
    for e in FAI_ENUMS:
        if typing.get_origin(hints[e.field]) is typing.Literal:
            _same(f"FAI_{e.suffix} choices", set(typing.get_args(hints[e.field])),
                  [c for c in e.choices if c is not None])
    option_rows: tuple[OptionRow | BandRow, ...] = (*FAI_OPTIONS, *FAI_BANDS)
    for method, operator in METHODS.items():
        options = set(inspect.signature(operator).parameters) - {"self", "order", "dt_s"}
        _same(f"{method} options", options, [r.option for r in option_rows if r.method == method])
    if {o.method for o in option_rows} - set(METHODS):
        raise RuntimeError("a fractional option row names an unknown method")


def _same(what: str, declared: set[str], rows: list[str]) -> None:
    if len(rows) != len(set(rows)) or declared != set(rows):
        raise RuntimeError(
            f"{what} parameter table out of date: missing {sorted(declared - set(rows))}, "
            f"stale {sorted(set(rows) - declared)}, rows {len(rows)}"
        )
