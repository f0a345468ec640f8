"""Al-Alaoui + continued fraction expansion (CFE) discretisation of ``s^alpha`` (paper eq. 17-18).

Any CFE order is the diagonal Pade approximant of ``((1 - x)/(1 + x/7))^alpha`` at ``x = 0``,
``x = z^-1``, computed in closed form (hypergeometric polynomials), so it stays exact as alpha
approaches +-1; order 3 is the paper's and equals the closed form in docs/paper.md section 4 (the
printed eq. 18 is garbled). Accurate to 1 dB / 5 deg only in a narrow band of ``w T`` (order 3,
T = 2 ms: 37-377 rad/s for |alpha| = 0.3, 47-227 for 0.5, 46-185 for 0.65, 25-137 for 0.9);
below it the filter is nearly a constant gain, so ``D^-alpha`` gives no true integral action.
"""

from __future__ import annotations

import math
import operator

import numpy as np
from numpy.polynomial import polynomial as npoly

from onboard.fractional.base import SosOperator, check_order, check_period, integer_zpk, split_order

MAX_CFE_ORDER = 10
"""Highest CFE order accepted: beyond it the filter's roots cannot be found reliably in float64."""


def cfe_coefficients(alpha: float, order: int, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Al-Alaoui + CFE approximation of ``s^alpha`` (eq. 17-18): ``(8/(7T))^alpha P(x)/Q(x)``.

    ``P/Q`` is the ``[order/order]`` Pade approximant of ``((1 - x)/(1 + x/7))^alpha``,
    ``x = z^-1``. Returns ``(b, a)`` with ``a[0] == 1``, lowest power of ``z^-1`` first
    (``alpha == 0`` gives ``[1], [1]``). ``alpha`` must lie in the open interval (-1, 1), where the
    filter is stable and minimum-phase; compose larger orders with integer parts.
    """
    alpha = float(alpha)
    if not (math.isfinite(alpha) and -1.0 < alpha < 1.0):
        raise ValueError(
            f"CFE alpha must be a finite number in the open interval (-1, 1), got {alpha!r}; "
            "split larger orders into an integer part and a fraction (make_operator does)"
        )
    order, T = _check_cfe_order(order), check_period(T)
    if alpha == 0.0:
        return np.ones(1), np.ones(1)
    p = _pade_in_x(_hypergeometric(order, -alpha - order))
    q = _pade_in_x(_hypergeometric(order, alpha - order))
    return p / q[0] * (8.0 / (7.0 * T)) ** alpha, q / q[0]


def _check_cfe_order(order: int) -> int:
    """``order`` as an int; ValueError unless it is in 1..MAX_CFE_ORDER."""
    order = operator.index(order)
    if not 1 <= order <= MAX_CFE_ORDER:
        raise ValueError(f"CFE order must be an integer in 1..{MAX_CFE_ORDER}, got {order}")
    return order


def _hypergeometric(n: int, b: float) -> np.ndarray:
    """Coefficients of the terminating series ``2F1(-n, b; -2n; y)``, lowest power first.

    With ``b = -a - n`` (``b = a - n``) it is the numerator (denominator) of the ``[n/n]`` Pade
    approximant of ``(1 - y)^a``, a closed form that needs no ill-conditioned Pade solve.
    """
    coeffs = [1.0]
    for k in range(n):
        coeffs.append(coeffs[-1] * (k - n) * (b + k) / ((k - 2 * n) * (k + 1)))
    return np.array(coeffs)


def _pade_in_x(coeffs_y: np.ndarray) -> np.ndarray:
    """``(1 + x/7)^n sum_k c_k y^k`` as a polynomial in ``x`` for ``y = (8x/7)/(1 + x/7)``, so that
    ``(1 - y)^a = ((1 - x)/(1 + x/7))^a``; diagonal Pade approximants are invariant under this
    change of variable."""
    n = len(coeffs_y) - 1
    result = np.zeros(n + 1)
    for k, c in enumerate(coeffs_y):
        term = npoly.polymul(npoly.polypow([0.0, 8 / 7], k), npoly.polypow([1.0, 1 / 7], n - k))
        result[: len(term)] += c * term
    return result


class CfeOperator(SosOperator):
    """Streaming Al-Alaoui + CFE ``D^order`` (paper eq. 17-18), any CFE order (default 3).

    Orders with ``|order| >= 1`` are ``D^n D^frac`` (see ``split_order``/``integer_zpk``); the
    whole operator runs as one cascade of second-order sections.
    """

    __slots__ = ("cfe_order",)

    def __init__(self, order: float, dt_s: float, *, cfe_order: int = 3) -> None:
        order, dt_s = check_order(order), check_period(dt_s)
        self.cfe_order = _check_cfe_order(cfe_order)
        n, frac = split_order(order)
        zeros, poles, gain = integer_zpk(n, dt_s)
        if frac:
            from scipy import signal  # at construction only (~0.9 s to load)

            b, a = cfe_coefficients(frac, self.cfe_order, dt_s)
            frac_zeros, frac_poles, frac_gain = signal.tf2zpk(b, a)
            if max(np.abs(frac_zeros).max(), np.abs(frac_poles).max()) >= 1.0:
                raise ValueError(
                    f"CFE order {self.cfe_order} for alpha {frac!r} is not stable in float64 "
                    "(alpha too close to +-1); use a lower cfe_order"
                )
            zeros, poles = np.concatenate((zeros, frac_zeros)), np.concatenate((poles, frac_poles))
            gain *= frac_gain
        super().__init__(order, dt_s, zeros, poles, gain)
