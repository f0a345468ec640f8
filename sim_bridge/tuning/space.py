"""The search space of each controller: bounded gains, most of them log-scaled, around the
"default" presets.

The optimiser works on a vector of coordinates, one per :class:`Dim`: ``log10(value)`` for a
log-scaled gain (a factor of 10 either side of the preset costs the same search effort as a
factor of 10 below it), the value itself for a linear one, an integer for a count and the index
for a choice. :meth:`Space.decode` turns a coordinate vector into ``make_controller`` settings,
with every real value rounded to 6 significant digits, so the gains file written from it
reproduces the evaluated controller exactly (and survives REAL32 parameters). Fields not in the
space keep the preset's value.

Spaces (preset value in brackets; all bounds lie inside the onboard parameter ranges of
``onboard/control/params.py``):

- ``hsmc``: ``c1_per_s`` 0.1-5 (0.8), ``c2_per_s`` 2-100 (15), ``a_rad_per_m`` 0.5-20 (4.5;
  above ~30 the denominator guard refuses the gains), ``k_per_s`` 0.2-20 (2), ``eta_rad_s2``
  0.01-20 (1), ``layer_rad_s`` 0.05-5 (0.5). ``den_min`` is a guard, not a gain: fixed.
- ``ahsmc``: the HSMC space, ``eta_rad_s2`` being the initial estimate (clipped to
  ``eta_max``, which the controller requires), plus ``gamma_per_s2`` 0.02-10 (0.5) and
  ``eta_max_rad_s2`` 1-100 (10).
- ``pid``: ``kx`` 0.1-10 (1.2), ``ka`` 0.4-40 (4), ``accel_max`` 0.5-6 m/s^2 (3), ``kp``
  0.02-2.5 (0.25), ``ki`` 0.005-2 (0.1), ``i_max`` 0.03-1.5 rad (0.3), ``lean_max`` 0.3-1.5 rad
  linear (1.0), ``kp_phi`` 2-200 (20), ``kd_phi`` 0.4-40 (4). ``speed_max`` (8 m/s, Table 1) is
  a limit of the robot: fixed.
- ``fai-hsmc``: ``k1`` 0.07-7 (0.697), ``k2`` 0.2-20 (2.187), ``c1`` 0.5-50 (5.896), ``c2``
  0.3-50 (3.434), ``eps1`` 1-100 (10.1), ``eps2`` 0.01-10 (0.117), ``rho1``/``rho2``/``kappa1``/
  ``kappa2`` 1-200 (17.3/21.8/12.2/14.9), ``sat_boundary`` 0.01-1 (0.1); ``alpha`` in [0.5, 1]:
  its coordinate runs 0.5-1.03 and everything from 0.97 up is the integer law ``alpha = 1``
  (eq. 20, the preset), so the integer case holds 11 % of the range and stays reachable; the
  operator ``fractional`` in {cfe, oustaloup} with its approximation: ``cfe_order`` 1-5 (3),
  Oustaloup ``n`` 2-8 (5) and design band ``w_low`` 0.001-1 rad/s (0.01), ``w_high`` 100-3142
  rad/s (2 pi/T = 3142 at 500 Hz). Grunwald-Letnikov is left out: the lower edge of its band
  (0.64 rad/s with 2 s of memory) sits on the slow closed-loop pair (~0.6 rad/s) and longer
  memory costs a multiply-add per remembered sample. The projection bounds ``mu_max``,
  ``eta_max`` and the initial estimates stay at the preset's. With ``alpha = 1`` the operator is
  unused and the preset's is written. The Oustaloup band has no onboard parameter: the
  ``onboard`` space (``--out-parm``) keeps it at the operator's default.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any, Literal

import numpy as np

from onboard.control import ahsmc, faihsmc, hsmc, pid
from onboard.control.registry import CONTROLLER_NAMES, ControllerConfigError

Scale = Literal["log", "linear", "int", "choice"]
SIGNIFICANT_DIGITS = 6
ALPHA_INTEGER_FROM = 0.97
"""Decoded ``alpha`` at or above this is run as the integer law ``alpha = 1``."""
ALPHA_COORD_MAX = 1.03
FRACTIONAL_ALPHA_MAX = 0.95
"""``alpha``'s upper bound in a fractional-only search (below ``ALPHA_INTEGER_FROM``)."""
RATE_HZ = 500.0
OUSTALOUP_W_HIGH_MAX_RAD_S = 2.0 * math.pi * RATE_HZ
FRACTIONAL_CHOICES = ("cfe", "oustaloup")


