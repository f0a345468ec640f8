"""The paper's course features (docs/paper.md section 7, Fig. 4): where D1 (a ramp), D2 (a
sponge) and D3 (a wedge) start, in metres of travel from the start; the simulated plant builds
its terrain on these and the indicators time the recovery after each."""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

PAPER_FEATURES: Mapping[str, float] = MappingProxyType({"D1": 45.0, "D2": 47.0, "D3": 52.0})
"""Start of each feature (m from the start)."""
D2_END_X_M = 49.0
"""The sponge D2 lies on 47-49 m."""
COURSE_FEATURES: Mapping[str, Mapping[str, float]] = MappingProxyType(
    {"paper": PAPER_FEATURES, "flat": MappingProxyType({})})
"""The features of each named course (``--course``): the paper's, or none on the flat floor."""
