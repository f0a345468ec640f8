"""MAVSDK flies the simulated robot: examples/mavsdk_speed_mission.py, a MAVSDK-Python script
in the style of MAVSDK's own examples, run unchanged against ``serve`` + ``onboard run``:
discovery, telemetry, parameters, a speed mission uploaded with mission_raw, arm, AUTO,
set_current_speed, the mission's end, disarm, the mission downloaded. The simulator's truth
says whether the robot really moved. The `mavsdk` wheel (a test dependency) carries MAVSDK's
C++ library and runs it inside the script's process: no mavsdk_server to start or stop."""

from __future__ import annotations

import os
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
    stack = client_stack()
    script = subprocess.run(
        [sys.executable, str(EXAMPLE), f"udpin://127.0.0.1:{stack.port}",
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

    stack.stop()
    truth = read_splog(stack.truth_path).columns
    # set_current_speed took it from SPEED_M_S to 1.5 x: above the first leg, no runaway (the
    # speed loop overshoots the step: peaks of 1.5-1.8 m/s seen)
    assert 1.3 * SPEED_M_S <= truth["xd_m_s"].max() <= 2.0 * SPEED_M_S
    assert truth["x_m"][-1] - truth["x_m"][0] > 1.5 * SPEED_M_S * 2.0  # it really drove
    # and stopped: the script disarms once telemetry reads under 0.1 m/s; the truth adds the
    # estimate's error and what the shell coasts after the disarm (0.146 m/s seen under load)
    assert abs(truth["xd_m_s"][-1]) < 0.2
    assert "FAI_K1" in stack.params_path.read_text()


WATCH_AND_ARM = """
import asyncio, sys
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync, ActionError
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

async def run(url):
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        await sdk.add_any_connection(url)
        system = await sdk.first_autopilot(timeout_s=30.0)
        pos_vel = await TelemetryAsync(system).position_velocity_ned()
        print(f"-- Speed: {pos_vel.velocity.north_m_s:.3f} m/s")
        try:
            await ActionAsync(system).arm()
            print("-- Armed")
        except ActionError as error:
            print(f"-- Arm refused: {error.result.name}")

asyncio.run(run(sys.argv[1]))
"""


def test_given_a_signing_vehicle_then_mavsdk_without_signing_watches_but_cannot_arm(
        client_stack: Any, tools: Any, tmp_path: Path) -> None:
    key = tmp_path / "vehicle.key"
    key.write_bytes(os.urandom(32))
    key.chmod(0o600)
    stack = client_stack("--signing-key", str(key), "--signing-allow-unsigned-read")
    script = subprocess.run(
        [sys.executable, "-c", WATCH_AND_ARM, f"udpin://127.0.0.1:{stack.port}"],
        capture_output=True, text=True, timeout=120, env=tools.env(),
    )
    assert script.returncode == 0, script.stdout[-2000:] + script.stderr[-2000:]
    assert "-- Speed: " in script.stdout  # signed telemetry reads without the key
    assert "-- Arm refused: COMMAND_DENIED" in script.stdout, script.stdout