@dataclass(frozen=True, slots=True)
class Dim:
    """One coordinate: a settings field (or an operator option) between ``low`` and ``high``
    (in the field's units, not log units). ``onboard``: it has an onboard parameter."""

    name: str
    low: float
    high: float
    scale: Scale = "log"
    choices: tuple[str, ...] = ()
    onboard: bool = True

    def bounds(self) -> tuple[float, float]:
        """The coordinate's bounds."""
        if self.scale == "log":
            return math.log10(self.low), math.log10(self.high)
        if self.scale == "choice":
            return 0.0, float(len(self.choices) - 1)
        return self.low, self.high

    def to_coord(self, value: Any) -> float:
        """The coordinate of a field value, clipped into the bounds."""
        if self.scale == "choice":
            return float(self.choices.index(value))
        coord = math.log10(float(value)) if self.scale == "log" else float(value)
        low, high = self.bounds()
        return min(max(coord, low), high)

    def from_coord(self, coord: float) -> Any:
        """The field value of a coordinate (rounded to 6 significant digits / an integer)."""
        low, high = self.bounds()
        coord = min(max(float(coord), low), high)
        if self.scale == "choice":
            return self.choices[int(round(coord))]
        if self.scale == "int":
            return int(round(coord))
        value = 10.0**coord if self.scale == "log" else coord
        return float(f"{value:.{SIGNIFICANT_DIGITS}g}")


Finish = Callable[["Space", dict[str, Any]], dict[str, Any]]


@dataclass(frozen=True, slots=True)
class Space:
    """The dimensions searched for ``controller`` starting from ``preset``; ``finish`` turns
    the decoded field values into ``make_controller`` settings (a module-level function, so a
    space pickles to worker processes)."""

    controller: str
    dims: tuple[Dim, ...]
    finish: Finish
    preset: str = "default"

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(d.name for d in self.dims)

    def bounds(self) -> list[tuple[float, float]]:
        """Coordinate bounds, one pair per dimension."""
        return [d.bounds() for d in self.dims]

    def integrality(self) -> np.ndarray:
        """True for integer coordinates (counts and choices)."""
        return np.array([d.scale in ("int", "choice") for d in self.dims])

    def values(self, coords: Sequence[float]) -> dict[str, Any]:
        """``{dim name: field value}`` of a coordinate vector."""
        if len(coords) != len(self.dims):
            raise ValueError(f"expected {len(self.dims)} coordinates, got {len(coords)}")
        return {d.name: d.from_coord(c) for d, c in zip(self.dims, coords, strict=True)}

    def decode(self, coords: Sequence[float]) -> dict[str, Any]:
        """``make_controller`` settings (on top of ``preset``) of a coordinate vector."""
        return self.finish(self, self.values(coords))

    def preset_coords(self) -> np.ndarray:
        """The coordinates of the preset itself (decoding them gives the preset back), clipped
        into the bounds (a fractional-only search starting from an alpha = 1 preset)."""
        values = _preset_values(self.controller, self.preset)
        coords = np.array([d.to_coord(values[d.name]) for d in self.dims])
        lows, highs = zip(*self.bounds(), strict=True)
        return np.clip(coords, lows, highs)


# --- finishing: decoded values -> settings -------------------------------------------------------
def _plain(space: Space, values: dict[str, Any]) -> dict[str, Any]:
    return values


def _ahsmc(space: Space, values: dict[str, Any]) -> dict[str, Any]:
    out = dict(values)
    out["eta_rad_s2"] = min(out["eta_rad_s2"], out["eta_max_rad_s2"])
    return out


_OPERATOR_KEYS = ("fractional", "cfe_order", "oustaloup_n", "oustaloup_w_low_rad_s",
                  "oustaloup_w_high_rad_s")


def _fai(space: Space, values: dict[str, Any]) -> dict[str, Any]:
    out = {k: v for k, v in values.items() if k not in _OPERATOR_KEYS}
    if out["alpha"] >= ALPHA_INTEGER_FROM:
        out["alpha"] = 1.0
        variant = faihsmc.PRESETS[space.preset].variant
        out["fractional"] = variant.fractional
        out["fractional_options"] = variant.fractional_options
        return out
    method = values["fractional"]
    out["fractional"] = method
    if method == "cfe":
        out["fractional_options"] = (("cfe_order", values["cfe_order"]),)
    else:
        options: list[tuple[str, Any]] = [("n", values["oustaloup_n"])]
        if "oustaloup_w_low_rad_s" in values:
            low, high = values["oustaloup_w_low_rad_s"], values["oustaloup_w_high_rad_s"]
            options.append(("band_rad_s", (low, high)))
        out["fractional_options"] = tuple(options)
    return out


def _preset_values(controller: str, preset: str) -> dict[str, Any]:
    """Field values of a preset, operator options under the space's dim names."""
    if controller != "fai-hsmc":
        gains = _baseline_presets()[controller][preset]
        return {f.name: getattr(gains, f.name) for f in fields(gains)}
    config = faihsmc.PRESETS[preset]
    out: dict[str, Any] = {f.name: getattr(config.gains, f.name) for f in fields(config.gains)}
    options = dict(config.variant.fractional_options)
    band = options.get("band_rad_s") or (options.get("w_low_rad_s", 0.01),
                                          OUSTALOUP_W_HIGH_MAX_RAD_S)
    method = config.variant.fractional
    out.update(
        fractional=method if method in FRACTIONAL_CHOICES else "cfe",
        cfe_order=options.get("cfe_order", 3) if method == "cfe" else 3,
        oustaloup_n=options.get("n", 5) if method == "oustaloup" else 5,
        oustaloup_w_low_rad_s=band[0],
        oustaloup_w_high_rad_s=band[1],
    )
    return out


