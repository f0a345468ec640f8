"""First-layer sliding surfaces of F-AIHSMC (eq. 21) and their first two derivatives (eq. 22).

For one subsystem with error ``e`` (``e_x = x_d - x`` or ``e_phi = phi_d - phi``)::

    S    = D^a e    + 2 k e    + k^2 D^-a e          (eq. 21)
    S'   = D^a e'   + 2 k e'   + k^2 D^-a e'         (first derivative, used in S of eq. 30)
    S''  = D^a e''  + 2 k e''  + k^2 D^-a e''        (eq. 22, the paper's "Sdot": holds u)

``D^(a+2) e`` is never discretised directly: the fractional part acts on ``e''`` (docs/paper.md
section 4). ``e''`` depends on the current torque through the model, ``e''(u) = edd0 + edd_u u``,
so the surfaces that contain it are returned as affine functions ``(value_at_0, slope_per_nm)``
and the operator histories are committed only once the applied torque is known. ``edd`` is the
``e''`` of the explicit ``2 k e''`` term; ``edd_ops`` feeds the operators (the same affine
function when solving for the current torque; ``(e''(u_prev), 0)`` for the law as printed).

``alpha = 1`` is the exact integer special case (eq. 20): each operator output is then the
neighbouring signal of the chain ``(integral e, e, e', e'', d/dt e'')``.

The ``"d-alpha"`` second layer (docs/fractional.md) replaces ``S'`` by ``D^a S`` and ``S''`` by
its derivative::

    D^a S    = D^(2a-1) e'  + 2 k D^(a-1) e'  + k^2 e     (= S' at a = 1)
    (D^a S)' = D^(2a-1) e'' + 2 k D^(a-1) e'' + k^2 e'    (= S'' at a = 1; holds u)

whose low-frequency limit from ``e`` is the stiffness ``k^2`` (``S'`` tends to 0 for a < 1).
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol

from onboard.fractional import make_operator

Affine = tuple[float, float]


class SurfaceValues(NamedTuple):
    """``S`` (a value), ``S'`` and ``S''`` (affine in the current torque: ``(at u=0, d/du)``).

    A NamedTuple, not a frozen dataclass: it is built twice per control tick."""

    s: float
    s_dot: Affine
    s_ddot: Affine


class SurfaceChain(Protocol):
    """Streaming evaluation of one subsystem's surfaces."""

    def start(self, e: float, ed: float, edd: float) -> None:
        """Reset all history at the first sample."""

    def evaluate(self, e: float, ed: float, edd: Affine, edd_ops: Affine) -> SurfaceValues:
        """Surfaces at this sample; advances the ``e`` and ``e'`` operators."""
        ...

    def commit(self, e: float, edd: float, *, integrate: bool) -> None:
        """Advance the ``e''`` operators with the value produced by the applied torque."""


class FractionalSurfaceChain:
    """Eq. 21-22 with ``0 < alpha < 1``: six streaming operators (D^a and D^-a on e, e', e'')."""

    def __init__(
        self, k: float, alpha: float, dt_s: float, method: str, options: dict[str, Any]
    ) -> None:
        self._two_k = 2.0 * k
        self._k2 = k * k
        self._d = [make_operator(alpha, dt_s, method, **options) for _ in range(3)]
        self._i = [make_operator(-alpha, dt_s, method, **options) for _ in range(3)]

    def start(self, e: float, ed: float, edd: float) -> None:
        # Caputo start on e only. Subtracting e'(0) or e''(0) from the derivative chains would
        # subtract a ramp or parabola from e, which the operators' finite DC gain turns into a
        # permanent bias (docs/paper.md section 4): those chains start from zero history.
        for op in (*self._d, *self._i):
            op.reset(0.0)
        self._d[0].reset(e)

    def evaluate(self, e: float, ed: float, edd: Affine, edd_ops: Affine) -> SurfaceValues:
        d_e, d_ed, d_edd = self._d
        i_e, i_ed, i_edd = self._i
        s = d_e.step(e) + self._two_k * e + self._k2 * i_e.step(e)
        s_dot = d_ed.step(ed) + self._two_k * ed + self._k2 * i_ed.step(ed)
        free = d_edd.preview(0.0) + self._k2 * i_edd.preview(0.0)
        gain = d_edd.gain_now + self._k2 * i_edd.gain_now
        s_ddot = (
            free + gain * edd_ops[0] + self._two_k * edd[0],
            gain * edd_ops[1] + self._two_k * edd[1],
        )
        return SurfaceValues(s, (s_dot, 0.0), s_ddot)

    def commit(self, e: float, edd: float, *, integrate: bool) -> None:
        self._d[2].step(edd)
        self._i[2].step(edd)


