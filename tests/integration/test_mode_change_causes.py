"""The vehicle's stated cause reaches the ground station: ``spherepilot-gcs run --profile`` as
a process against ``serve --lockstep`` and ``onboard run`` (processes, loopback UDP). A normal
end reports ``Mode AUTO->HOLD: mission complete``; a failsafe (the pendulum over a small
``LEAN_MAX``) ends the run early and the report names that failsafe, not the last warning."""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.integration.test_gcs_profile import Robot, robot_stack

FIRST_CONTACT_S = "60"  # the onboard service starts slowly on a loaded machine
RUN_LIMIT_S = 400.0  # lockstep runs at a tenth of real time on a saturated machine
WALK = '[[segment]]\nspeed_m_s = 1.5\nduration_s = 3.0\n'
# a walk first: the step to 4 m/s leans the pendulum past LEAN_MAX after heartbeats showed AUTO
SPRINT = WALK + '[[segment]]\nspeed_m_s = 4.0\nduration_s = 10.0\n'


@pytest.fixture
def robot(serve: Callable[..., Any], tools: Any, tmp_path: Path) -> Iterator[Robot]:
    """Real time (speedup 1); a loaded machine starts the simulator slowly."""
    with robot_stack(serve, tools, tmp_path, "1", serve_timeout_s=60.0) as stack:
        yield stack


@pytest.mark.timeout(1000)  # two runs; the whole stack on a saturated machine
def test_given_a_normal_end_then_a_failsafe_then_run_reports_the_vehicles_cause(
    robot: Robot, tmp_path: Path
) -> None:
    catalog = ("--catalog", str(robot.catalog))
    walk, sprint = tmp_path / "walk.toml", tmp_path / "sprint.toml"
    walk.write_text(WALK)
    sprint.write_text(SPRINT)

    done = robot.gcs("--timeout", FIRST_CONTACT_S, "run", "--profile", str(walk), "--json",
                     *catalog, timeout_s=RUN_LIMIT_S)
    assert done.returncode == 0, (done.stderr[-3000:], robot.onboard_log())
    report = json.loads(done.stdout)
    assert report["auto_ended"] == {"from": "AUTO", "to": "HOLD", "cause": "mission complete",
                                    "text": "Mode AUTO->HOLD: mission complete"}
    assert "the vehicle: Mode AUTO->HOLD: mission complete" in done.stderr

    assert robot.gcs("params", "set", "LEAN_MAX", "10").returncode == 0
    cut = robot.gcs("run", "--profile", str(sprint), "--json", *catalog, timeout_s=RUN_LIMIT_S)
    assert cut.returncode == 1 and cut.stdout, (cut.stderr[-3000:], robot.onboard_log())
    report = json.loads(cut.stdout)
    ended = report["auto_ended"]
    assert (ended["from"], ended["to"]) == ("AUTO", "HOLD"), ended
    assert ended["cause"].startswith("failsafe: lean ") and "LEAN_MAX" in ended["cause"]
    assert report["ended_early"].endswith(ended["text"])
    assert f"failed: {report['ended_early']}" in cut.stderr

    shown = robot.gcs("logs", "report", report["run_id"], *catalog)
    assert shown.returncode == 0, shown.stderr
    assert f"the vehicle: {ended['text']}" in shown.stdout
