"""Chi-square innovation gates and per-sensor innovation statistics.

A measurement with innovation ``y = z - h(x)`` and innovation covariance ``S = H P H' + R`` is
accepted when its normalised innovation squared ``NIS = y' S^-1 y`` is at most
``chi2.ppf(p, dof)`` (e.g. p = 0.999: 10.83 for dof 1, 13.82 for dof 2).
"""

from __future__ import annotations

import math

from scipy.stats import chi2

from .estimate import SensorStats


def chi2_gate(probability: float, dof: int) -> float:
    """The NIS threshold ``chi2.ppf(probability, dof)``."""
    return float(chi2.ppf(probability, dof))


class InnovationMonitor:
    """Counts and NIS statistics of one measurement stream (mutable; snapshot with ``stats``).

    Holds the gate thresholds for dof 1 and 2 so the hot path does a list lookup."""

    __slots__ = ("gates", "accepted", "rejected", "invalid", "ignored", "_nis_sum",
                 "_recent", "_recent_dof", "_alpha", "_cap_factor")  # fmt: skip

    def __init__(self, probability: float, recent_samples: float, cap_factor: float) -> None:
        self.gates = (math.inf, chi2_gate(probability, 1), chi2_gate(probability, 2))
        self.accepted = 0
        self.rejected = 0
        self.invalid = 0
        self.ignored = 0
        self._nis_sum = 0.0
        self._recent = 0.0
        self._recent_dof = 0.0
        self._alpha = 1.0 / recent_samples
        self._cap_factor = cap_factor

    def record(self, nis: float, dof: int, accepted: bool) -> None:
        """Account one gated sample: ``recent <- recent + a (min(nis, cap) - recent)``."""
        if accepted:
            self.accepted += 1
            self._nis_sum += nis
        else:
            self.rejected += 1
        cap = self._cap_factor * self.gates[dof]
        a = self._alpha
        self._recent += a * ((nis if nis < cap else cap) - self._recent)
        self._recent_dof += a * (dof - self._recent_dof)

    def recent_per_dof(self) -> float:
        """Recent NIS divided by the recent dof (about 1 for a consistent filter; 0 if none)."""
        return self._recent / self._recent_dof if self._recent_dof > 0.0 else 0.0

    def stats(self) -> SensorStats:
        """Immutable snapshot."""
        mean = self._nis_sum / self.accepted if self.accepted else math.nan
        return SensorStats(
            self.accepted, self.rejected, self.invalid, self.ignored, mean,
            self._recent, self._recent_dof,
        )  # fmt: skip
