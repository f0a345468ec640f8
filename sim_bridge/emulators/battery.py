"""The robot's battery, shared by both drives: open-circuit voltage from the state of charge,
an internal resistance, and the DC-bus load the drives report.

6S Li-ion by default: 25.2 V full (4.2 V per cell), ~22 V nominal, 5 Ah. The terminal voltage
solves ``V = OCV - R I`` with ``I = P / V`` for the total electrical power ``P`` the drives
draw (negative when regenerating): ``V = (OCV + sqrt(OCV^2 - 4 R P)) / 2``.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

# (state of charge, open-circuit volts per cell) of a typical NMC Li-ion cell
_OCV_TABLE: tuple[tuple[float, float], ...] = (
    (0.0, 3.00), (0.05, 3.30), (0.10, 3.45), (0.20, 3.58), (0.40, 3.70),
    (0.60, 3.83), (0.80, 3.98), (0.90, 4.08), (1.0, 4.20),
)


@dataclass(frozen=True, slots=True)
class BatteryConfig:
    """Pack parameters (SI)."""

    cells_series: int = 6
    capacity_ah: float = 5.0
    internal_resistance_ohm: float = 0.06
    initial_soc: float = 1.0


def cell_ocv_v(soc: float) -> float:
    """Open-circuit voltage of one cell at state of charge ``soc`` (0..1, clamped)."""
    soc = min(max(soc, 0.0), 1.0)
    socs = [p[0] for p in _OCV_TABLE]
    i = min(max(bisect.bisect_left(socs, soc), 1), len(socs) - 1)
    (s0, v0), (s1, v1) = _OCV_TABLE[i - 1], _OCV_TABLE[i]
    return v0 + (v1 - v0) * (soc - s0) / (s1 - s0)


class Battery:
    """Pack state: ``set_power(load, watts)`` per drive, ``update(now_s)`` integrates charge."""

    __slots__ = ("config", "soc", "voltage_v", "_loads_w", "_time_s", "_ocv_v")

    def __init__(self, config: BatteryConfig | None = None, time_s: float = 0.0) -> None:
        self.config = config or BatteryConfig()
        self.soc = self.config.initial_soc
        self._loads_w: dict[int, float] = {}
        self._time_s = time_s
        self._ocv_v = self.open_circuit_v
        self.voltage_v = self._ocv_v

    @property
    def open_circuit_v(self) -> float:
        """Pack open-circuit voltage at the present state of charge."""
        return self.config.cells_series * cell_ocv_v(self.soc)

    @property
    def current_a(self) -> float:
        """Total current out of the pack (negative when charging by regeneration)."""
        return sum(self._loads_w.values()) / self.voltage_v

    def current_of(self, load: int) -> float:
        """DC-bus current drawn by one load (a drive's node id)."""
        return self._loads_w.get(load, 0.0) / self.voltage_v

    def set_power(self, load: int, power_w: float) -> None:
        """Electrical power drawn by ``load`` from now on; updates the terminal voltage."""
        self._loads_w[load] = power_w
        self.voltage_v = self._terminal_v()

    def update(self, now_s: float) -> None:
        """Discharge by the present current since the last update."""
        dt_s = now_s - self._time_s
        self._time_s = now_s
        if dt_s > 0.0:
            used = self.current_a * dt_s / (3600.0 * self.config.capacity_ah)
            self.soc = max(0.0, self.soc - used)
            self._ocv_v = self.open_circuit_v
            self.voltage_v = self._terminal_v()

    def _terminal_v(self) -> float:
        ocv = self._ocv_v
        r = self.config.internal_resistance_ohm
        disc = ocv * ocv - 4.0 * r * sum(self._loads_w.values())
        return 0.5 * (ocv + math.sqrt(disc)) if disc > 0.0 else 0.5 * ocv
