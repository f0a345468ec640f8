"""Seeded sensor-noise processes (numpy ``Generator`` underneath, plain floats out).

Normals are drawn from the generator in blocks and handed out one by one, so a noise stream
costs a list pop per sample instead of a numpy call, and the same seed always gives the same
sequence whatever the calling pattern.
"""

from __future__ import annotations

import math

import numpy as np

BLOCK = 4096


class NormalSource:
    """Standard normal deviates from a seeded ``numpy.random.Generator``."""

    __slots__ = ("_rng", "_pool")

    def __init__(self, rng: np.random.Generator) -> None:
        self._rng = rng
        self._pool: list[float] = []

    def __call__(self) -> float:
        """One N(0, 1) deviate."""
        pool = self._pool
        if not pool:
            pool.extend(self._rng.standard_normal(BLOCK).tolist())
        return pool.pop()

    def uniform(self) -> float:
        """One U[0, 1) deviate (drawn from the generator directly: rarely needed)."""
        return float(self._rng.random())


def white_sigma(density_per_sqrt_hz: float, sample_rate_hz: float) -> float:
    """Per-sample standard deviation of white noise of the given (one-sided) noise density
    sampled at ``sample_rate_hz``: ``density * sqrt(rate)`` (angle/velocity random walk
    convention, so integrating the samples gives the data-sheet random walk)."""
    return density_per_sqrt_hz * math.sqrt(sample_rate_hz)


class GaussMarkov:
    """First-order Gauss-Markov process with stationary standard deviation ``sigma`` and
    correlation time ``tau_s``: ``b_k+1 = a b_k + sigma sqrt(1 - a^2) w``, ``a = exp(-dt/tau)``.

    Starts from a draw of its stationary distribution. ``tau_s = 0`` gives white noise,
    ``sigma = 0`` a constant zero.
    """

    __slots__ = ("sigma", "tau_s", "value", "_normal", "_dt_s", "_a", "_b")

    def __init__(self, sigma: float, tau_s: float, normal: NormalSource) -> None:
        if sigma < 0.0 or tau_s < 0.0:
            raise ValueError("sigma and tau_s must be >= 0")
        self.sigma = sigma
        self.tau_s = tau_s
        self._normal = normal
        self._dt_s = -1.0
        self._a = 0.0
        self._b = sigma
        self.value = sigma * normal() if sigma > 0.0 else 0.0

    def step(self, dt_s: float) -> float:
        """Advance by ``dt_s`` and return the new value."""
        if self.sigma == 0.0:
            return 0.0
        if dt_s != self._dt_s:
            self._dt_s = dt_s
            self._a = math.exp(-dt_s / self.tau_s) if self.tau_s > 0.0 else 0.0
            self._b = self.sigma * math.sqrt(1.0 - self._a * self._a)
        self.value = self._a * self.value + self._b * self._normal()
        return self.value
