"""Test courses: piecewise-linear terrain profiles in the vertical x-z plane (docs/paper.md s. 7).

A course is a set of surfaces (open polylines with the material side below/right of the walking
direction, i.e. points ordered by increasing x along the top) plus named features so that the
indicator code can find "the moment the robot reaches D1/D2/D3". The first and last segment of
the floor extend far enough (+-1e6 m) to be treated as unbounded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from paper.course import D2_END_X_M, PAPER_FEATURES

Material = Literal["hard", "foam"]

FAR_M = 1.0e6
"""Half-length of the floor polyline: effectively unbounded."""


@dataclass(frozen=True, slots=True)
class Feature:
    """A named disturbance of the course occupying ``start_x_m <= x <= end_x_m``."""

    name: str
    start_x_m: float
    end_x_m: float


@dataclass(frozen=True, slots=True)
class Surface:
    """Polyline ``points`` ((x_m, z_m), ...) of one contact material; free space on its left."""

    material: Material
    points: tuple[tuple[float, float], ...]


class Course:
    """Terrain for the plant: surfaces for contact, features for the indicators."""

    __slots__ = ("name", "surfaces", "features")

    def __init__(self, name: str, surfaces: tuple[Surface, ...], features: tuple[Feature, ...]):
        if not surfaces:
            raise ValueError("a course needs at least one surface")
        self.name = name
        self.surfaces = surfaces
        self.features = features

    def __repr__(self) -> str:
        return f"Course({self.name!r}, features={[f.name for f in self.features]})"

    @classmethod
    def named(cls, name: str, height_scale: float = 1.0) -> Course:
        """The course called ``name``: "paper" (D1-D3, docs/paper.md section 7) or "flat"."""
        if name == "paper":
            return cls.paper(height_scale=height_scale)
        if name == "flat":
            return cls.flat()
        raise ValueError(f"unknown course {name!r}: choose 'paper' or 'flat'")

    @classmethod
    def flat(cls) -> Course:
        """Level hard floor at ``z = 0``."""
        floor = Surface("hard", ((-FAR_M, 0.0), (FAR_M, 0.0)))
        return cls("flat", (floor,), ())

    @classmethod
    def paper(
        cls,
        height_scale: float = 1.0,
        *,
        ramp_height_m: float = 0.030,
        ramp_angle_deg: float = 15.0,
        d1_top_length_m: float = 0.20,
        sponge_thickness_m: float = 0.030,
    ) -> Course:
        """The paper's field (Fig. 4): D1 ramp at 45 m, D2 sponge 47-49 m, D3 wedge at 52 m.

        D1: 15 deg up to ``ramp_height_m``, a flat top of ``d1_top_length_m`` (assumed), 15 deg
        down. D2: a foam block ``sponge_thickness_m`` thick with vertical entry/exit edges lying on
        the hard floor (the floor stays underneath, so deep sinkage bottoms out). D3: 15 deg wedge
        up to ``ramp_height_m``, then a vertical drop. All heights are multiplied by
        ``height_scale`` (robustness studies).
        """
        if height_scale <= 0.0:
            raise ValueError(f"height_scale must be > 0, got {height_scale}")
        h = ramp_height_m * height_scale
        run = h / math.tan(math.radians(ramp_angle_deg))
        hs = sponge_thickness_m * height_scale
        d1 = PAPER_FEATURES["D1"]
        d1_end = d1 + 2.0 * run + d1_top_length_m
        d3 = PAPER_FEATURES["D3"]
        floor = Surface(
            "hard",
            (
                (-FAR_M, 0.0),
                (d1, 0.0),
                (d1 + run, h),
                (d1 + run + d1_top_length_m, h),
                (d1_end, 0.0),
                (d3, 0.0),
                (d3 + run, h),
                (d3 + run, 0.0),
                (FAR_M, 0.0),
            ),
        )
        d2, d2_end = PAPER_FEATURES["D2"], D2_END_X_M
        sponge = Surface("foam", ((d2, 0.0), (d2, hs), (d2_end, hs), (d2_end, 0.0)))
        features = (
            Feature("D1", d1, d1_end),
            Feature("D2", d2, d2_end),
            Feature("D3", d3, d3 + run),
        )
        name = "paper" if height_scale == 1.0 else f"paper(x{height_scale:g})"
        return cls(name, (floor, sponge), features)

    def feature(self, name: str) -> Feature:
        """The feature called ``name`` (KeyError if the course has none)."""
        for f in self.features:
            if f.name == name:
                return f
        raise KeyError(f"course {self.name!r} has no feature {name!r}")

    def height_m(self, x_m: float) -> float:
        """Highest surface point above ``x_m`` (top of the terrain, for plots and clearance)."""
        best = -math.inf
        for surface in self.surfaces:
            pts = surface.points
            for (xa, za), (xb, zb) in zip(pts, pts[1:], strict=False):
                lo, hi = min(xa, xb), max(xa, xb)
                if lo <= x_m <= hi:
                    z = max(za, zb) if hi == lo else za + (zb - za) * (x_m - xa) / (xb - xa)
                    best = max(best, z)
        return best
