"""F-AIHSMC: fractional-order adaptive integral hierarchical sliding-mode control (eq. 19-42).

Errors follow the paper: ``e_x = x_d - x``, ``e_phi = phi_d - phi``. The first-layer surfaces
``S_i`` (eq. 21) and their derivatives come from :mod:`onboard.control.faihsmc_surfaces`; the
second layer is ``S = c1 S1' + c2 S2'`` (eq. 30, FIRST derivatives, paper-notes section 9) and the
torque makes the exponential reaching law (32) with the adaptive terms of (29) hold::

    c1 S1'' + c2 S2'' = -eps1 S - eps2 tanh(S) - sum_i 2 c_i k_i (mu_i sat(S_i') + eta_i S_i)

which is (41)-(42) with ``g1`` cancelled (paper-notes section 3). ``S_i''`` holds the current
torque linearly (through ``e'' = qdd_d - f - g u``) and through the filters' current-sample
coefficient, so the law is SOLVED for the current torque each step (safeguarded Newton on a
scalar; only ``tanh``/``sat`` are nonlinear), then saturated, and the operator histories are
advanced with the torque actually applied.

Each correction of paper-notes section 9 is a named :class:`FaiHsmcVariant` field whose other
value is the law as printed, so ablations can show what each one does.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Literal

from onboard.control.base import Diagnostics, clamp, sat
from onboard.control.faihsmc_surfaces import Affine, SurfaceChain, make_surface_chain
from onboard.model import BYQ_GS, NominalModel, RobotParams
from onboard.msgs import PlanarState, Reference


@dataclass(frozen=True, slots=True)
class FaiHsmcGains:
    """Gains of eq. 21, 32, 28 and 42. ``sat_boundary`` is the ``varpi`` of eq. 42 (not given in
    the paper; 0.1 works). ``mu_max``/``eta_max`` bound the adaptive estimates (projection);
    ``mu0``/``eta0`` are their initial (and, with adaptation off, fixed) values."""

    k1: float = 0.697
    k2: float = 2.187
    c1: float = 5.896
    c2: float = 3.434
    eps1: float = 10.103
    eps2: float = 0.117
    rho1: float = 17.3
    rho2: float = 21.8
    kappa1: float = 12.2
    kappa2: float = 14.9
    alpha: float = 0.65
    sat_boundary: float = 0.1
    mu_max: float = 2.0
    eta_max: float = 2.0
    mu0: float = 0.0
    eta0: float = 0.0


@dataclass(frozen=True, slots=True)
class FaiHsmcVariant:
    """Which form of each ingredient to run. Defaults are the working corrections; the values
    named "printed" (or ``gravity_factor = 2``) reproduce the paper as printed.

    - ``torque_solve``: "current" solves the law for this step's torque; "previous" feeds the
      operators with ``e''`` of the previous torque (as a direct reading of eq. 41 does).
    - ``adaptation``: "lyapunov" ``mu_i' = rho_i S sat(S_i')``, ``eta_i' = kappa_i S S_i`` (what
      the proof's eq. 35 needs), "printed" eq. 28 ``mu_i' = rho_i S_i sign(S_i')``,
      ``eta_i' = kappa_i S_i``, or "off" (fixed ``mu0``, ``eta0``).
    - ``feedforward``: "model" folds friction and drag into ``f``; "printed" subtracts the
      scalar ``tau_fc`` (eq. 8, row 1) from ``u``; "off" ignores friction.
    - ``balance``: "drag" ``asin((delta M g + R F_drag)/(m3 g L))``; "rolling" without drag;
      "printed" eq. 13 ``tau_r/(m3 g L)`` (leans backwards).
    - ``switching``: "smooth" ``tanh``/``sat`` (eq. 41-42) or "sign" (eq. 34 and 29).
    """

    fractional: Literal["cfe", "oustaloup", "gl"] = "cfe"
    fractional_options: tuple[tuple[str, Any], ...] = ()
    gravity_factor: float = 1.0
    torque_solve: Literal["current", "previous"] = "current"
    adaptation: Literal["lyapunov", "printed", "off"] = "lyapunov"
    feedforward: Literal["model", "printed", "off"] = "model"
    balance: Literal["drag", "rolling", "printed"] = "drag"
    switching: Literal["smooth", "sign"] = "smooth"


PRINTED_VARIANT = FaiHsmcVariant(
    torque_solve="previous", adaptation="printed", feedforward="printed", balance="printed"
)


@dataclass(frozen=True, slots=True)
class FaiHsmcConfig:
    """A complete, named configuration: gains plus variant."""

    gains: FaiHsmcGains = field(default_factory=FaiHsmcGains)
    variant: FaiHsmcVariant = field(default_factory=FaiHsmcVariant)


PRESETS: dict[str, FaiHsmcConfig] = {
    # The paper's gains with alpha = 1 and the four corrections: the configuration that converges
    # (paper-notes section 9) until tuning finds a fractional one that does better.
    "default": FaiHsmcConfig(FaiHsmcGains(alpha=1.0), FaiHsmcVariant()),
    # The paper's exact parameters (alpha = 0.65, CFE order 3) with the corrected law.
    "paper": FaiHsmcConfig(FaiHsmcGains(), FaiHsmcVariant()),
    # The paper's exact parameters and the law exactly as printed.
    "paper-printed": FaiHsmcConfig(FaiHsmcGains(), PRINTED_VARIANT),
}

_SOLVE_TOL_NM = 1e-7
_SOLVE_ITERATIONS = 60
_NEWTON_ITERATIONS = 6


def _sign(value: float) -> float:
    return 1.0 if value > 0.0 else -1.0 if value < 0.0 else 0.0


class FaiHsmc:
    """The F-AIHSMC controller (one instance per robot axis; pure, no I/O)."""

    name = "fai-hsmc"

    def __init__(
        self,
        config: FaiHsmcConfig | None = None,
        *,
        params: RobotParams = BYQ_GS,
        torque_limit_nm: float | None = None,
    ) -> None:
        self.config = config or PRESETS["default"]
        g, v = self.config.gains, self.config.variant
        if not -1.0 < g.alpha <= 1.0 or g.alpha == 0.0:
            raise ValueError(f"FAI alpha must be in (0, 1], got {g.alpha}")
        self.params = params
        self.torque_limit_nm = (
            params.torque_limit_nm if torque_limit_nm is None else torque_limit_nm
        )
        self.model = NominalModel(
            params, gravity_factor=v.gravity_factor, with_friction=v.feedforward == "model"
        )
        self._balance_model = NominalModel(params, gravity_factor=v.gravity_factor)
        boundary = g.sat_boundary
        self._sat: Callable[[float], float] = (
            (lambda s: sat(s, boundary)) if v.switching == "smooth" else _sign
        )
        self._chains: tuple[SurfaceChain, SurfaceChain] | None = None
        self._phi_d_cache = (math.nan, 0.0)  # (reference speed, balance angle)
        self._dt_s = 0.0
        self.reset()

    def reset(self) -> None:
        g = self.config.gains
        self._chains = None
        self._mu = [g.mu0, g.mu0]
        self._eta = [g.eta0, g.eta0]
        self._u_prev = 0.0
        self._tau_prev_nm = 0.0

    # --- references -------------------------------------------------------------------------
    def balance_angle_rad(self, xd_ref_m_s: float) -> float:
        """``phi_d`` for the reference speed, in the variant's form (eq. 13 corrected or not)."""
        mode = self.config.variant.balance
        if mode == "printed":
            p, m = self.params, self._balance_model
            rolling_nm = -p.rolling_resistance_m * p.total_mass_kg * 9.81 * _sign(xd_ref_m_s)
            return rolling_nm / (m.gravity_factor * p.pendulum_mass_kg * 9.81 * p.arm_m)
        return self._balance_model.balance_angle_rad(xd_ref_m_s, include_drag=mode == "drag")

    # --- one control period -----------------------------------------------------------------
    def step(
        self, state: PlanarState, reference: Reference, dt_s: float
    ) -> tuple[float, Diagnostics]:
        """Torque for this period (eq. 41-42 solved for the current torque) and internals."""
        # one finiteness test for all inputs: a sum is non-finite if any term is (or overflows)
        total = state.x_m + state.xd_m_s + state.phi_rad + state.phid_rad_s + reference.x_m
        if not math.isfinite(total + reference.xd_m_s + reference.xdd_m_s2) or not dt_s > 0.0:
            self._tau_prev_nm = 0.0
            return 0.0, {"invalid": 1.0}
        g, v = self.config.gains, self.config.variant
        if reference.xd_m_s != self._phi_d_cache[0]:
            self._phi_d_cache = (reference.xd_m_s, self.balance_angle_rad(reference.xd_m_s))
        phi_d = self._phi_d_cache[1]
        errors = (
            (reference.x_m - state.x_m, reference.xd_m_s - state.xd_m_s, reference.xdd_m_s2),
            (phi_d - state.phi_rad, -state.phid_rad_s, 0.0),
        )
        dyn = self.model.dynamics(state.xd_m_s, state.phi_rad, state.phid_rad_s)
        f = (dyn.f1_m_s2, dyn.f2_rad_s2)
        gain = (dyn.g1_m_s2_per_nm, dyn.g2_rad_s2_per_nm)
        # e''(u) = qdd_d - f - g u, affine in u
        edd = [(errors[i][2] - f[i], -gain[i]) for i in range(2)]
        chains = self._ensure_chains(dt_s, errors, edd)
        if v.torque_solve == "previous":
            edd_ops = [(a + b * self._u_prev, 0.0) for a, b in edd]
        else:
            edd_ops = edd
        surf = [
            chains[i].evaluate(errors[i][0], errors[i][1], edd[i], edd_ops[i]) for i in range(2)
        ]
        c = (g.c1, g.c2)
        ck2 = (2.0 * g.c1 * g.k1, 2.0 * g.c2 * g.k2)
        s_lin: Affine = (
            c[0] * surf[0].s_dot[0] + c[1] * surf[1].s_dot[0],
            c[0] * surf[0].s_dot[1] + c[1] * surf[1].s_dot[1],
        )
        sdot_lin: Affine = (
            c[0] * surf[0].s_ddot[0] + c[1] * surf[1].s_ddot[0],
            c[0] * surf[0].s_ddot[1] + c[1] * surf[1].s_ddot[1],
        )
        law = _ReachingLaw(
            sdot_lin,
            s_lin,
            (surf[0].s_dot, surf[1].s_dot),
            (ck2[0] * self._mu[0], ck2[1] * self._mu[1]),
            ck2[0] * self._eta[0] * surf[0].s + ck2[1] * self._eta[1] * surf[1].s,
            g.eps1,
            g.eps2,
            smooth=v.switching == "smooth",
            boundary=g.sat_boundary,
        )

        feedforward_nm = 0.0
        if v.feedforward == "printed":
            feedforward_nm = -self.model.compensation_torque_nm(
                state.xd_m_s, state.phi_rad, state.phid_rad_s
            )
        limit = self.torque_limit_nm
        # u = tau + tau_fc: the law's bracket for u is the torque limit shifted by tau_fc
        u_raw = _solve(law, -limit - feedforward_nm, limit - feedforward_nm, self._u_prev)
        tau_nm = clamp(u_raw + feedforward_nm, -limit, limit)
        saturated = abs(u_raw + feedforward_nm) >= limit
        u_applied = tau_nm - feedforward_nm
        for i in range(2):
            # the operators' history holds the e'' they were fed (of the applied torque, or of
            # the previous one in the printed reading)
            edd_applied = edd_ops[i][0] + edd_ops[i][1] * u_applied
            chains[i].commit(errors[i][0], edd_applied, integrate=not saturated)
        s_value = s_lin[0] + s_lin[1] * u_applied
        sdot_i = [surf[i].s_dot[0] + surf[i].s_dot[1] * u_applied for i in range(2)]
        if not saturated:
            self._adapt(s_value, [surf[i].s for i in range(2)], sdot_i, dt_s)
        self._u_prev = u_applied
        self._tau_prev_nm = tau_nm
        den = ck2[0] * gain[0] + ck2[1] * gain[1]
        return tau_nm, {
            "S": s_value,
            "S1": surf[0].s,
            "S2": surf[1].s,
            "Sd1": sdot_i[0],
            "Sd2": sdot_i[1],
            "mu1": self._mu[0],
            "mu2": self._mu[1],
            "eta1": self._eta[0],
            "eta2": self._eta[1],
            "den": den,
            "u_raw": u_raw,
            "ff_nm": feedforward_nm,
            "sat": 1.0 if saturated else 0.0,
            "phi_d": phi_d,
            "e_x": errors[0][0],
            "e_phi": errors[1][0],
        }

    # --- internals --------------------------------------------------------------------------
    def _ensure_chains(
        self,
        dt_s: float,
        errors: tuple[tuple[float, float, float], ...],
        edd: list[Affine],
    ) -> tuple[SurfaceChain, SurfaceChain]:
        if self._chains is None or dt_s != self._dt_s:
            g, v = self.config.gains, self.config.variant
            options = dict(v.fractional_options)
            self._chains = (
                make_surface_chain(g.k1, g.alpha, dt_s, v.fractional, options),
                make_surface_chain(g.k2, g.alpha, dt_s, v.fractional, options),
            )
            self._dt_s = dt_s
            for i, chain in enumerate(self._chains):
                chain.start(errors[i][0], errors[i][1], edd[i][0] + edd[i][1] * self._u_prev)
        return self._chains

    def _adapt(self, s: float, s_i: list[float], sdot_i: list[float], dt_s: float) -> None:
        """Adaptive laws (eq. 28, or the form eq. 35 needs), projected onto bounded sets."""
        g, mode = self.config.gains, self.config.variant.adaptation
        if mode == "off":
            return
        rho, kappa = (g.rho1, g.rho2), (g.kappa1, g.kappa2)
        for i in range(2):
            if mode == "lyapunov":
                mu_rate = rho[i] * s * self._sat(sdot_i[i])
                eta_rate = kappa[i] * s * s_i[i]
                low_mu, low_eta = 0.0, 0.0
            else:
                mu_rate = rho[i] * s_i[i] * _sign(sdot_i[i])
                eta_rate = kappa[i] * s_i[i]
                low_mu, low_eta = -g.mu_max, -g.eta_max
            self._mu[i] = clamp(self._mu[i] + mu_rate * dt_s, low_mu, g.mu_max)
            self._eta[i] = clamp(self._eta[i] + eta_rate * dt_s, low_eta, g.eta_max)


class _ReachingLaw:
    """The residual of the reaching law (32) with the adaptive terms, as a function of ``u``::

        r(u) = S'_(u) + eps1 S(u) + eps2 psi(S(u)) + sum_i w_i sigma(S_i'(u)) + C

    with ``S'_ = c1 S1'' + c2 S2''``, every ``S`` affine in ``u``, ``psi`` = tanh or sign and
    ``sigma`` = sat or sign. ``__call__`` gives ``(r, dr/du)``."""

    __slots__ = ("_a", "_s", "_d", "_w", "_c", "_e1", "_e2", "_smooth", "_inv_b")

    def __init__(
        self,
        sdot_lin: Affine,
        s_lin: Affine,
        sdot_i: tuple[Affine, Affine],
        weights: tuple[float, float],
        constant: float,
        eps1: float,
        eps2: float,
        *,
        smooth: bool,
        boundary: float,
    ) -> None:
        self._a, self._s, self._d, self._w, self._c = sdot_lin, s_lin, sdot_i, weights, constant
        self._e1, self._e2, self._smooth, self._inv_b = eps1, eps2, smooth, 1.0 / boundary

    def __call__(self, u: float) -> tuple[float, float]:
        s0, s1 = self._s
        s = s0 + s1 * u
        r = self._a[0] + self._a[1] * u + self._e1 * s + self._c
        slope = self._a[1] + self._e1 * s1
        if self._smooth:
            t = math.tanh(s)
            r += self._e2 * t
            slope += self._e2 * (1.0 - t * t) * s1
        else:
            r += self._e2 * _sign(s)
        for (d0, d1), w in zip(self._d, self._w, strict=True):
            if w == 0.0:
                continue
            x = d0 + d1 * u
            if self._smooth:
                y = x * self._inv_b
                if -1.0 < y < 1.0:
                    r += w * y
                    slope += w * d1 * self._inv_b
                else:
                    r += w if y > 0.0 else -w
            else:
                r += w * _sign(x)
        return r, slope


def _solve(
    law: Callable[[float], tuple[float, float]], low: float, high: float, guess: float
) -> float:
    """Root of the scalar, piecewise-smooth ``law`` in ``[low, high]``.

    Newton from ``guess`` (the previous torque: two or three evaluations in steady operation);
    if it leaves the interval or stalls, Illinois regula falsi on the bracket, which always
    converges. A root outside the interval gives the end with the smaller ``|r|`` (the torque
    then saturates there)."""
    u = min(max(guess, low), high)
    for _ in range(_NEWTON_ITERATIONS):
        r, slope = law(u)
        if r == 0.0:
            return u
        if slope == 0.0:
            break
        u_next = u - r / slope
        if not low <= u_next <= high:
            break
        if abs(u_next - u) < _SOLVE_TOL_NM:
            return u_next
        u = u_next
    a, b = low, high
    ra, rb = law(a)[0], law(b)[0]
    if (ra > 0.0) == (rb > 0.0) or ra == 0.0 or rb == 0.0:
        return a if abs(ra) <= abs(rb) else b
    side = 0
    x = a
    for _ in range(_SOLVE_ITERATIONS):
        x = (a * rb - b * ra) / (rb - ra)
        rx = law(x)[0]
        if rx == 0.0:
            return x
        if (rx > 0.0) == (rb > 0.0):
            b, rb = x, rx
            if side == -1:
                ra *= 0.5
            side = -1
        else:
            a, ra = x, rx
            if side == 1:
                rb *= 0.5
            side = 1
        if b - a < _SOLVE_TOL_NM:
            break
    return x


def config_with(config: FaiHsmcConfig, **changes: Any) -> FaiHsmcConfig:
    """A copy of ``config`` with gain or variant fields replaced by name."""
    gain_fields = set(FaiHsmcGains.__dataclass_fields__)
    variant_fields = set(FaiHsmcVariant.__dataclass_fields__)
    unknown = set(changes) - gain_fields - variant_fields
    if unknown:
        raise ValueError(f"unknown F-AIHSMC setting(s): {', '.join(sorted(unknown))}")
    gains = replace(config.gains, **{k: v for k, v in changes.items() if k in gain_fields})
    variant = replace(config.variant, **{k: v for k, v in changes.items() if k in variant_fields})
    return FaiHsmcConfig(gains, variant)
