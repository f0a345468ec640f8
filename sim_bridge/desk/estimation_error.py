"""Estimate against the simulator's truth, per control period: what a noisy desk run reports.

For every period the estimator's ``x, xd, phi, phid`` minus the plant's, and how long each
sensor has delivered without an accepted sample (the lockout the estimator must never fall
into). Summaries: RMS, 99th percentile and maximum of each absolute error (SI units).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from onboard.estimation import Estimate
from sim_bridge.plant import PlantState

ERRORS = ("x_m", "xd_m_s", "phi_rad", "phid_rad_s")
SENSORS = ("imu", "encoder", "rtk")


class EstimationErrorLog:
    """Collects ``estimate - truth`` and the sensors' unaccepted ages, one row a period."""

    def __init__(self) -> None:
        self._rows: list[tuple[float, ...]] = []

    def record(self, estimate: Estimate, truth: PlantState) -> None:
        h, t = estimate.health, estimate.t_s
        ages = [t - last if last is not None else 0.0
                for last in (h.last_imu_s, h.last_encoder_s, h.last_rtk_s)]  # fmt: skip
        self._rows.append((
            estimate.x_m - truth.x_m, estimate.xd_m_s - truth.xd_m_s,
            estimate.phi_rad - truth.phi_rad, estimate.phid_rad_s - truth.phid_rad_s, *ages,
        ))  # fmt: skip

    def arrays(self) -> dict[str, np.ndarray]:
        """``x_m``, ``xd_m_s``, ``phi_rad``, ``phid_rad_s`` errors and ``<sensor>_age_s``."""
        table = np.array(self._rows, dtype=float).reshape(-1, len(ERRORS) + len(SENSORS))
        names = ERRORS + tuple(f"{s}_age_s" for s in SENSORS)
        return {name: table[:, i] for i, name in enumerate(names)}

    def summary(self) -> dict[str, Any]:
        """``{error: {rms, p99, max}}`` of the absolute errors, and ``max_age_s`` per sensor
        (the longest time since its last accepted sample)."""
        columns = self.arrays()
        out: dict[str, Any] = {}
        for name in ERRORS:
            err = np.abs(columns[name])
            if err.size == 0 or not np.isfinite(err).all():
                out[name] = {"rms": math.nan, "p99": math.nan, "max": math.nan}
                continue
            out[name] = {"rms": float(np.sqrt(np.mean(err * err))),
                         "p99": float(np.percentile(err, 99.0)), "max": float(err.max())}
        ages = {s: columns[f"{s}_age_s"] for s in SENSORS}
        out["max_age_s"] = {s: float(a.max()) if a.size else math.nan for s, a in ages.items()}
        return out