class DAlphaSurfaceChain:
    """The ``"d-alpha"`` second layer with ``0 < alpha < 1``: ``S`` (eq. 21), ``D^a S`` and its
    derivative (module docstring), from six streaming operators. ``k^2 e`` and ``k^2 e'`` are
    explicit, so the position stiffness does not depend on the operators' accuracy."""

    def __init__(
        self, k: float, alpha: float, dt_s: float, method: str, options: dict[str, Any]
    ) -> None:
        self._two_k = 2.0 * k
        self._k2 = k * k
        self._surface = [make_operator(order, dt_s, method, **options) for order in (
            alpha, -alpha)]
        self._rate = [make_operator(order, dt_s, method, **options) for order in (
            2.0 * alpha - 1.0, alpha - 1.0)]
        self._accel = [make_operator(order, dt_s, method, **options) for order in (
            2.0 * alpha - 1.0, alpha - 1.0)]

    def start(self, e: float, ed: float, edd: float) -> None:
        # Caputo start on e only, as in FractionalSurfaceChain
        for op in (*self._surface, *self._rate, *self._accel):
            op.reset(0.0)
        self._surface[0].reset(e)

    def evaluate(self, e: float, ed: float, edd: Affine, edd_ops: Affine) -> SurfaceValues:
        d_e, i_e = self._surface
        p_ed, q_ed = self._rate
        p_edd, q_edd = self._accel
        two_k, k2 = self._two_k, self._k2
        s = d_e.step(e) + two_k * e + k2 * i_e.step(e)
        layer = p_ed.step(ed) + two_k * q_ed.step(ed) + k2 * e
        free = p_edd.preview(0.0) + two_k * q_edd.preview(0.0)
        gain = p_edd.gain_now + two_k * q_edd.gain_now
        rate = (free + gain * edd_ops[0] + k2 * ed, gain * edd_ops[1])
        return SurfaceValues(s, (layer, 0.0), rate)

    def commit(self, e: float, edd: float, *, integrate: bool) -> None:
        self._accel[0].step(edd)
        self._accel[1].step(edd)


class IntegerSurfaceChain:
    """Eq. 20 (``alpha = 1``) exactly: ``S = e' + 2ke + k^2 int e``, ``S' = e'' + 2ke' + k^2 e``,
    ``S'' = d/dt e'' + 2k e'' + k^2 e'`` with a backward difference for ``d/dt e''``.

    The integral uses backward Euler and stops while ``integrate`` is false (anti-windup)."""

    def __init__(self, k: float, dt_s: float) -> None:
        self._two_k = 2.0 * k
        self._k2 = k * k
        self._dt_s = dt_s
        self._integral = 0.0
        self._edd_prev = 0.0

    def start(self, e: float, ed: float, edd: float) -> None:
        self._integral = 0.0
        self._edd_prev = edd

    def evaluate(self, e: float, ed: float, edd: Affine, edd_ops: Affine) -> SurfaceValues:
        integral = self._integral + self._dt_s * e
        s = ed + self._two_k * e + self._k2 * integral
        s_dot = (edd_ops[0] + self._two_k * ed + self._k2 * e, edd_ops[1])
        inv_dt = 1.0 / self._dt_s
        s_ddot = (
            (edd_ops[0] - self._edd_prev) * inv_dt + self._two_k * edd[0] + self._k2 * ed,
            edd_ops[1] * inv_dt + self._two_k * edd[1],
        )
        return SurfaceValues(s, s_dot, s_ddot)

    def commit(self, e: float, edd: float, *, integrate: bool) -> None:
        if integrate:
            self._integral += self._dt_s * e
        self._edd_prev = edd


def make_surface_chain(
    k: float, alpha: float, dt_s: float, method: str, options: dict[str, Any],
    second_layer: str = "derivative",
) -> SurfaceChain:
    """The integer chain for ``alpha == 1`` (both second layers coincide there), else the
    fractional one of ``second_layer`` ("derivative": ``S'``, eq. 30; "d-alpha": ``D^a S``)."""
    if alpha == 1.0:
        return IntegerSurfaceChain(k, dt_s)
    if second_layer == "d-alpha":
        return DAlphaSurfaceChain(k, alpha, dt_s, method, options)
    return FractionalSurfaceChain(k, alpha, dt_s, method, options)