def _baseline_presets() -> Mapping[str, Mapping[str, Any]]:
    return {"hsmc": hsmc.PRESETS, "ahsmc": ahsmc.PRESETS, "pid": pid.PRESETS}


# --- the spaces ----------------------------------------------------------------------------------
_HSMC_DIMS = (
    Dim("c1_per_s", 0.1, 5.0),
    Dim("c2_per_s", 2.0, 100.0),
    Dim("a_rad_per_m", 0.5, 20.0),
    Dim("k_per_s", 0.2, 20.0),
    Dim("eta_rad_s2", 0.01, 20.0),
    Dim("layer_rad_s", 0.05, 5.0),
)
_AHSMC_DIMS = (
    *_HSMC_DIMS,
    Dim("gamma_per_s2", 0.02, 10.0),
    Dim("eta_max_rad_s2", 1.0, 100.0),
)
_PID_DIMS = (
    Dim("kx_per_s", 0.1, 10.0),
    Dim("ka_per_s", 0.4, 40.0),
    Dim("accel_max_m_s2", 0.5, 6.0),
    Dim("kp_rad_s_m", 0.02, 2.5),
    Dim("ki_rad_m", 0.005, 2.0),
    Dim("i_max_rad", 0.03, 1.5),
    Dim("lean_max_rad", 0.3, 1.5, "linear"),
    Dim("kp_phi_nm_rad", 2.0, 200.0),
    Dim("kd_phi_nm_s_rad", 0.4, 40.0),
)
_FAI_DIMS = (
    Dim("k1", 0.07, 7.0),
    Dim("k2", 0.2, 20.0),
    Dim("c1", 0.5, 50.0),
    Dim("c2", 0.3, 50.0),
    Dim("eps1", 1.0, 100.0),
    Dim("eps2", 0.01, 10.0),
    Dim("rho1", 1.0, 200.0),
    Dim("rho2", 1.0, 200.0),
    Dim("kappa1", 1.0, 200.0),
    Dim("kappa2", 1.0, 200.0),
    Dim("sat_boundary", 0.01, 1.0),
    Dim("alpha", 0.5, ALPHA_COORD_MAX, "linear"),
    Dim("fractional", 0, 1, "choice", FRACTIONAL_CHOICES),
    Dim("cfe_order", 1, 5, "int"),
    Dim("oustaloup_n", 2, 8, "int"),
    Dim("oustaloup_w_low_rad_s", 0.001, 1.0, onboard=False),
    Dim("oustaloup_w_high_rad_s", 100.0, OUSTALOUP_W_HIGH_MAX_RAD_S, onboard=False),
)
_DIMS: Mapping[str, tuple[tuple[Dim, ...], Finish]] = {
    "hsmc": (_HSMC_DIMS, _plain),
    "ahsmc": (_AHSMC_DIMS, _ahsmc),
    "pid": (_PID_DIMS, _plain),
    "fai-hsmc": (_FAI_DIMS, _fai),
}


def search_space(controller: str, *, onboard: bool = False,
                 fractional_only: bool = False, preset: str = "default") -> Space:
    """The search space of ``controller`` (module docstring) around ``preset`` (fields not
    searched keep its values); ``onboard`` drops dimensions that have no onboard parameter (the
    Oustaloup band), so the result converts to parameters; ``fractional_only`` (F-AIHSMC)
    searches ``alpha`` in [0.5, 0.95] only, never the integer law."""
    if controller not in CONTROLLER_NAMES:
        raise ControllerConfigError(
            f"unknown controller {controller!r}: choose from {', '.join(CONTROLLER_NAMES)}"
        )
    dims, finish = _DIMS[controller]
    if fractional_only:
        if controller != "fai-hsmc":
            raise ControllerConfigError(f"--fractional-only is for fai-hsmc, not {controller}")
        dims = tuple(Dim("alpha", 0.5, FRACTIONAL_ALPHA_MAX, "linear") if d.name == "alpha"
                     else d for d in dims)
    if onboard:
        dims = tuple(d for d in dims if d.onboard)
    if preset not in (faihsmc.PRESETS if controller == "fai-hsmc"
                      else _baseline_presets()[controller]):
        raise ControllerConfigError(f"unknown preset {preset!r} for {controller}")
    return Space(controller, dims, finish, preset)


def describe(space: Space) -> str:
    """One line per dimension: ``name low..high scale``."""
    lines = []
    for d in space.dims:
        span = "|".join(d.choices) if d.scale == "choice" else f"{d.low:g}..{d.high:g}"
        lines.append(f"{d.name} {span} {d.scale}")
    return "\n".join(lines)
