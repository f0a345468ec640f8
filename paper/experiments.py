"""The paper's experiments (docs/paper.md section 8) and its four controllers.

Experiment ``n``: the reference ``x_ref = speed_mps * t`` for ``duration_s``; stage 1 (the
approach) is ``[0, stage1_end_s)``, stage 2 crosses the course features (``paper.course``).
"""

from __future__ import annotations

from dataclasses import dataclass

CONTROLLERS: tuple[str, ...] = ("fai-hsmc", "ahsmc", "hsmc", "pid")
"""The paper's F-AIHSMC and its baselines AHSMC and HSMC, plus our PID, in ``CTL_TYPE`` order
(docs/interfaces.md): the project's one list, which onboard's registry builds and the ground
station numbers ``CTL_TYPE`` by; never reorder."""


@dataclass(frozen=True, slots=True)
class Experiment:
    """One of the paper's experiments: ``x_ref = speed_mps * t``, stage 1 is [0, stage1_end_s)."""

    number: int
    speed_mps: float
    stage1_end_s: float
    duration_s: float = 20.0

    def __post_init__(self) -> None:
        if not 0.0 < self.stage1_end_s < self.duration_s:
            raise ValueError(f"experiment needs 0 < stage1_end_s < duration_s, got {self}")


EXPERIMENTS: dict[int, Experiment] = {
    1: Experiment(1, 3.0, 10.0),
    2: Experiment(2, 3.5, 12.0),
    3: Experiment(3, 4.0, 11.25),
}
