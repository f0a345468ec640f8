"""The streaming operator interface and the second-order-section engine behind CFE and Oustaloup.

numpy/scipy are used at construction only; ``preview``/``step`` are plain float code over
precomputed coefficient tuples (docs/paper.md section 9: numpy per call is several times slower).
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numpy as np

INTEGER_ORDER_TOL = 1e-9
"""Orders closer than this to an integer are treated as that integer (no fractional part)."""


@runtime_checkable
class FractionalOperator(Protocol):
    """A causal linear approximation of ``D^order`` fed one sample per period (paper eq. 14-18).

    Contract: ``preview(v) == gain_now * v + preview(0)`` to float precision, and ``step(v)``
    returns exactly ``preview(v)`` and then advances, so a controller can solve its law for the
    current torque (docs/paper.md section 9).
    """

    order: float
    """Operator order; negative = integral."""

    def reset(self, initial_value: float = 0.0) -> None:
        """Forget history. Caputo-style start: for ``order > 0`` act on ``x - initial_value``
        (a constant input then gives zero output); integrals start from zero history and do not
        subtract it. Never pass a ramp (docs/paper.md section 4)."""

    @property
    def gain_now(self) -> float:
        """Coefficient of the current input sample in the output."""
        ...

    def preview(self, value: float) -> float:
        """The output if ``value`` were this period's sample; no state change."""
        ...

    def step(self, value: float) -> float:
        """Commit ``value`` as this period's sample; returns the output (``== preview(value)``)."""
        ...


def check_order(order: float) -> float:
    """``order`` as a float; ValueError if it is not finite."""
    order = float(order)
    if not math.isfinite(order):
        raise ValueError(f"operator order must be a finite number, got {order!r}")
    return order


def check_period(dt_s: float) -> float:
    """``dt_s`` as a float; ValueError unless it is a finite positive sampling period."""
    dt_s = float(dt_s)
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"sampling period must be a finite number > 0 s, got {dt_s!r}")
    return dt_s


def split_order(order: float, *, positive_fraction: bool = False) -> tuple[int, float]:
    """``order = n + frac`` with integer ``n`` and ``frac`` in (-1, 1), ``frac == 0.0`` for
    (near-)integer orders. ``frac`` has the sign of ``order`` (1.65 = 1 + 0.65, -1.35 = -1 - 0.35),
    or lies in [0, 1) with ``positive_fraction`` (-0.65 = -1 + 0.35). Paper-notes section 4:
    only the fractional part is discretised by a fractional method."""
    nearest = round(order)
    if abs(order - nearest) < INTEGER_ORDER_TOL:
        return int(nearest), 0.0
    n = math.floor(order) if positive_fraction else math.trunc(order)
    return n, order - n


def integer_zpk(n: int, dt_s: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Digital zpk of ``D^n``: ``((1 - z^-1)/T)^n`` (backward differences) for ``n > 0``,
    ``(T/(1 - z^-1))^-n`` (backward rectangular integrator, the exact inverse) for ``n < 0``."""
    at_one, at_zero = np.ones(abs(n)), np.zeros(abs(n))
    if n >= 0:
        return at_one, at_zero, dt_s**-n
    return at_zero, at_one, dt_s**-n


class SosOperator:
    """A linear operator run as a cascade of direct-form-II-transposed second-order sections.

    Built from a digital zpk; Caputo-style ``reset`` as in :class:`FractionalOperator`.
    """

    __slots__ = ("order", "dt_s", "_sections", "_b0", "_z1", "_z2", "_gain_now", "_offset")

    def __init__(
        self, order: float, dt_s: float, zeros: np.ndarray, poles: np.ndarray, gain: float
    ) -> None:
        self.order = order
        self.dt_s = dt_s
        from scipy import signal  # here, not at import: scipy.signal takes ~0.9 s to load

        sos = signal.zpk2sos(zeros, poles, gain)
        self._sections = tuple(
            (float(b0), float(b1), float(b2), float(a1), float(a2)) for b0, b1, b2, _, a1, a2 in sos
        )
        self._b0 = tuple(section[0] for section in self._sections)
        self._gain_now = math.prod(self._b0)
        self._z1 = [0.0] * len(self._sections)
        self._z2 = [0.0] * len(self._sections)
        self._offset = 0.0

    def reset(self, initial_value: float = 0.0) -> None:
        """Forget history; Caputo-style offset ``initial_value`` for ``order > 0`` only."""
        count = len(self._sections)
        self._z1 = [0.0] * count
        self._z2 = [0.0] * count
        self._offset = float(initial_value) if self.order > 0 else 0.0

    @property
    def gain_now(self) -> float:
        """Coefficient of the current input sample in the output (product of the ``b0``)."""
        return self._gain_now

    def preview(self, value: float) -> float:
        """The output if ``value`` were this period's sample; no state change."""
        x = value - self._offset
        z1 = self._z1
        i = 0  # a hand-kept index is faster here than zip or enumerate
        for b0 in self._b0:
            x = b0 * x + z1[i]
            i += 1  # noqa: SIM113
        return x

    def step(self, value: float) -> float:
        """Commit ``value``; returns exactly ``preview(value)``."""
        x = value - self._offset
        z1 = self._z1
        z2 = self._z2
        i = 0
        for b0, b1, b2, a1, a2 in self._sections:
            y = b0 * x + z1[i]
            z1[i] = b1 * x - a1 * y + z2[i]
            z2[i] = b2 * x - a2 * y
            x = y
            i += 1  # noqa: SIM113
        return x

    def frequency_response(self, w_rad_s: np.ndarray) -> np.ndarray:
        """Complex response ``H(exp(j w T))`` at angular frequencies ``w_rad_s`` (rad/s)."""
        from scipy import signal

        sos = np.array([[b0, b1, b2, 1.0, a1, a2] for b0, b1, b2, a1, a2 in self._sections])
        _, response = signal.sosfreqz(sos, worN=np.asarray(w_rad_s, dtype=float) * self.dt_s)
        return response

    def __repr__(self) -> str:
        return f"{type(self).__name__}(order={self.order!r}, dt_s={self.dt_s!r})"
