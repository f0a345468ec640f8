"""``spherepilot-sim serve --can-interface NAME --can-channel CHANNEL``: the whole stack with
the emulated drives on a bus other than the built-in hub, flown by ``spherepilot-gcs run``.

- ``spherepilot_vcan`` on a hub started separately (any machine);
- python-can's ``virtual`` bus, simulator and onboard service in one process (any machine);
- ``socketcan``/``vcan0`` (Linux with the vcan module; skipped with the reason elsewhere).
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import can
import pytest

from onboard.protocols import odrive_can as oc

ROOT = Path(__file__).resolve().parents[2]
KERNEL_CHANNEL = "vcan0"


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def processes(tools: Any) -> Iterator[Callable[..., subprocess.Popen[bytes]]]:
    """``start(argv, stderr_path)``: a process, terminated (then killed) at the end."""
    started: list[subprocess.Popen[bytes]] = []

    def start(argv: list[str], err: Path, env: dict[str, str]) -> subprocess.Popen[bytes]:
        with open(err, "wb") as fh:
            proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=fh,
                                    stdin=subprocess.DEVNULL, env=env)
        started.append(proc)
        return proc

    yield start
    for proc in started:
        tools.stop_process(proc)


def fly_exp1(port: int, env: dict[str, str], err: Path) -> dict[str, Any]:
    """``spherepilot-gcs run --exp 1 --json`` against the onboard service sending to ``port``."""
    result = subprocess.run(
        [sys.executable, "-m", "ground.cli", "--master", f"udpin:127.0.0.1:{port}",
         "--timeout", "30", "run", "--exp", "1", "--json"],
        capture_output=True, text=True, env=env, timeout=240, stdin=subprocess.DEVNULL,
        check=False)
    assert result.returncode == 0, (result.stderr[-1500:], err.read_text()[-1500:])
    report: dict[str, Any] = json.loads(result.stdout)
    stage2 = report.get("stage2", {})
    print(f"exp 1: converged {report['converged']}, stage 2 ex_rmse {stage2.get('ex_rmse_m')} m, "
          f"tau_max {report['tau_max_nm']} N m, wall {report.get('wall_s')} s")
    return report


def onboard_argv(endpoints: Path, port: int, tmp_path: Path) -> list[str]:
    return ["--mavlink", f"udpout:127.0.0.1:{port}", "--log-dir", str(tmp_path / "logs"),
            "--params", str(tmp_path / f"vehicle-{port}.parm")]


def assert_flew(report: dict[str, Any]) -> None:
    assert report["experiment"] == 1 and report["source"] == "telemetry"
    assert report["converged"] is True, report
    assert report["tau_max_nm"] <= 8.0 + 1e-6  # the drives' torque limit: no spike


def fly_on(bus: tuple[str, str], serve: Callable[..., Any], tools: Any,
           processes: Callable[..., subprocess.Popen[bytes]], tmp_path: Path) -> dict[str, Any]:
    """Serve on ``bus``, run the onboard service from the endpoints, fly experiment 1."""
    endpoints = tmp_path / "endpoints.json"
    served = serve("--lockstep", "--speedup", "10", "--course", "flat", "--endpoints",
                   str(endpoints), "--can-interface", bus[0], "--can-channel", bus[1])
    assert served.endpoints["can"] == {"interface": bus[0], "channel": bus[1]}
    assert served.endpoints["hub_pid"] is None
    assert json.loads(endpoints.read_text()) == served.endpoints
    port = free_udp_port()
    err = tmp_path / "onboard.stderr"
    processes([sys.executable, "-m", "onboard", "run", "--sim-endpoints", str(endpoints),
               *onboard_argv(endpoints, port, tmp_path)], err, tools.env())
    report = fly_exp1(port, tools.env(), err)
    assert served.proc.poll() is None
    return report


def test_given_a_separate_hub_then_serve_joins_it_and_gcs_run_flies_exp_1(
        serve: Callable[..., Any], tools: Any, vcan_hub: str,
        processes: Callable[..., subprocess.Popen[bytes]], tmp_path: Path) -> None:
    assert_flew(fly_on(("spherepilot_vcan", vcan_hub), serve, tools, processes, tmp_path))
    probe = subprocess.run(
        [sys.executable, "-m", "onboard", "probe", "--sim-endpoints",
         str(tmp_path / "endpoints.json"), "--seconds", "0.5", "--json"],
        capture_output=True, text=True, env=tools.env(), timeout=60, check=False)
    # a lockstep simulator streams nothing to a probe: the serial devices are missing (exit 1)
    report = json.loads(probe.stdout)
    assert probe.returncode == 1 and report["missing"] == ["imu", "rtk"], probe.stderr
    found = report["can"]
    assert found["interface"] == "spherepilot_vcan" and found["state"] == "active"
    assert found["channel_info"] == f"spherepilot_vcan {vcan_hub}"


def test_given_python_cans_virtual_bus_then_one_process_serves_and_flies_exp_1(
        tools: Any, processes: Callable[..., subprocess.Popen[bytes]], tmp_path: Path) -> None:
    endpoints, port = tmp_path / "endpoints.json", free_udp_port()
    err = tmp_path / "one-process.stderr"
    proc = processes([sys.executable, str(ROOT / "tests" / "integration" / "one_process_stack.py"),
                      str(endpoints), "--", *onboard_argv(endpoints, port, tmp_path)],
                     err, tools.env())
    assert_flew(fly_exp1(port, tools.env(), err))
    can_endpoint = json.loads(endpoints.read_text())["can"]
    assert can_endpoint["interface"] == "virtual"
    proc.terminate()
    assert proc.wait(30) == 0, err.read_text()[-1500:]


@pytest.fixture
def kernel_vcan(tools: Any) -> str:
    """``vcan0`` if this kernel has it, else the test is skipped with the reason."""
    reason = tools.kernel_can_missing(KERNEL_CHANNEL)
    if reason is not None:
        pytest.skip(f"socketcan:{KERNEL_CHANNEL} variant: {reason}")
    return KERNEL_CHANNEL


def test_given_kernel_vcan_then_lockstep_needs_no_echo_and_frames_carry_kernel_stamps(
        kernel_vcan: str, serve: Callable[..., Any]) -> None:
    served = serve("--lockstep", "--course", "flat", "--can-interface", "socketcan",
                   "--can-channel", kernel_vcan)
    assert served.endpoints["can"] == {"interface": "socketcan", "channel": kernel_vcan}
    arb, data = oc.encode(oc.SetInputTorque(0.0), 0)
    enc0 = oc.encode(oc.GetEncoderEstimates(0.0, 0.0), 0)[0]
    with can.Bus(interface="socketcan", channel=kernel_vcan) as bus:
        for _ in range(20):
            bus.send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))
            deadline = time.monotonic() + 5.0
            while True:
                msg = bus.recv(max(0.0, deadline - time.monotonic()))
                assert msg is not None, "no encoder frame for a torque command"
                if msg.arbitration_id == enc0:
                    break
            assert abs(time.time() - msg.timestamp) < 5.0  # the kernel's reception stamp


def test_given_kernel_vcan_then_gcs_run_flies_exp_1(
        kernel_vcan: str, serve: Callable[..., Any], tools: Any,
        processes: Callable[..., subprocess.Popen[bytes]], tmp_path: Path) -> None:
    assert_flew(fly_on(("socketcan", kernel_vcan), serve, tools, processes, tmp_path))
