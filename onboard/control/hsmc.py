"""Classical hierarchical sliding-mode control (HSMC), the baseline of paper Tables 2-5.

A RECONSTRUCTION: the paper cites HSMC/AHSMC ([20]-[22]) without giving the laws. This follows
docs/paper.md section 5, closest public source Yu Tao, Sun Hanxu et al., "Positioning control of a
spherical robot based on adaptive hierarchical sliding mode control" (2018)::

    e1 = x - x_d    e2 = xd - xd_d    e3 = phi - phi_d    e4 = phid - phid_d
    s1 = c1 e1 + e2        s2 = c2 e3 + e4        S = a s1 + s2                     (surfaces)
    u  = [a (xdd_d - c1 e2 - f1) + (phidd_d - c2 e4 - f2) - k S - eta sgn(S)] / (a g1 + g2)

so that ``S' = -k S - eta sgn(S)`` on the model. ``f``, ``g`` come from
``NominalModel.dynamics`` (friction and drag folded into ``f``, docs/paper.md section 9);
``phi_d`` is the balance angle of the reference speed (corrected eq. 13, drag included),
``phid_d = phidd_d = 0`` (a constant-speed reference; for an accelerating reference
``phi_d`` should be the steady lean, otherwise S = 0 parks ``e1 = -c2 e3 / (a c1)``).

``sgn`` defaults to the boundary layer ``sat(S / Phi)`` (``layer_rad_s > 0``), as practitioners
run it to avoid chattering; ``layer_rad_s = 0`` gives the pure ``sgn``.

Denominator guard. ``g1 < 0`` near ``phi = 0`` (non-minimum phase, docs/paper.md section 3), so
``a g1 + g2`` shrinks as ``a`` grows: 9.04 - 0.246 a at rest (BYQ-GS), zero at a ~ 37. Its
numerator is linear in ``cos(phi)`` and ``det M > 0``, so it is positive at every swing angle iff
it is positive at rest; its minimum over the swing is at rest for a >~ 8 and near 40-60 deg below
(7.45 at 40 deg for the default a = 4.5). The constructor refuses gains whose minimum over
``phi`` in [0, 180] deg is below ``den_min``; at run time a value below ``den_min`` (or NaN) is
replaced by ``den_min``, and the torque is saturated at ``torque_limit_nm``.

Default gains (by analysis, ``onboard/control/stability.py``). With the exact model inverse the
linearised loop splits into the reaching pole ``-(k + eta/Phi)`` and the three poles of the
sliding dynamics on ``S = 0``, which depend on ``(c1, c2, a)`` only. The notes' prototype
("proto": 1, 20, 5, 2) has poles -0.82 +- 1.0j, -21.4, -4 (zeta 0.63) and converges in
5.8 / 5.9 / 6.2 s at 3 / 3.5 / 4 m/s on the rigid plant (confirming docs/paper.md section 9).
A scan of (c1, c2, a) for stable loops with damping > 0.55, then closed-loop runs from rest at
3 and 4 m/s ranked by convergence time with the pendulum below ~60 deg (the 70 deg limit with
margin), gave the default (c1, c2, a, k, eta, Phi) = (0.8, 15, 4.5, 2, 1, 0.5): poles
-1.02 +- 0.80j, -4.0 (reaching), -15.0 (zeta 0.79) at 3-4 m/s; t_r 4.0 / 4.1 / 4.4 s,
e_x-max 2.0 / 2.4 / 2.9 m, pendulum peak 38 / 45 / 52 deg, torque saturated for 0 s (3 m/s)
and 0.57 s (4 m/s) at the start. Larger ``c1`` or ``a/c2`` converge faster but swing the
pendulum past 60 deg at 4 m/s.
No integral action: a plant whose resistance differs from the model parks ``e1`` off zero
(0.13 m with sponge-level rolling resistance; tests/unit/onboard/test_stability.py).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from onboard.control.base import Diagnostics, clamp
from onboard.model import NominalModel
from onboard.msgs import PlanarState, Reference


@dataclass(frozen=True, slots=True)
class HsmcGains:
    """HSMC gains; ``S`` is in rad/s (``a`` converts m/s of ``s1`` to rad/s)."""

    c1_per_s: float = 0.8
    c2_per_s: float = 15.0
    a_rad_per_m: float = 4.5
    k_per_s: float = 2.0
    eta_rad_s2: float = 1.0
    layer_rad_s: float = 0.5
    den_min_rad_s2_nm: float = 1.0


PRESETS: dict[str, HsmcGains] = {
    "default": HsmcGains(),
    "proto": HsmcGains(c1_per_s=1.0, c2_per_s=20.0, a_rad_per_m=5.0, k_per_s=2.0),
}

_FAULT: Diagnostics = {"fault": 1.0}


def inputs_finite(state: PlanarState, reference: Reference, dt_s: float) -> bool:
    """True when every input is finite and ``dt_s >= 0`` (one ``isfinite`` on a sum: NaN/inf
    propagate through it)."""
    total = (
        state.x_m + state.xd_m_s + state.phi_rad + state.phid_rad_s
        + reference.x_m + reference.xd_m_s + reference.xdd_m_s2 + dt_s
    )
    return math.isfinite(total) and dt_s >= 0.0


class Hsmc:
    """HSMC controller (module docstring). Non-finite input (or ``dt_s < 0``, or a finite input
    so large the arithmetic overflows) returns torque 0 (the pendulum then hangs passively, the
    safe state), diagnostics ``{"fault": 1}``, and leaves the controller state untouched."""

    name = "hsmc"

    def __init__(
        self,
        gains: HsmcGains = PRESETS["default"],
        *,
        model: NominalModel | None = None,
        torque_limit_nm: float | None = None,
    ) -> None:
        self.gains = gains
        self.model = model if model is not None else NominalModel()
        self.torque_limit_nm = (
            self.model.params.torque_limit_nm if torque_limit_nm is None else torque_limit_nm
        )
        self.den_swing_min = min(
            gains.a_rad_per_m * d.g1_m_s2_per_nm + d.g2_rad_s2_per_nm
            for d in (self.model.dynamics(0.0, math.radians(0.5 * i), 0.0) for i in range(361))
        )
        if gains.a_rad_per_m <= 0.0 or not self.den_swing_min >= gains.den_min_rad_s2_nm:
            raise ValueError(
                f"a = {gains.a_rad_per_m} gives min a g1 + g2 = {self.den_swing_min:.3f} over the"
                f" swing (needs a > 0 and >= den_min {gains.den_min_rad_s2_nm}); reduce a"
            )
        self.reset()

    def reset(self) -> None:
        """HSMC has no history (only a cache of the balance angle of the reference speed)."""
        self._phi_d_for = math.nan
        self._phi_d_rad = 0.0

    def _phi_d(self, speed_m_s: float) -> float:
        """Balance angle of the reference speed, recomputed only when the speed changes."""
        if speed_m_s != self._phi_d_for:
            self._phi_d_rad = self.model.balance_angle_rad(speed_m_s)
            self._phi_d_for = speed_m_s
        return self._phi_d_rad

    # --- the law ----------------------------------------------------------------------------
    def _eta(self) -> float:
        """Switching gain used this step (the adaptive subclass returns its estimate)."""
        return self.gains.eta_rad_s2

    def _core(
        self, state: PlanarState, reference: Reference
    ) -> tuple[float, float, float, float, float, float]:
        """``(S, s1, s2, e3, numerator of u_eq, guarded denominator)``."""
        g = self.gains
        d = self.model.dynamics(state.xd_m_s, state.phi_rad, state.phid_rad_s)
        e1 = state.x_m - reference.x_m
        e2 = state.xd_m_s - reference.xd_m_s
        e3 = state.phi_rad - self._phi_d(reference.xd_m_s)
        e4 = state.phid_rad_s
        s1 = g.c1_per_s * e1 + e2
        s2 = g.c2_per_s * e3 + e4
        big_s = g.a_rad_per_m * s1 + s2
        num = (
            g.a_rad_per_m * (reference.xdd_m_s2 - g.c1_per_s * e2 - d.f1_m_s2)
            - g.c2_per_s * e4 - d.f2_rad_s2
        )
        den = g.a_rad_per_m * d.g1_m_s2_per_nm + d.g2_rad_s2_per_nm
        if not den >= g.den_min_rad_s2_nm:  # also catches NaN
            den = g.den_min_rad_s2_nm
        return big_s, s1, s2, e3, num, den

    def _adapt(self, big_s: float, saturated: bool, dt_s: float) -> None:
        """Hook for the adaptive subclass (runs after the torque is known)."""

    def step(
        self, state: PlanarState, reference: Reference, dt_s: float
    ) -> tuple[float, Diagnostics]:
        """One control period: saturated torque (N m) and diagnostics."""
        if not inputs_finite(state, reference, dt_s):
            return 0.0, dict(_FAULT)
        g = self.gains
        try:
            big_s, s1, s2, e3, num, den = self._core(state, reference)
        except (ArithmeticError, ValueError):  # e.g. phid**2 overflow on absurd finite input
            return 0.0, dict(_FAULT)
        eta = self._eta()
        layer = g.layer_rad_s
        sw = clamp(big_s / layer, -1.0, 1.0) if layer > 0.0 else (big_s > 0.0) - (big_s < 0.0)
        u = (num - g.k_per_s * big_s - eta * sw) / den
        lim = self.torque_limit_nm
        tau = clamp(u, -lim, lim)
        if not math.isfinite(tau):
            return 0.0, dict(_FAULT)
        saturated = tau != u
        self._adapt(big_s, saturated, dt_s)
        return tau, {
            "S": big_s, "s1": s1, "s2": s2, "e3": e3, "eta": eta, "u_eq": num / den,
            "u": u, "den": den, "sat": float(saturated), "fault": 0.0,
        }

    # --- stability.Linearisable ---------------------------------------------------------------
    def internal_guess(self, reference: Reference) -> tuple[float, ...]:
        """No internal states."""
        return ()

    def continuous_law(
        self, state: PlanarState, reference: Reference, internal: Sequence[float]
    ) -> tuple[float, tuple[float, ...]]:
        """The law with ``sat`` in its linear region (gain ``k + eta/Phi``; pure ``sgn`` is
        linearised without its switching term: same sliding poles, reaching pole ``-k``)."""
        g = self.gains
        big_s, _s1, _s2, _e3, num, den = self._core(state, reference)
        gain = g.k_per_s + (self._eta() / g.layer_rad_s if g.layer_rad_s > 0.0 else 0.0)
        return (num - gain * big_s) / den, ()
