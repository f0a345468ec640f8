"""The step cost the loop pays: predict + one update (reported; bound generous for CI)."""

from __future__ import annotations

from typing import Any

import numpy as np


def test_estimator_step_us(nominal: Any) -> None:
    step_us = np.median(nominal.step_s[100:]) * 1e6
    print(f"estimator_step_us (predict + encoder update, median) = {step_us:.1f}")
    assert step_us < 1000.0
