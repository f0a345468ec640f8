"""The whole grid as a user runs it: three experiments, four controllers, JSON and figures."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest


@pytest.mark.slow
def test_compare_all_experiments_and_controllers(tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "sim_bridge.cli", "compare", "--exp", "1", "2", "3", "--json",
         "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stderr
    rows = json.loads(done.stdout)["rows"]
    assert {(r["experiment"], r["controller"]) for r in rows} == {
        (e, c) for e in (1, 2, 3) for c in ("fai-hsmc", "ahsmc", "hsmc", "pid")}
    assert all((r["paper"] is None) == (r["controller"] == "pid") for r in rows)
    for exp in (1, 2, 3):
        assert (tmp_path / f"compare-exp{exp}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
