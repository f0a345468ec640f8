"""The desk is the reference for exact reproduction (README, "Reproducing a run"): the same
``spherepilot-sim experiment`` command and seed give the same report, bit for bit, with the
emulated sensors and the onboard estimator in the loop; another seed gives another run."""

from __future__ import annotations

import json
import subprocess
import sys
from typing import Any


def noisy_run(seed: int) -> dict[str, Any]:
    done = subprocess.run(
        [sys.executable, "-m", "sim_bridge.cli", "experiment", "--exp", "1", "--controller",
         "hsmc", "--sensors", "noisy", "--seed", str(seed), "--json"],
        capture_output=True, text=True, timeout=240, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    report: dict[str, Any] = json.loads(done.stdout)
    report.pop("wall_s")
    return report


def test_given_a_seed_then_two_desk_runs_give_the_same_report_and_another_seed_does_not() -> None:
    first, again, other = noisy_run(3), noisy_run(3), noisy_run(4)
    assert json.dumps(first, sort_keys=True) == json.dumps(again, sort_keys=True)
    assert first["stage1"] != other["stage1"]
