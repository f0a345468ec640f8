"""The whole stack on the wall clock: ``serve --realtime`` + ``onboard run`` (as deployed,
``[loop] realtime = true``) + ``spherepilot-gcs run --exp 1``, as processes, with the truth
log. The run must complete with no failsafe, no prearm refusal, few late frames and an
estimate close to the truth. ``make realtime-check`` flies all twelve paper runs."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[2]
LATE_PER_1000_MAX = 10.0


def _realtime_check() -> ModuleType:
    spec = importlib.util.spec_from_file_location("realtime_check",
                                                  ROOT / "bench" / "realtime_check.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.alone
def test_given_the_stack_on_the_wall_clock_then_experiment_1_flies_without_a_disarm(
        tmp_path: Path) -> None:
    row = _realtime_check().fly(tmp_path / "run", 1, "fai-hsmc", seed=3)
    print(json.dumps(row))
    assert row["completed"], row["reason"]
    assert row["failsafe_disarms"] == 0 and not row["prearm_refused"], row["warnings"]
    assert row["encoder_frames"] > 5000  # 500 Hz over the run: the frames were read
    assert 1000.0 * row["late_frames"] / row["encoder_frames"] < LATE_PER_1000_MAX
    error = row["error"]
    assert error["xd_m_s"]["rms"] < 0.5 and error["phi_rad"]["rms"] < 0.2, error
