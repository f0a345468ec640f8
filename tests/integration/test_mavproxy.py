"""MAVProxy flies the simulated robot: connects, fetches every parameter, changes mode, arms,
sets a speed, disarms. MAVProxy is heavy (opencv, vtk), so it is not a test dependency:
``make mavproxy-check`` installs it into .venv and runs this test; without it the test skips."""

from __future__ import annotations

import importlib.util
import re
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("MAVProxy") is None,
    reason="MAVProxy not installed (make mavproxy-check installs it and runs this test)",
)


def test_given_mavproxy_then_it_flies_the_vehicle(
    serve: Callable[..., Any], tools: Any, tmp_path: Path
) -> None:
    endpoints = tmp_path / "endpoints.json"
    serve("--lockstep", "--course", "flat", "--endpoints", str(endpoints))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    vehicle = subprocess.Popen(
        [sys.executable, "-m", "onboard", "run", "--sim-endpoints", str(endpoints),
         "--mavlink", f"udpout:127.0.0.1:{port}", "--params", str(tmp_path / "p.parm"),
         "--log-dir", str(tmp_path / "logs")],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=tools.env(),
    )
    mavproxy = shutil.which("mavproxy.py") or str(Path(sys.executable).with_name("mavproxy.py"))
    script = [("param fetch", 10.0), ("mode GUIDED", 2.0), ("arm throttle", 3.0),
              ("setspeed 2", 5.0), ("disarm", 2.0), ("exit", 0.0)]
    try:
        proxy = subprocess.Popen(
            [sys.executable, mavproxy, f"--master=udpin:127.0.0.1:{port}",
             f"--state-basedir={tmp_path / 'mavproxy'}"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            env=tools.env(),
        )
        assert proxy.stdin is not None
        time.sleep(3.0)
        for command, pause_s in script:
            proxy.stdin.write(command + "\n")
            proxy.stdin.flush()
            time.sleep(pause_s)
        out, _ = proxy.communicate(timeout=30)
    finally:
        vehicle.terminate()
        vehicle.wait(15)
    assert "Detected vehicle 1:1" in out
    assert re.search(r"Received \d+ parameters", out), out[-2000:]
    assert "DO_SET_MODE: ACCEPTED" in out
    assert "COMPONENT_ARM_DISARM: ACCEPTED" in out
    assert "DO_CHANGE_SPEED: ACCEPTED" in out
    assert "fence breach" not in out
