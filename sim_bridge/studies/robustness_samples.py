"""Random robots for the robustness study: plant and course perturbations, sensor-noise seeds.

Sample ``i`` of base seed ``s`` is the ``i``-th draw of ``numpy.random.default_rng(s)`` (a
fixed number of draws per sample), so it does not depend on how many samples are taken. Every
controller and speed sees the same samples (common random numbers: differences between
controllers are not sampling noise).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from sim_bridge.plant import PlantParams


@dataclass(frozen=True, slots=True)
class Spread:
    """How far parameters move: masses and inertias uniform within ``+-mass_frac`` and
    ``+-inertia_frac``, rolling resistance (hard floor and foam, independently) log-uniform
    in ``[rolling_min, rolling_max]`` times nominal, course feature heights uniform within
    ``+-height_frac``."""

    mass_frac: float = 0.10
    inertia_frac: float = 0.10
    rolling_min: float = 0.5
    rolling_max: float = 2.0
    height_frac: float = 0.50

    def __post_init__(self) -> None:
        if not (0.0 <= self.mass_frac < 1.0 and 0.0 <= self.inertia_frac < 1.0
                and 0.0 < self.rolling_min <= self.rolling_max and 0.0 <= self.height_frac < 1.0):
            raise ValueError(f"invalid spread {self}")


@dataclass(frozen=True, slots=True)
class Sample:
    """One random robot: scale factors on the nominal plant, a course height scale and the
    seed of the emulated sensors' noise."""

    index: int
    mass_scale: tuple[float, float, float]
    inertia_scale: tuple[float, float, float]
    rolling_scale_hard: float
    rolling_scale_foam: float
    height_scale: float
    sensor_seed: int

    def plant(self, nominal: PlantParams | None = None) -> PlantParams:
        """``nominal`` (BYQ-GS by default) with this sample's masses, inertias and rolling
        resistances."""
        p = nominal or PlantParams()
        m1, m2, m3 = self.mass_scale
        i1, i2, i3 = self.inertia_scale
        hard = replace(p.hard_floor, rolling_resistance_m=p.hard_floor.rolling_resistance_m
                       * self.rolling_scale_hard)
        foam = replace(p.foam, rolling_resistance_m=p.foam.rolling_resistance_m
                       * self.rolling_scale_foam)
        return replace(p, m1_kg=p.m1_kg * m1, m2_kg=p.m2_kg * m2, m3_kg=p.m3_kg * m3,
                       i1_kg_m2=p.i1_kg_m2 * i1, i2_kg_m2=p.i2_kg_m2 * i2,
                       i3_kg_m2=p.i3_kg_m2 * i3, hard_floor=hard, foam=foam)

    def as_dict(self) -> dict[str, object]:
        """JSON-ready form."""
        return {"index": self.index, "mass_scale": list(self.mass_scale),
                "inertia_scale": list(self.inertia_scale),
                "rolling_scale_hard": self.rolling_scale_hard,
                "rolling_scale_foam": self.rolling_scale_foam,
                "height_scale": self.height_scale, "sensor_seed": self.sensor_seed}


def _draw(rng: np.random.Generator, index: int, spread: Spread) -> Sample:
    masses = rng.uniform(1.0 - spread.mass_frac, 1.0 + spread.mass_frac, 3)
    inertias = rng.uniform(1.0 - spread.inertia_frac, 1.0 + spread.inertia_frac, 3)
    log_lo, log_hi = math.log(spread.rolling_min), math.log(spread.rolling_max)
    rolling = np.exp(rng.uniform(log_lo, log_hi, 2))
    height = rng.uniform(1.0 - spread.height_frac, 1.0 + spread.height_frac)
    sensor_seed = int(rng.integers(0, 2**31 - 1))
    return Sample(index, (float(masses[0]), float(masses[1]), float(masses[2])),
                  (float(inertias[0]), float(inertias[1]), float(inertias[2])),
                  float(rolling[0]), float(rolling[1]), float(height), sensor_seed)


def draw_samples(seed: int, count: int, spread: Spread | None = None) -> list[Sample]:
    """The first ``count`` samples of base seed ``seed``."""
    if count < 1:
        raise ValueError(f"--seeds must be at least 1, got {count}")
    rng = np.random.default_rng(seed)
    spread = spread or Spread()
    return [_draw(rng, i, spread) for i in range(count)]
