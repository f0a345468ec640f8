"""MAVSDK flies the simulated robot: examples/mavsdk_speed_mission.py, a MAVSDK-Python script
in the style of MAVSDK's own examples, run unchanged against ``serve`` + ``onboard run``:
discovery, telemetry, parameters, a speed mission uploaded with mission_raw, arm, AUTO,
set_current_speed, the mission's end, disarm, the mission downloaded. The simulator's truth
says whether the robot really moved. The `mavsdk` wheel (a test dependency) carries MAVSDK's
C++ library and runs it inside the script's process: no mavsdk_server to start or stop."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from ground.runlog.splog import read_splog

pytest.importorskip("mavsdk", reason="no MAVSDK wheel for this platform (pip install mavsdk)")

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "mavsdk_speed_mission.py"
SPEED_M_S, LEG_S = 1.0, 6.0


def test_given_the_mavsdk_example_then_it_flies_the_whole_story(client_stack: Any,
                                                                tools: Any) -> None:
    script = subprocess.run(
        [sys.executable, str(EXAMPLE), f"udpin://127.0.0.1:{client_stack.port}",
         "--param", "FAI_K1=0.7", "--speed", str(SPEED_M_S), "--seconds", str(LEG_S)],
        capture_output=True, text=True, timeout=240, env=tools.env(),
    )
    out = script.stdout
    assert script.returncode == 0, out[-3000:] + script.stderr[-3000:]
    assert "-- Connected: autopilot GENERIC, vehicle ROVER" in out
    assert re.search(r"-- Battery: 2\d\.\d\d V", out), out
    assert re.search(r"-- Parameters: [1-9]\d+ float", out), out
    assert "-- Parameter FAI_K1 = 0.7" in out
    assert "-- Mission uploaded: 4 items" in out
    for step in ("-- Armed", "-- Mission started", "-- Moving", "-- Speed changed",
                 "-- Mission progress: 4/4", "-- Mission finished", "-- Disarmed"):
        assert step in out, out
    assert ("-- Mission downloaded: 4 items [(178, 1.0, 1.0), (93, 6.0, -1.0), "
            "(178, 1.0, 0.5), (93, 6.0, -1.0)]") in out

    client_stack.stop()
    truth = read_splog(client_stack.truth_path).columns
    assert truth["xd_m_s"].max() == pytest.approx(1.5 * SPEED_M_S, abs=0.3)  # set_current_speed
    assert truth["x_m"][-1] - truth["x_m"][0] > 1.5 * SPEED_M_S * 2.0  # it really drove
    assert abs(truth["xd_m_s"][-1]) < 0.1  # and stopped
    assert "FAI_K1" in client_stack.params_path.read_text()
