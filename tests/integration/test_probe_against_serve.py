"""Bring-up as a user does it: the simulator in one process, ``spherepilot-onboard probe`` (the
real drivers) in another, meeting only on the virtual CAN bus and the serial ptys."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any


def test_given_a_realtime_simulator_then_probe_finds_every_device(
    serve: Callable[..., Any], tools: Any, tmp_path: Path
) -> None:
    endpoints = tmp_path / "endpoints.json"
    serve("--realtime", "--course", "flat", "--endpoints", str(endpoints))
    done = subprocess.run(
        [sys.executable, "-m", "onboard", "probe", "--sim-endpoints", str(endpoints),
         "--seconds", "3", "--json"],
        capture_output=True, text=True, timeout=60, env=tools.env(), check=False,
    )
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    drives = {d["node_id"]: d for d in report["drives"]}
    assert set(drives) == {0, 1}
    for drive in drives.values():
        assert drive["found"] is True
        assert drive["axis_state"] == "IDLE"
        assert 300.0 < drive["encoder_hz"] < 700.0  # 500 Hz nominal; loose: shared machines
        assert 5.0 < drive["heartbeat_hz"] < 15.0
        assert 20.0 < drive["bus_voltage_v"] < 26.0
    imu, rtk = report["imu"], report["rtk"]
    assert imu["found"] is True and 250.0 < imu["rate_hz"] < 550.0
    assert imu["checksum_errors"] == 0
    assert rtk["found"] is True and 12.0 < rtk["rate_hz"] < 28.0
    assert rtk["checksum_errors"] == 0 and rtk["fix_quality"] == 4


def test_given_a_lockstep_simulator_and_a_held_port_then_probe_says_why_and_exits_1(
    serve: Callable[..., Any], tools: Any, tmp_path: Path
) -> None:
    """In lockstep nothing streams without torque commands: the report says so. A serial port
    another process holds (as ``onboard run`` does, exclusively) is refused, not shared."""
    import serial

    endpoints = tmp_path / "endpoints.json"
    served = serve("--lockstep", "--course", "flat", "--endpoints", str(endpoints))
    imu_port = served.endpoints["imu"]["port"]
    with serial.serial_for_url(imu_port, baudrate=921600, timeout=0, exclusive=True):
        done = subprocess.run(
            [sys.executable, "-m", "onboard", "probe", "--sim-endpoints", str(endpoints),
             "--seconds", "1", "--json"],
            capture_output=True, text=True, timeout=60, env=tools.env(), check=False,
        )
    assert done.returncode == 1, done.stderr
    report = json.loads(done.stdout)
    assert "lockstep" in report["note"] and "sees nothing" in report["note"]
    assert report["imu"]["found"] is False
    assert "held by another process" in report["imu"]["error"]
    assert "imu" in report["missing"] and "rtk" in report["missing"]
    assert done.stderr.strip().splitlines()[-1].startswith("spherepilot-onboard probe: not found")
