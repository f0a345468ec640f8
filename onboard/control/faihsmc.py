"""F-AIHSMC: fractional-order adaptive integral hierarchical sliding-mode control (eq. 19-42).

Errors follow the paper: ``e_x = x_d - x``, ``e_phi = phi_d - phi``. The first-layer surfaces
``S_i`` (eq. 21) and their derivatives come from :mod:`onboard.control.faihsmc_surfaces`; the
second layer is ``S = c1 S1' + c2 S2'`` (eq. 30, FIRST derivatives, docs/paper.md section 9) and the
torque makes the exponential reaching law (32) with the adaptive terms of (29) hold::

    c1 S1'' + c2 S2'' = -eps1 S - eps2 tanh(S) - sum_i 2 c_i k_i (mu_i sat(S_i') + eta_i S_i)

which is (41)-(42) with ``g1`` cancelled (docs/paper.md section 3). ``S_i''`` holds the current
torque linearly (through ``e'' = qdd_d - f - g u``) and through the filters' current-sample
coefficient, so the law is SOLVED for the current torque each step (safeguarded Newton on a
scalar; only ``tanh``/``sat`` are nonlinear), then saturated, and the operator histories are
advanced with the torque actually applied.

Each correction of docs/paper.md section 9 is a named :class:`FaiHsmcVariant` field whose other
value is the law as printed, so ablations can show what each one does.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from inspect import signature
from typing import Any, Literal

from onboard.control import faihsmc_kernel
from onboard.control.base import Diagnostics, sat
from onboard.control.faihsmc_surfaces import Affine, SurfaceChain, make_surface_chain
from onboard.fractional import METHODS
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
    adapt_deadzone: float = 0.0
    """``Phi`` of the adaptation dead zone: the laws use ``S_D = S - Phi sat(S/Phi)`` (0 inside
    ``|S| <= Phi``; Slotine and Li's boundary-layer adaptation). 0 = off."""
    leak_per_s: float = 0.0
    """``sigma`` of the sigma-modification (leakage): ``- sigma (mu_i - mu0)`` (and eta) in the
    laws, so an estimate pushed up by a transient relaxes back. 0 = off."""

    def __post_init__(self) -> None:
        if not self.sat_boundary > 0.0:  # also NaN; the law divides by it
            raise ValueError(f"FAI sat_boundary must be > 0, got {self.sat_boundary}")
        if not (self.adapt_deadzone >= 0.0 and self.leak_per_s >= 0.0):
            raise ValueError(f"FAI adapt_deadzone and leak_per_s must be >= 0, got "
                             f"{self.adapt_deadzone}, {self.leak_per_s}")
        if not (self.mu_max >= 0.0 and self.eta_max >= 0.0):
            raise ValueError(f"FAI mu_max and eta_max must be >= 0, got {self.mu_max}, "
                             f"{self.eta_max}")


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
    - ``second_layer``: "derivative" ``S = c1 S1' + c2 S2'`` (eq. 30, the paper's) or "d-alpha"
      ``S = c1 D^a S1 + c2 D^a S2`` (docs/fractional.md: keeps the position stiffness ``k^2 e``
      for alpha < 1; the same law at alpha = 1). ``S_i'`` in ``sat`` and the laws becomes
      ``D^a S_i`` with it.
    - ``implementation``: "compiled" runs the step in :mod:`.faihsmc_kernel` where it supports
      the configuration (every "smooth" one; bit-identical), else (and with "python") this
      module's form.
    """

    fractional: Literal["cfe", "oustaloup", "gl"] = "cfe"
    fractional_options: tuple[tuple[str, Any], ...] = ()
    gravity_factor: float = 1.0
    torque_solve: Literal["current", "previous"] = "current"
    adaptation: Literal["lyapunov", "printed", "off"] = "lyapunov"
    feedforward: Literal["model", "printed", "off"] = "model"
    balance: Literal["drag", "rolling", "printed"] = "drag"
    switching: Literal["smooth", "sign"] = "smooth"
    second_layer: Literal["derivative", "d-alpha"] = "derivative"
    implementation: Literal["python", "compiled"] = "compiled"

    def __post_init__(self) -> None:
        for name, allowed in VARIANT_CHOICES.items():
            if getattr(self, name) not in allowed:
                raise ValueError(f"FAI {name} must be one of {', '.join(allowed)}, not "
                                 f"{getattr(self, name)!r}")
        if not 0.0 < self.gravity_factor < math.inf:
            raise ValueError(f"FAI gravity_factor must be > 0, got {self.gravity_factor}")
        known = signature(METHODS[self.fractional]).parameters
        unknown = sorted(k for k, _v in self.fractional_options if k not in known or k in (
            "order", "dt_s"))
        if unknown:
            raise ValueError(f"unknown {self.fractional} option(s) {', '.join(unknown)}")


VARIANT_CHOICES: dict[str, tuple[str, ...]] = {
    "fractional": ("cfe", "oustaloup", "gl"), "torque_solve": ("current", "previous"),
    "adaptation": ("lyapunov", "printed", "off"), "feedforward": ("model", "printed", "off"),
    "balance": ("drag", "rolling", "printed"), "switching": ("smooth", "sign"),
    "second_layer": ("derivative", "d-alpha"), "implementation": ("python", "compiled"),
}
"""The values each :class:`FaiHsmcVariant` choice may take (its ``Literal`` types)."""


PRINTED_VARIANT = FaiHsmcVariant(
    torque_solve="previous", adaptation="printed", feedforward="printed", balance="printed"
)


@dataclass(frozen=True, slots=True)
class FaiHsmcConfig:
    """A complete, named configuration: gains plus variant."""

    gains: FaiHsmcGains = field(default_factory=FaiHsmcGains)
    variant: FaiHsmcVariant = field(default_factory=FaiHsmcVariant)


PRESETS: dict[str, FaiHsmcConfig] = {
    # Tuned (docs/gains/fai-hsmc.toml: spherepilot-sim tune, budget 200, seed 0, from
    # paper-alpha1; docs/results.md section 0): alpha = 1 and the four corrections. Cost 26.4
    # against paper-alpha1's 63.3; converges on every robot of the plant family at 3-4 m/s.
    # Adaptation dead zone 1.0 (twice the p99 of |S| while driving steadily on the emulated
    # sensors) and leakage 0.01 1/s (100 s): without them sensor noise drives mu_i to the
    # projection bound (docs/reliability.md, "Resolved"); the paper's experiments are unchanged.
    "default": FaiHsmcConfig(FaiHsmcGains(
        k1=0.969454, k2=2.98991, c1=33.5047, c2=9.89664, eps1=27.2588, eps2=5.04872,
        rho1=3.7612, rho2=62.486, kappa1=12.7171, kappa2=96.4305, alpha=1.0,
        sat_boundary=0.0330667, adapt_deadzone=1.0, leak_per_s=0.01), FaiHsmcVariant()),
    # alpha < 1 with the "d-alpha" second layer (docs/fractional.md). Tuned
    # (docs/gains/fai-hsmc-fractional.toml: tune --preset fractional --fractional-only, budget
    # 200, seed 0, the same cost as every preset; started from the default's gains at alpha 0.8,
    # Oustaloup from 0.05 rad/s): cost 20.9 against the alpha = 1 default's 26.4. The tuner chose
    # the paper's operator, CFE order 3: with k^2 e explicit, the stiffness needs no accurate
    # operator. Dead zone and leakage as the default's (unsearched).
    "fractional": FaiHsmcConfig(FaiHsmcGains(
        k1=1.89651, k2=4.52317, c1=0.56547, c2=0.366519, eps1=12.401, eps2=6.88116,
        rho1=52.9622, rho2=77.7973, kappa1=52.8739, kappa2=99.4538, alpha=0.795944,
        sat_boundary=0.447759, adapt_deadzone=1.0, leak_per_s=0.01),
        FaiHsmcVariant(fractional="cfe", second_layer="d-alpha")),
    # The paper's gains with alpha = 1 and the four corrections (docs/paper.md section 9): the
    # default before tuning.
    "paper-alpha1": FaiHsmcConfig(FaiHsmcGains(alpha=1.0), FaiHsmcVariant()),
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
        self._kernel = None  # FAI_IMPL: the compiled step where it supports the configuration
        if v.implementation == "compiled" and faihsmc_kernel.supported(self.config):
            self._kernel = faihsmc_kernel.CompiledLaw(
                self.config, self.model.kernel_constants(), self.torque_limit_nm)
        self.reset()

    def reset(self) -> None:
        g = self.config.gains
        if self._kernel is not None:
            self._kernel.reset()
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
        if self._kernel is not None:  # its memory holds the estimates (diagnostics mu1...)
            feedforward_nm = 0.0 if v.feedforward != "printed" else -(
                self.model.compensation_torque_nm(state.xd_m_s, state.phi_rad, state.phid_rad_s))
            self._tau_prev_nm, diagnostics = self._kernel.step(state, reference, dt_s, phi_d,
                                                               feedforward_nm)
            return self._tau_prev_nm, diagnostics
        e_x, e_phi = reference.x_m - state.x_m, phi_d - state.phi_rad
        ed_x, ed_phi = reference.xd_m_s - state.xd_m_s, -state.phid_rad_s
        f1, f2, g1, g2 = self.model.dynamics_tuple(state.xd_m_s, state.phi_rad, state.phid_rad_s)
        # e''(u) = qdd_d - f - g u, affine in u
        edd: list[Affine] = [(reference.xdd_m_s2 - f1, -g1), (0.0 - f2, -g2)]
        chains = self._chains
        if chains is None or dt_s != self._dt_s:
            errors = ((e_x, ed_x, reference.xdd_m_s2), (e_phi, ed_phi, 0.0))
            chains = self._ensure_chains(dt_s, errors, edd)
        if v.torque_solve == "previous":
            edd_ops = [(a + b * self._u_prev, 0.0) for a, b in edd]
        else:
            edd_ops = edd
        surf = (
            chains[0].evaluate(e_x, ed_x, edd[0], edd_ops[0]),
            chains[1].evaluate(e_phi, ed_phi, edd[1], edd_ops[1]),
        )
        c1, c2 = g.c1, g.c2
        ck2 = (2.0 * g.c1 * g.k1, 2.0 * g.c2 * g.k2)
        s1, sd1, sdd1 = surf[0]
        s2, sd2, sdd2 = surf[1]
        s_lin: Affine = (c1 * sd1[0] + c2 * sd2[0], c1 * sd1[1] + c2 * sd2[1])
        sdot_lin: Affine = (c1 * sdd1[0] + c2 * sdd2[0], c1 * sdd1[1] + c2 * sdd2[1])
        weights = (ck2[0] * self._mu[0], ck2[1] * self._mu[1])
        constant = ck2[0] * self._eta[0] * s1 + ck2[1] * self._eta[1] * s2
        smooth = v.switching == "smooth"

        feedforward_nm = 0.0
        if v.feedforward == "printed":
            feedforward_nm = -self.model.compensation_torque_nm(
                state.xd_m_s, state.phi_rad, state.phid_rad_s
            )
        limit = self.torque_limit_nm
        # u = tau + tau_fc: the law's bracket for u is the torque limit shifted by tau_fc
        low, high = -limit - feedforward_nm, limit - feedforward_nm
        u_raw = None
        if smooth:  # _solve's Newton phase with _ReachingLaw inline (same operations)
            u_raw = _newton_smooth(sdot_lin, s_lin, sd1, sd2, weights, constant, g.eps1,
                                   g.eps2, 1.0 / g.sat_boundary, low, high, self._u_prev)
        if u_raw is None:  # Newton left the bracket or stalled: the full safeguarded solve
            law = _ReachingLaw(sdot_lin, s_lin, (sd1, sd2), weights, constant, g.eps1, g.eps2,
                               smooth=smooth, boundary=g.sat_boundary)
            u_raw = _solve(law, low, high, self._u_prev)
        u_ff = u_raw + feedforward_nm
        tau_nm = -limit if u_ff < -limit else limit if u_ff > limit else u_ff  # clamp() inline
        saturated = abs(u_ff) >= limit
        u_applied = tau_nm - feedforward_nm
        # the operators' history holds the e'' they were fed (of the applied torque, or of the
        # previous one in the printed reading)
        (o00, o01), (o10, o11) = edd_ops
        chains[0].commit(e_x, o00 + o01 * u_applied, integrate=not saturated)
        chains[1].commit(e_phi, o10 + o11 * u_applied, integrate=not saturated)
        s_value = s_lin[0] + s_lin[1] * u_applied
        sdot_i = [sd1[0] + sd1[1] * u_applied, sd2[0] + sd2[1] * u_applied]
        if not saturated:
            if smooth and v.adaptation == "lyapunov":
                self._adapt_lyapunov_smooth(s_value, s1, s2, sdot_i[0], sdot_i[1], dt_s)
            else:
                self._adapt(s_value, [s1, s2], sdot_i, dt_s)
        self._u_prev = u_applied
        self._tau_prev_nm = tau_nm
        den = ck2[0] * g1 + ck2[1] * g2
        return tau_nm, {
            "S": s_value,
            "S1": s1,
            "S2": s2,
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
            "e_x": e_x,
            "e_phi": e_phi,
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
                make_surface_chain(g.k1, g.alpha, dt_s, v.fractional, options, v.second_layer),
                make_surface_chain(g.k2, g.alpha, dt_s, v.fractional, options, v.second_layer),
            )
            self._dt_s = dt_s
            for i, chain in enumerate(self._chains):
                chain.start(errors[i][0], errors[i][1], edd[i][0] + edd[i][1] * self._u_prev)
        return self._chains

    def _adapt_lyapunov_smooth(
        self, s: float, s1: float, s2: float, sd1: float, sd2: float, dt_s: float
    ) -> None:
        """:meth:`_adapt` for the default variant (Lyapunov laws, boundary-layer ``sat``),
        unrolled: the same operations in the same order."""
        g = self.config.gains
        boundary, mu_max, eta_max = g.sat_boundary, g.mu_max, g.eta_max
        mu, eta = self._mu, self._eta
        zone = g.adapt_deadzone
        if zone > 0.0:  # S_D = S - Phi sat(S / Phi)
            s = s - zone if s > zone else s + zone if s < -zone else 0.0
        leak = g.leak_per_s * dt_s
        y = sd1 / boundary
        sat1 = -1.0 if y < -1.0 else 1.0 if y > 1.0 else y
        m = mu[0] + g.rho1 * s * sat1 * dt_s - leak * (mu[0] - g.mu0)
        n = eta[0] + g.kappa1 * s * s1 * dt_s - leak * (eta[0] - g.eta0)
        mu[0] = 0.0 if m < 0.0 else mu_max if m > mu_max else m
        eta[0] = 0.0 if n < 0.0 else eta_max if n > eta_max else n
        y = sd2 / boundary
        sat2 = -1.0 if y < -1.0 else 1.0 if y > 1.0 else y
        m = mu[1] + g.rho2 * s * sat2 * dt_s - leak * (mu[1] - g.mu0)
        n = eta[1] + g.kappa2 * s * s2 * dt_s - leak * (eta[1] - g.eta0)
        mu[1] = 0.0 if m < 0.0 else mu_max if m > mu_max else m
        eta[1] = 0.0 if n < 0.0 else eta_max if n > eta_max else n

    def _adapt(self, s: float, s_i: list[float], sdot_i: list[float], dt_s: float) -> None:
        """Adaptive laws (eq. 28, or the form eq. 35 needs), projected onto bounded sets."""
        g, mode = self.config.gains, self.config.variant.adaptation
        if mode == "off":
            return
        rho, kappa = (g.rho1, g.rho2), (g.kappa1, g.kappa2)
        smooth, boundary = self.config.variant.switching == "smooth", g.sat_boundary
        leak = 0.0
        if mode == "lyapunov":
            zone, leak = g.adapt_deadzone, g.leak_per_s * dt_s
            if zone > 0.0:
                s = s - zone if s > zone else s + zone if s < -zone else 0.0
        for i in range(2):
            if mode == "lyapunov":
                if smooth:  # sat() inline: clamp(v / boundary, -1, 1)
                    y = sdot_i[i] / boundary
                    sat_i = -1.0 if y < -1.0 else 1.0 if y > 1.0 else y
                else:
                    sat_i = self._sat(sdot_i[i])
                mu_rate = rho[i] * s * sat_i
                eta_rate = kappa[i] * s * s_i[i]
                low_mu, low_eta = 0.0, 0.0
            else:
                mu_rate = rho[i] * s_i[i] * _sign(sdot_i[i])
                eta_rate = kappa[i] * s_i[i]
                low_mu, low_eta = -g.mu_max, -g.eta_max
            mu = self._mu[i] + mu_rate * dt_s - leak * (self._mu[i] - g.mu0)  # clamp() inline
            eta = self._eta[i] + eta_rate * dt_s - leak * (self._eta[i] - g.eta0)
            high_mu, high_eta = g.mu_max, g.eta_max
            self._mu[i] = low_mu if mu < low_mu else high_mu if mu > high_mu else mu
            self._eta[i] = low_eta if eta < low_eta else high_eta if eta > high_eta else eta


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
        smooth, inv_b = self._smooth, self._inv_b
        (d00, d01), (d10, d11) = self._d
        for d0, d1, w in ((d00, d01, self._w[0]), (d10, d11, self._w[1])):
            if w == 0.0:
                continue
            x = d0 + d1 * u
            if smooth:
                y = x * inv_b
                if -1.0 < y < 1.0:
                    r += w * y
                    slope += w * d1 * inv_b
                else:
                    r += w if y > 0.0 else -w
            else:
                r += w * _sign(x)
        return r, slope


def _newton_smooth(
    sdot_lin: Affine, s_lin: Affine, sd1: Affine, sd2: Affine, weights: tuple[float, float],
    constant: float, eps1: float, eps2: float, inv_b: float, low: float, high: float,
    guess: float,
) -> float | None:
    """The Newton phase of :func:`_solve` on the smooth :class:`_ReachingLaw`, inlined (the hot
    path of every step): the same operations in the same order, so the same root; None where
    :func:`_solve` would go on to its bracketing phase (call it then: it repeats this exactly
    and continues)."""
    a0, a1 = sdot_lin
    s0, s1 = s_lin
    d00, d01 = sd1
    d10, d11 = sd2
    w0, w1 = weights
    tanh = math.tanh
    slope0 = a1 + eps1 * s1
    u = min(max(guess, low), high)
    for _ in range(_NEWTON_ITERATIONS):
        s = s0 + s1 * u
        r = a0 + a1 * u + eps1 * s + constant
        t = tanh(s)
        r += eps2 * t
        slope = slope0 + eps2 * (1.0 - t * t) * s1
        if w0 != 0.0:
            y = (d00 + d01 * u) * inv_b
            if -1.0 < y < 1.0:
                r += w0 * y
                slope += w0 * d01 * inv_b
            else:
                r += w0 if y > 0.0 else -w0
        if w1 != 0.0:
            y = (d10 + d11 * u) * inv_b
            if -1.0 < y < 1.0:
                r += w1 * y
                slope += w1 * d11 * inv_b
            else:
                r += w1 if y > 0.0 else -w1
        if r == 0.0:
            return u
        if slope == 0.0:
            return None
        u_next = u - r / slope
        if not low <= u_next <= high:
            return None
        if abs(u_next - u) < _SOLVE_TOL_NM:
            return u_next
        u = u_next
    return None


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
