"""``spherepilot-gcs`` as a process against the whole stack: ``spherepilot-sim serve
--lockstep`` and ``spherepilot-onboard run`` as processes, MAVLink over loopback UDP.

Each CLI call is a new process binding ``udpin:127.0.0.1:PORT``; the onboard service sends
there with ``udpout`` and answers whichever socket spoke to it last.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ground.mavlink.link import Link, LinkOptions
from ground.mavlink.mission_client import MissionClient, MissionItem

FIRST_CONTACT_S = "20"  # the onboard service needs a few seconds to come up


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Stack:
    """A simulator and an onboard service sending MAVLink to ``port``."""

    port: int
    proc: subprocess.Popen[bytes]
    stderr_path: Path
    env: dict[str, str]

    def gcs(self, *args: str, timeout_s: float = 60.0) -> subprocess.CompletedProcess[str]:
        """Run ``spherepilot-gcs --master udpin:127.0.0.1:PORT ARGS``."""
        return subprocess.run(
            [sys.executable, "-m", "ground.cli", "--master", f"udpin:127.0.0.1:{self.port}",
             *args], capture_output=True, text=True, env=self.env, timeout=timeout_s,
            stdin=subprocess.DEVNULL, check=False)

    def ok(self, *args: str) -> subprocess.CompletedProcess[str]:
        result = self.gcs(*args)
        assert result.returncode == 0, (args, result.stderr, self.onboard_log())
        return result

    def json(self, *args: str) -> Any:
        return json.loads(self.ok(*args, "--json").stdout)

    def onboard_log(self) -> str:
        return self.stderr_path.read_text(errors="replace")[-2000:]


@pytest.fixture
def stack(serve: Callable[..., Any], tools: Any, tmp_path: Path) -> Iterator[Callable[..., Stack]]:
    """``stack(*sim_args, onboard_args=())`` starts serve and the onboard service."""
    started: list[Stack] = []

    def start(*sim_args: str, onboard_args: tuple[str, ...] = ()) -> Stack:
        endpoints = tmp_path / f"endpoints-{len(started)}.json"
        serve("--lockstep", "--speedup", "10", "--course", "flat", "--endpoints",
              str(endpoints), *sim_args)
        port = free_udp_port()
        err = tmp_path / f"onboard-{port}.stderr"
        with open(err, "wb") as fh:
            proc = subprocess.Popen(
                [sys.executable, "-m", "onboard", "run", "--sim-endpoints", str(endpoints),
                 "--mavlink", f"udpout:127.0.0.1:{port}", "--log-dir", str(tmp_path / "logs"),
                 "--params", str(tmp_path / f"vehicle-{port}.parm"), *onboard_args],
                stdout=subprocess.DEVNULL, stderr=fh, stdin=subprocess.DEVNULL, env=tools.env())
        started.append(Stack(port, proc, err, tools.env()))
        return started[-1]

    yield start
    for s in started:
        tools.stop_process(s.proc)


def one_line(text: str) -> str:
    lines = text.strip().splitlines()
    assert len(lines) == 1, text
    return lines[0]


def test_given_a_simulated_robot_then_the_cli_reads_tunes_arms_and_drives_it(
    stack: Callable[..., Stack], tmp_path: Path
) -> None:
    robot = stack()
    status = robot.json("--timeout", FIRST_CONTACT_S, "status")
    assert status["vehicle"] == {"sysid": 1, "compid": 1, "type": "GROUND_ROVER",
                                 "autopilot": "GENERIC", "signed": False}
    assert (status["mode"], status["custom_mode"], status["armed"]) == ("HOLD", 4, False)
    assert status["system_status"] in ("STANDBY", "ACTIVE", "CRITICAL", "BOOT")
    assert set(status["position"]) == {"x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s"}
    assert set(status["pendulum"]) == {"phi_rad", "phi_deg", "phid_rad_s"}
    assert isinstance(status["gps"]["fix_type"], int) and "satellites" in status["gps"]
    assert {s["name"] for s in status["sensors"]} >= {"3D_GYRO", "GPS", "AHRS"}
    assert all(set(s) == {"name", "enabled", "healthy"} for s in status["sensors"])
    assert set(status["battery"]) == {"voltage_v", "current_a", "remaining_pct"}
    assert "tau_nm" in status["controller"] and isinstance(status["statustexts"], list)

    assert robot.json("params", "get", "FAI_K1")["value"] == 0.969454
    assert robot.ok("params", "set", "FAI_K1", "0.8").stdout.strip() == "FAI_K1  0.969454 -> 0.8"
    assert robot.json("params", "get", "FAI_K1")["value"] == 0.8
    refused = robot.gcs("params", "set", "FAI_K1", "-5")
    assert refused.returncode == 1 and refused.stdout == ""
    assert "FAI_K1" in one_line(refused.stderr) and "outside" in refused.stderr

    with Link.connect(LinkOptions(master=f"udpin:127.0.0.1:{robot.port}")) as link:
        profile = [  # the vehicle's speed-profile encoding: 1.5 m/s for 2 s
            MissionItem(mavlink2.MAV_CMD_DO_CHANGE_SPEED, param1=1.0, param2=1.5, param3=-1.0),
            MissionItem(mavlink2.MAV_CMD_NAV_DELAY, param1=2.0, param2=-1.0, param3=-1.0,
                        param4=-1.0)]
        mission = MissionClient(link)
        mission.upload(profile)
        assert mission.download() == profile
    assert robot.json("mode", "AUTO")["custom_mode"] == 10

    assert robot.ok("mode", "GUIDED").stdout.strip() == "mode GUIDED (15)"
    deadline = time.monotonic() + 40.0
    while (armed := robot.gcs("arm")).returncode != 0:
        assert armed.returncode == 1 and "PreArm:" in one_line(armed.stderr)
        assert time.monotonic() < deadline, "the vehicle did not become ready to arm in 40 s"
        time.sleep(0.5)
    assert armed.stdout.strip() == "armed"
    assert robot.json("speed", "2") == {"command": "speed", "speed_m_s": 2.0,
                                        "result": "ACCEPTED"}
    status = robot.json("status")
    assert (status["mode"], status["armed"]) == ("GUIDED", True)
    assert "GUIDED (15)  ARMED" in robot.ok("status").stdout
    assert robot.ok("stop").stdout.strip() == "stopped: HOLD, speed 0"
    assert robot.ok("disarm").stdout.strip() == "disarmed"
    status = robot.json("status")
    assert (status["mode"], status["armed"]) == ("HOLD", False)


def test_given_a_signing_robot_that_cannot_arm_then_arm_exits_1_with_its_prearm_text(
    stack: Callable[..., Stack], tmp_path: Path
) -> None:
    key = tmp_path / "signing.key"
    key.write_bytes(os.urandom(32))
    robot = stack("--rtk-outage", "0:1000", onboard_args=("--signing-key", str(key)))
    assert robot.json("--signing-key", str(key), "--timeout", FIRST_CONTACT_S, "status")[
        "vehicle"]["signed"] is True
    refused = robot.gcs("--signing-key", str(key), "arm")
    assert (refused.returncode, refused.stdout) == (1, "")
    assert one_line(refused.stderr).startswith("spherepilot-gcs: arm refused: PreArm: ")
    unsigned = robot.gcs("arm")
    assert unsigned.returncode == 1
    assert "Signing: refused 1 unsigned" in one_line(unsigned.stderr)
    assert "give --signing-key" in unsigned.stderr


@pytest.mark.alone
def test_given_no_vehicle_then_status_fails_in_one_line_within_the_timeout(
    tools: Any,
) -> None:
    port = free_udp_port()
    start = time.monotonic()
    result = subprocess.run(
        [sys.executable, "-m", "ground.cli", "--master", f"udpin:127.0.0.1:{port}",
         "--timeout", "1", "status", "--json"],
        capture_output=True, text=True, env=tools.env(), timeout=30, check=False)
    elapsed = time.monotonic() - start
    assert (result.returncode, result.stdout) == (1, "")
    assert "no vehicle heartbeat" in one_line(result.stderr)
    assert elapsed < 4.0


def test_given_a_ground_station_killed_mid_run_then_catalog_and_tlog_stay_readable(
    stack: Callable[..., Stack], tmp_path: Path
) -> None:
    s = stack()
    catalog = str(tmp_path / "runs.sqlite")
    env = dict(s.env, XDG_DATA_HOME=str(tmp_path / "xdg"))
    gcs = subprocess.Popen(
        [sys.executable, "-m", "ground.cli", "--master", f"udpin:127.0.0.1:{s.port}", "run",
         "--exp", "1", "--catalog", catalog],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL, env=env)
    try:
        tlog = None
        deadline = time.monotonic() + 90.0
        while time.monotonic() < deadline and tlog is None:  # wait until the run is under way
            time.sleep(1.0)
            listed = s.gcs("logs", "list", "--json", "--catalog", catalog)
            runs = json.loads(listed.stdout) if listed.returncode == 0 else []
            if runs:
                shown = json.loads(s.ok("logs", "show", runs[0]["id"], "--json",
                                        "--catalog", catalog).stdout)
                path = Path(shown["tlog"]) if shown.get("tlog") else None
                if path is not None and path.exists() and path.stat().st_size > 100_000:
                    tlog = path
        assert tlog is not None, "the run never got under way"
        gcs.kill()  # SIGKILL: no cleanup at all
        gcs.wait(10)
    finally:
        if gcs.poll() is None:
            gcs.kill()
            gcs.wait(10)
    runs = json.loads(s.ok("logs", "list", "--json", "--catalog", catalog).stdout)
    assert runs[0]["outcome"] == "incomplete"
    dumped = subprocess.run(
        [sys.executable, str(Path(sys.executable).with_name("mavlogdump.py")), "--types",
         "HEARTBEAT", str(tlog)], capture_output=True, text=True, timeout=60, check=False)
    assert dumped.returncode == 0 and "HEARTBEAT {" in dumped.stdout
