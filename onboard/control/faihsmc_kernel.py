"""F-AIHSMC's step compiled with numba for every configuration with smooth switching (eq.
41-42): the integer chain (``alpha = 1``, eq. 20) or the fractional ones (``alpha < 1``, eq.
21-22 or the "d-alpha" layer, their operators in an :class:`~onboard.fractional.kernel.
OperatorBank`: CFE, Oustaloup or GL), the current torque solved (Newton, then Illinois regula
falsi) or the previous one fed (the printed reading), the Lyapunov laws with dead zone and
leakage, the printed ones (eq. 28) or none, the model feed-forward, none or the printed
``tau_fc`` (computed by the Python model and passed in). :class:`~onboard.control.faihsmc.
FaiHsmc` with ``FAI_IMPL = 1`` runs it where :func:`supported` says so, its Python form
otherwise ("sign" switching: the ablation of eq. 29 and 34, not transcribed).

A transcription of ``FaiHsmc.step`` with ``faihsmc_surfaces``' chains, ``_newton_smooth``,
``_solve`` on the smooth ``_ReachingLaw``, ``_adapt_lyapunov_smooth`` and ``_adapt``: the same
scalar operations in the same order (no ``fastmath``), so the same torque and internals bit for
bit (tests/unit/onboard/test_faihsmc_kernel.py). The state lives in one array (``MEMORY``) and
the operators' bank, both allocated once (the bank again for a new period).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from onboard.fractional import kernel as operator_kernel
from onboard.fractional import make_operator
from onboard.model_kernel import dynamics, njit

if TYPE_CHECKING:
    from onboard.control.faihsmc import FaiHsmcConfig
    from onboard.msgs import PlanarState, Reference

# gains (as CompiledLaw packs them), in this order
(G_K1, G_K2, G_C1, G_C2, G_EPS1, G_EPS2, G_RHO1, G_RHO2, G_KAPPA1, G_KAPPA2, G_BOUNDARY,
 G_MU_MAX, G_ETA_MAX, G_MU0, G_ETA0, G_ZONE, G_LEAK, G_LIMIT, G_ADAPTATION,
 G_PREVIOUS) = range(20)  # fmt: skip
ADAPTATIONS = ("lyapunov", "printed", "off")
"""``FaiHsmcVariant.adaptation`` by its code ``g[G_ADAPTATION]``."""
# memory: the two chains' integral and last e'', the adaptive estimates, the last torque
M_INTEGRAL, M_EDD_PREV, M_MU, M_ETA, M_U_PREV = 0, 2, 4, 6, 8
MEMORY = 9
DIAGNOSTICS = ("S", "S1", "S2", "Sd1", "Sd2", "mu1", "mu2", "eta1", "eta2", "den", "u_raw",
               "ff_nm", "sat", "phi_d", "e_x", "e_phi")  # fmt: skip
"""``FaiHsmc.step``'s diagnostics, the order of the kernel's ``diag`` output."""
_SOLVE_TOL_NM = 1e-7  # faihsmc's
_SOLVE_ITERATIONS = 60
_NEWTON_ITERATIONS = 6


def _residual(u: float, a0: float, a1: float, s0: float, s1: float, d00: float, d01: float,
              d10: float, d11: float, w0: float, w1: float, c: float, e1: float, e2: float,
              inv_b: float) -> tuple[float, float]:
    """The smooth ``_ReachingLaw(u)``: ``(r, dr/du)``, the same operations."""
    s = s0 + s1 * u
    r = a0 + a1 * u + e1 * s + c
    slope = a1 + e1 * s1
    t = math.tanh(s)
    r += e2 * t
    slope += e2 * (1.0 - t * t) * s1
    for k in range(2):
        d0, d1, w = (d00, d01, w0) if k == 0 else (d10, d11, w1)
        if w == 0.0:
            continue
        y = (d0 + d1 * u) * inv_b
        if -1.0 < y < 1.0:
            r += w * y
            slope += w * d1 * inv_b
        else:
            r += w if y > 0.0 else -w
    return r, slope


def _solve(a0: float, a1: float, s0: float, s1: float, d00: float, d01: float, d10: float,
           d11: float, w0: float, w1: float, c: float, e1: float, e2: float, inv_b: float,
           low: float, high: float, guess: float) -> float:
    """``faihsmc._solve`` on the smooth law (its Newton phase is ``_newton_smooth``'s)."""
    u = min(max(guess, low), high)
    for _ in range(_NEWTON_ITERATIONS):
        r, slope = _residual(u, a0, a1, s0, s1, d00, d01, d10, d11, w0, w1, c, e1, e2, inv_b)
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
    ra = _residual(a, a0, a1, s0, s1, d00, d01, d10, d11, w0, w1, c, e1, e2, inv_b)[0]
    rb = _residual(b, a0, a1, s0, s1, d00, d01, d10, d11, w0, w1, c, e1, e2, inv_b)[0]
    if (ra > 0.0) == (rb > 0.0) or ra == 0.0 or rb == 0.0:
        return a if abs(ra) <= abs(rb) else b
    side = 0
    x = a
    for _ in range(_SOLVE_ITERATIONS):
        x = (a * rb - b * ra) / (rb - ra)
        rx = _residual(x, a0, a1, s0, s1, d00, d01, d10, d11, w0, w1, c, e1, e2, inv_b)[0]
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


def step(g: np.ndarray, model: np.ndarray, mem: np.ndarray, start: bool, x: float, xd: float,
         phi: float, phid: float, x_ref: float, xd_ref: float, xdd_ref: float, phi_d: float,
         ff: float, dt: float, diag: np.ndarray) -> float:
    """One period of ``FaiHsmc.step`` with the integer chain (finite inputs, ``dt > 0``): the
    torque; ``mem`` and ``diag`` (``DIAGNOSTICS``) in place. ``start``: the chains start now
    (first step or a new period); ``ff``: the printed feed-forward ``-tau_fc`` (else 0.0)."""
    e_x, e_phi = x_ref - x, phi_d - phi
    ed_x, ed_phi = xd_ref - xd, -phid
    f1, f2, g1, g2 = dynamics(model, xd, phi, phid)
    edd00, edd01 = xdd_ref - f1, -g1
    edd10, edd11 = 0.0 - f2, -g2
    u_prev = mem[M_U_PREV]
    if start:
        mem[M_INTEGRAL] = mem[M_INTEGRAL + 1] = 0.0
        mem[M_EDD_PREV] = edd00 + edd01 * u_prev
        mem[M_EDD_PREV + 1] = edd10 + edd11 * u_prev
    eo00, eo01, eo10, eo11 = _operator_input(g, edd00, edd01, edd10, edd11, u_prev)
    inv_dt = 1.0 / dt
    two_k1, k1_2 = 2.0 * g[G_K1], g[G_K1] * g[G_K1]
    two_k2, k2_2 = 2.0 * g[G_K2], g[G_K2] * g[G_K2]
    # IntegerSurfaceChain.evaluate, both subsystems
    s1 = ed_x + two_k1 * e_x + k1_2 * (mem[M_INTEGRAL] + dt * e_x)
    sd1_0, sd1_1 = eo00 + two_k1 * ed_x + k1_2 * e_x, eo01
    sdd1_0 = (eo00 - mem[M_EDD_PREV]) * inv_dt + two_k1 * edd00 + k1_2 * ed_x
    sdd1_1 = eo01 * inv_dt + two_k1 * edd01
    s2 = ed_phi + two_k2 * e_phi + k2_2 * (mem[M_INTEGRAL + 1] + dt * e_phi)
    sd2_0, sd2_1 = eo10 + two_k2 * ed_phi + k2_2 * e_phi, eo11
    sdd2_0 = (eo10 - mem[M_EDD_PREV + 1]) * inv_dt + two_k2 * edd10 + k2_2 * ed_phi
    sdd2_1 = eo11 * inv_dt + two_k2 * edd11
    tau, u, saturated = law(g, mem, s1, sd1_0, sd1_1, sdd1_0, sdd1_1, s2, sd2_0, sd2_1, sdd2_0,
                            sdd2_1, g1, g2, phi_d, e_x, e_phi, ff, dt, diag)  # fmt: skip
    if not saturated:  # IntegerSurfaceChain.commit
        mem[M_INTEGRAL] += dt * e_x
        mem[M_INTEGRAL + 1] += dt * e_phi
    mem[M_EDD_PREV] = eo00 + eo01 * u
    mem[M_EDD_PREV + 1] = eo10 + eo11 * u
    return tau


def _operator_input(g: np.ndarray, edd00: float, edd01: float, edd10: float, edd11: float,
                    u_prev: float) -> tuple[float, float, float, float]:
    """``edd_ops`` of both subsystems (affine in ``u``): ``e''`` itself when the current torque
    is solved for, ``(e''(u_prev), 0)`` in the printed reading (``torque_solve`` "previous")."""
    if g[G_PREVIOUS] != 0.0:
        return edd00 + edd01 * u_prev, 0.0, edd10 + edd11 * u_prev, 0.0
    return edd00, edd01, edd10, edd11


def law(g: np.ndarray, mem: np.ndarray, s1: float, sd1_0: float, sd1_1: float, sdd1_0: float,
        sdd1_1: float, s2: float, sd2_0: float, sd2_1: float, sdd2_0: float, sdd2_1: float,
        g1: float, g2: float, phi_d: float, e_x: float, e_phi: float, ff: float, dt: float,
        diag: np.ndarray) -> tuple[float, float, bool]:
    """``FaiHsmc.step`` from the surfaces on (``S_i``; ``S_i'``, ``S_i''`` affine in ``u``): the
    second layer (eq. 30), the law solved (eq. 41-42), the clamp with the feed-forward ``ff``,
    the adaptive laws, ``diag``. ``(torque, u applied, saturated)``; the caller commits its
    chains with ``u``."""
    c1, c2 = g[G_C1], g[G_C2]
    ck2_0, ck2_1 = 2.0 * g[G_C1] * g[G_K1], 2.0 * g[G_C2] * g[G_K2]
    sl0, sl1 = c1 * sd1_0 + c2 * sd2_0, c1 * sd1_1 + c2 * sd2_1
    a0, a1 = c1 * sdd1_0 + c2 * sdd2_0, c1 * sdd1_1 + c2 * sdd2_1
    w0, w1 = ck2_0 * mem[M_MU], ck2_1 * mem[M_MU + 1]
    constant = ck2_0 * mem[M_ETA] * s1 + ck2_1 * mem[M_ETA + 1] * s2
    limit = g[G_LIMIT]
    # the Python form's "- feedforward_nm" / "+ feedforward_nm", also with ff = 0.0: x + 0.0
    # turns -0.0 into 0.0 there too (bit-identical, signed zeros included)
    low, high = -limit - ff, limit - ff
    u_raw = _solve(a0, a1, sl0, sl1, sd1_0, sd1_1, sd2_0, sd2_1, w0, w1, constant, g[G_EPS1],
                   g[G_EPS2], 1.0 / g[G_BOUNDARY], low, high, mem[M_U_PREV])  # fmt: skip
    u_ff = u_raw + ff
    tau = -limit if u_ff < -limit else limit if u_ff > limit else u_ff
    saturated = abs(u_ff) >= limit
    u = tau - ff
    s_value = sl0 + sl1 * u
    sdot1, sdot2 = sd1_0 + sd1_1 * u, sd2_0 + sd2_1 * u
    adaptation = g[G_ADAPTATION]
    if not saturated and adaptation == 1.0:  # _adapt, the printed eq. 28
        _adapt_printed_step(mem, g, 0, s1, sdot1, g[G_RHO1], g[G_KAPPA1], dt)
        _adapt_printed_step(mem, g, 1, s2, sdot2, g[G_RHO2], g[G_KAPPA2], dt)
    elif not saturated and adaptation == 0.0:  # _adapt_lyapunov_smooth
        zone, s = g[G_ZONE], s_value
        if zone > 0.0:
            s = s - zone if s > zone else s + zone if s < -zone else 0.0
        leak = g[G_LEAK] * dt
        _adapt_step(mem, g, 0, s, s1, sdot1, g[G_RHO1], g[G_KAPPA1], leak, dt)
        _adapt_step(mem, g, 1, s, s2, sdot2, g[G_RHO2], g[G_KAPPA2], leak, dt)
    mem[M_U_PREV] = u
    diag[0], diag[1], diag[2], diag[3], diag[4] = s_value, s1, s2, sdot1, sdot2
    diag[5], diag[6], diag[7], diag[8] = mem[M_MU], mem[M_MU + 1], mem[M_ETA], mem[M_ETA + 1]
    diag[9], diag[10], diag[11] = ck2_0 * g1 + ck2_1 * g2, u_raw, ff
    diag[12], diag[13], diag[14], diag[15] = 1.0 if saturated else 0.0, phi_d, e_x, e_phi
    return tau, u, saturated


def _adapt_step(mem: np.ndarray, g: np.ndarray, i: int, s: float, s_i: float, sd_i: float,
                rho: float, kappa: float, leak: float, dt: float) -> None:
    """One subsystem of ``_adapt_lyapunov_smooth`` (``s`` already through the dead zone)."""
    mu_max, eta_max = g[G_MU_MAX], g[G_ETA_MAX]
    y = sd_i / g[G_BOUNDARY]
    sat_i = -1.0 if y < -1.0 else 1.0 if y > 1.0 else y
    mu, eta = mem[M_MU + i], mem[M_ETA + i]
    m = mu + rho * s * sat_i * dt - leak * (mu - g[G_MU0])
    n = eta + kappa * s * s_i * dt - leak * (eta - g[G_ETA0])
    mem[M_MU + i] = 0.0 if m < 0.0 else mu_max if m > mu_max else m
    mem[M_ETA + i] = 0.0 if n < 0.0 else eta_max if n > eta_max else n


def _adapt_printed_step(mem: np.ndarray, g: np.ndarray, i: int, s_i: float, sd_i: float,
                        rho: float, kappa: float, dt: float) -> None:
    """One subsystem of ``_adapt`` with the printed laws (eq. 28): ``mu_i' = rho_i S_i
    sign(S_i')``, ``eta_i' = kappa_i S_i``, no dead zone, no leakage, bounds +-max."""
    sign = 1.0 if sd_i > 0.0 else -1.0 if sd_i < 0.0 else 0.0
    mu_rate, eta_rate, leak = rho * s_i * sign, kappa * s_i, 0.0
    mu, eta = mem[M_MU + i], mem[M_ETA + i]
    m = mu + mu_rate * dt - leak * (mu - g[G_MU0])
    n = eta + eta_rate * dt - leak * (eta - g[G_ETA0])
    mu_max, eta_max = g[G_MU_MAX], g[G_ETA_MAX]
    mem[M_MU + i] = -mu_max if m < -mu_max else mu_max if m > mu_max else m
    mem[M_ETA + i] = -eta_max if n < -eta_max else eta_max if n > eta_max else n


def step_fractional(g: np.ndarray, model: np.ndarray, mem: np.ndarray, index: np.ndarray,
                    coef: np.ndarray, state: np.ndarray, d_alpha: bool, start: bool, x: float,
                    xd: float, phi: float, phid: float, x_ref: float, xd_ref: float,
                    xdd_ref: float, phi_d: float, ff: float, dt: float,
                    diag: np.ndarray) -> float:
    """:func:`step` with the fractional chains (``alpha < 1``): ``FractionalSurfaceChain`` or,
    with ``d_alpha``, ``DAlphaSurfaceChain``, their operators in the bank ``index, coef, state``
    (``CHAIN_OPERATORS`` per subsystem, in :func:`chain_orders`' order)."""
    e_x, e_phi = x_ref - x, phi_d - phi
    ed_x, ed_phi = xd_ref - xd, -phid
    f1, f2, g1, g2 = dynamics(model, xd, phi, phid)
    edd00, edd01 = xdd_ref - f1, -g1
    edd10, edd11 = 0.0 - f2, -g2
    if start:  # the chains' start: Caputo on e only
        for k in range(2 * CHAIN_OPERATORS):
            operator_kernel.reset(index, coef, state, k, 0.0)
        operator_kernel.reset(index, coef, state, 0, e_x)
        operator_kernel.reset(index, coef, state, CHAIN_OPERATORS, e_phi)
    eo00, eo01, eo10, eo11 = _operator_input(g, edd00, edd01, edd10, edd11, mem[M_U_PREV])
    s1, sd1_0, sd1_1, sdd1_0, sdd1_1 = _evaluate(index, coef, state, 0, d_alpha, g[G_K1], e_x,
                                                 ed_x, edd00, edd01, eo00, eo01)  # fmt: skip
    s2, sd2_0, sd2_1, sdd2_0, sdd2_1 = _evaluate(index, coef, state, CHAIN_OPERATORS, d_alpha,
                                                 g[G_K2], e_phi, ed_phi, edd10, edd11, eo10,
                                                 eo11)  # fmt: skip
    tau, u, _saturated = law(g, mem, s1, sd1_0, sd1_1, sdd1_0, sdd1_1, s2, sd2_0, sd2_1, sdd2_0,
                             sdd2_1, g1, g2, phi_d, e_x, e_phi, ff, dt, diag)  # fmt: skip
    applied = eo00 + eo01 * u  # the chains' commit: the e'' fed, of the applied torque
    operator_kernel.step(index, coef, state, 4, applied)
    operator_kernel.step(index, coef, state, 5, applied)
    applied = eo10 + eo11 * u
    operator_kernel.step(index, coef, state, CHAIN_OPERATORS + 4, applied)
    operator_kernel.step(index, coef, state, CHAIN_OPERATORS + 5, applied)
    return tau


def _evaluate(index: np.ndarray, coef: np.ndarray, state: np.ndarray, first: int,
              d_alpha: bool, k: float, e: float, ed: float, edd0: float, edd1: float,
              eo0: float, eo1: float) -> tuple[float, float, float, float, float]:
    """One chain's ``evaluate(e, ed, edd, edd_ops)``: ``S``, ``S'`` or ``D^a S`` (value,
    slope), its derivative (value, slope); operators ``first ..`` in :func:`chain_orders`'
    order."""
    two_k, k2 = 2.0 * k, k * k
    op = operator_kernel
    s = (op.step(index, coef, state, first, e) + two_k * e
         + k2 * op.step(index, coef, state, first + 1, e))  # fmt: skip
    p_free = op.preview(index, coef, state, first + 4, 0.0)
    q_free = op.preview(index, coef, state, first + 5, 0.0)
    p_gain = op.gain_now(index, coef, first + 4)
    q_gain = op.gain_now(index, coef, first + 5)
    if d_alpha:  # DAlphaSurfaceChain.evaluate
        layer = (op.step(index, coef, state, first + 2, ed)
                 + two_k * op.step(index, coef, state, first + 3, ed) + k2 * e)  # fmt: skip
        free = p_free + two_k * q_free
        gain = p_gain + two_k * q_gain
        return s, layer, 0.0, free + gain * eo0 + k2 * ed, gain * eo1
    s_dot = (op.step(index, coef, state, first + 2, ed) + two_k * ed
             + k2 * op.step(index, coef, state, first + 3, ed))  # fmt: skip
    free = p_free + k2 * q_free
    gain = p_gain + k2 * q_gain
    return s, s_dot, 0.0, free + gain * eo0 + two_k * edd0, gain * eo1 + two_k * edd1


CHAIN_OPERATORS = 6
"""Operators per fractional chain (:func:`chain_orders`)."""


def chain_orders(alpha: float, second_layer: str) -> tuple[float, ...]:
    """The orders of one chain's operators as ``faihsmc_surfaces`` builds them, paired
    ``(P, Q)`` on ``e``, ``e'``, ``e''``: ``D^a, D^-a`` three times ("derivative"), or
    ``D^a, D^-a`` then ``D^(2a-1), D^(a-1)`` twice ("d-alpha")."""
    if second_layer == "d-alpha":
        return alpha, -alpha, 2.0 * alpha - 1.0, alpha - 1.0, 2.0 * alpha - 1.0, alpha - 1.0
    return (alpha, -alpha) * 3


def supported(config: FaiHsmcConfig) -> bool:
    """True when ``config`` is of the family the kernels transcribe (module docstring) and
    numba is there."""
    return njit is not None and config.variant.switching == "smooth"


class CompiledLaw:
    """The kernels' arrays for one controller: gains, model constants, memory, diagnostics and,
    for ``alpha < 1``, the chains' operators (an :class:`~onboard.fractional.kernel.OperatorBank`
    built for each new period, as the Python form builds its chains)."""

    def __init__(self, config: FaiHsmcConfig, model_constants: np.ndarray, limit_nm: float) -> None:
        g, v = config.gains, config.variant
        self._gains = np.array([g.k1, g.k2, g.c1, g.c2, g.eps1, g.eps2, g.rho1, g.rho2, g.kappa1,
                                g.kappa2, g.sat_boundary, g.mu_max, g.eta_max, g.mu0, g.eta0,
                                g.adapt_deadzone, g.leak_per_s, limit_nm,
                                ADAPTATIONS.index(v.adaptation),
                                float(v.torque_solve == "previous")])  # fmt: skip
        self._model = model_constants
        self._mem = np.zeros(MEMORY)
        self._diag = np.zeros(len(DIAGNOSTICS))
        self._dt_s = math.nan  # the period the chains started with (none yet)
        self._fractional = g.alpha != 1.0  # faihsmc_surfaces.make_surface_chain's test
        self._d_alpha = v.second_layer == "d-alpha"
        self._orders = chain_orders(g.alpha, v.second_layer)
        self._method, self._options = v.fractional, dict(v.fractional_options)
        self._bank: operator_kernel.OperatorBank | None = None
        self._bank_dt_s = math.nan
        self.reset()
        mem = self._mem.copy()  # loaded from the disk cache (or compiled) now
        if self._fractional:
            bank = operator_kernel.pass_through_bank(2 * CHAIN_OPERATORS)
            step_fractional(self._gains, self._model, mem, *bank, False, True, 0.0, 0.0, 0.0,
                            0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.002, self._diag)  # fmt: skip
        else:
            step(self._gains, self._model, mem, True, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                 0.0, 0.002, self._diag)  # fmt: skip

    def reset(self) -> None:
        """As ``FaiHsmc.reset``: the estimates to ``mu0``/``eta0``, the chains restart."""
        mem, g = self._mem, self._gains
        mem[:] = 0.0
        mem[M_MU] = mem[M_MU + 1] = g[G_MU0]
        mem[M_ETA] = mem[M_ETA + 1] = g[G_ETA0]
        self._dt_s = math.nan

    def _operators(self, dt_s: float) -> operator_kernel.OperatorBank:
        """Both chains' operators for period ``dt_s`` (``faihsmc_surfaces``' constructors, so
        their coefficients and errors); rebuilt only for a new period."""
        if self._bank is None or dt_s != self._bank_dt_s:
            operators = [make_operator(order, dt_s, self._method, **self._options)
                         for _subsystem in range(2) for order in self._orders]  # fmt: skip
            self._bank, self._bank_dt_s = operator_kernel.pack(operators), dt_s
        return self._bank

    def step(
        self, state: PlanarState, reference: Reference, dt_s: float, phi_d: float,
        feedforward_nm: float,
    ) -> tuple[float, dict[str, float]]:
        """``FaiHsmc.step`` for finite inputs and ``dt_s > 0``: torque and diagnostics
        (``feedforward_nm``: the printed ``-tau_fc``, else 0.0)."""
        if not math.isfinite(state.phid_rad_s * state.phid_rad_s):
            # where the Python form's phid**2 raises (before any state changes); numba's inf
            # would go on into a torque
            raise OverflowError("math range error: phid**2")
        start = dt_s != self._dt_s
        if self._fractional:
            bank = self._operators(dt_s) if start else self._bank
            assert bank is not None
            self._dt_s = dt_s
            tau = step_fractional(self._gains, self._model, self._mem, bank.layout, bank.coef,
                                  bank.state, self._d_alpha, start, state.x_m, state.xd_m_s,
                                  state.phi_rad, state.phid_rad_s, reference.x_m,
                                  reference.xd_m_s, reference.xdd_m_s2, phi_d,
                                  feedforward_nm, dt_s, self._diag)  # fmt: skip
        else:
            self._dt_s = dt_s
            tau = step(self._gains, self._model, self._mem, start, state.x_m, state.xd_m_s,
                       state.phi_rad, state.phid_rad_s, reference.x_m, reference.xd_m_s,
                       reference.xdd_m_s2, phi_d, feedforward_nm, dt_s, self._diag)  # fmt: skip
        (s, s1, s2, sd1, sd2, mu1, mu2, eta1, eta2, den, u_raw, ff_nm, saturated, phi_d, e_x,
         e_phi) = self._diag.tolist()  # fmt: skip
        return tau, {  # a literal: twice as fast as dict(zip(DIAGNOSTICS, ...))
            "S": s, "S1": s1, "S2": s2, "Sd1": sd1, "Sd2": sd2, "mu1": mu1, "mu2": mu2,
            "eta1": eta1, "eta2": eta2, "den": den, "u_raw": u_raw, "ff_nm": ff_nm,
            "sat": saturated, "phi_d": phi_d, "e_x": e_x, "e_phi": e_phi,
        }  # fmt: skip


if njit is not None:
    _residual = njit(cache=True, nogil=True)(_residual)
    _solve = njit(cache=True, nogil=True)(_solve)
    _adapt_step = njit(cache=True, nogil=True)(_adapt_step)
    _adapt_printed_step = njit(cache=True, nogil=True)(_adapt_printed_step)
    _operator_input = njit(cache=True, nogil=True)(_operator_input)
    law = njit(cache=True, nogil=True)(law)
    step = njit(cache=True, nogil=True)(step)
    _evaluate = njit(cache=True, nogil=True)(_evaluate)
    step_fractional = njit(cache=True, nogil=True)(step_fractional)
