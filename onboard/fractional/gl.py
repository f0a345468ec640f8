"""Grunwald-Letnikov ``D^alpha`` with short memory (paper eq. 14; docs/paper.md section 4).

``D^a x(t_k) ~ T^-a sum_(j=0..L) w_j x(t_(k-j))`` with ``w_j = (-1)^j binom(a, j)``, ``L`` samples
of memory (one multiply-add each). The fraction is kept in (0, 1): a negative fractional order is
the rectangular integral followed by GL of ``frac + 1`` (``(1 - z^-1)^a = (1 - z^-1)^(a+1) /
(1 - z^-1)``, identical without truncation), because the weights of a fractional integral decay
too slowly to truncate. Measured 1 dB / 5 deg band, memory 2 s, T = 2 ms: 0.64-290 rad/s for
alpha = 0.3, 0.64-134 for 0.65, 0.25-97 for 0.9; 0.59-290 / 0.74-134 / 0.32-97 for the negative
orders. The upper edge is the phase lag ``alpha w T/2`` of the backward difference.
"""

from __future__ import annotations

import math

import numpy as np

from onboard.fractional.base import SosOperator, check_order, check_period, integer_zpk, split_order


class GrunwaldLetnikovOperator:
    """Streaming short-memory GL ``D^order``; ``memory_s`` (default 2 s) of input is remembered.

    Orders are split as ``n + frac`` with ``frac`` in [0, 1); the integer part runs first
    (backward differences or rectangular integrators). Caputo-style ``reset`` as in
    :class:`~onboard.fractional.base.FractionalOperator`.
    """

    __slots__ = (
        "order",
        "dt_s",
        "memory_s",
        "_integer",
        "_w0",
        "_tail",
        "_buffer",
        "_length",
        "_pos",
        "_history",
        "_gain_now",
        "_offset",
    )

    def __init__(self, order: float, dt_s: float, *, memory_s: float = 2.0) -> None:
        self.order, self.dt_s = check_order(order), check_period(dt_s)
        memory_s = float(memory_s)
        if not (math.isfinite(memory_s) and memory_s > 0.0):
            raise ValueError(f"GL memory must be a finite number > 0 s, got {memory_s!r}")
        int_order, frac = split_order(self.order, positive_fraction=True)
        self._integer = (
            SosOperator(int_order, self.dt_s, *integer_zpk(int_order, self.dt_s))
            if int_order
            else None
        )
        self._length = max(1, round(memory_s / self.dt_s)) if frac else 0
        self.memory_s = self._length * self.dt_s
        weights = _gl_weights(frac, self._length) * self.dt_s**-frac
        self._w0 = float(weights[0])
        self._tail = np.ascontiguousarray(weights[:0:-1])  # w_L .. w_1, oldest sample first
        self._gain_now = self._w0 * (self._integer.gain_now if self._integer is not None else 1.0)
        self._buffer = np.zeros(2 * self._length)  # each sample twice: a contiguous window
        self._pos = 0
        self._history = 0.0
        self._offset = 0.0

    def reset(self, initial_value: float = 0.0) -> None:
        """Forget history; Caputo-style offset ``initial_value`` for ``order > 0`` only."""
        if self._integer is not None:
            self._integer.reset()
        self._buffer[:] = 0.0
        self._pos = 0
        self._history = 0.0
        self._offset = float(initial_value) if self.order > 0 else 0.0

    @property
    def gain_now(self) -> float:
        """Coefficient of the current input sample in the output."""
        return self._gain_now

    def preview(self, value: float) -> float:
        """The output if ``value`` were this period's sample; no state change."""
        x = value - self._offset
        if self._integer is not None:
            x = self._integer.preview(x)
        return self._w0 * x + self._history

    def step(self, value: float) -> float:
        """Commit ``value``; returns exactly ``preview(value)``."""
        x = value - self._offset
        if self._integer is not None:
            x = self._integer.step(x)
        y = self._w0 * x + self._history
        length = self._length
        if length:
            pos = self._pos
            self._buffer[pos] = x
            self._buffer[pos + length] = x
            pos = pos + 1 if pos + 1 < length else 0
            self._pos = pos
            self._history = float(self._tail.dot(self._buffer[pos : pos + length]))
        return y

    def frequency_response(self, w_rad_s: np.ndarray) -> np.ndarray:
        """Complex response ``H(exp(j w T))`` at angular frequencies ``w_rad_s`` (rad/s)."""
        w_rad_s = np.asarray(w_rad_s, dtype=float)
        weights = np.concatenate(([self._w0], self._tail[::-1]))
        response = np.polynomial.polynomial.polyval(np.exp(-1j * w_rad_s * self.dt_s), weights)
        if self._integer is not None:
            response = response * self._integer.frequency_response(w_rad_s)
        return response

    def __repr__(self) -> str:
        return f"GrunwaldLetnikovOperator(order={self.order!r}, dt_s={self.dt_s!r})"


def _gl_weights(alpha: float, length: int) -> np.ndarray:
    """GL weights ``w_0..w_length`` of ``(1 - z^-1)^alpha``: ``w_j = w_(j-1) (1 - (alpha+1)/j)``."""
    return np.concatenate(([1.0], np.cumprod(1.0 - (alpha + 1.0) / np.arange(1, length + 1))))
