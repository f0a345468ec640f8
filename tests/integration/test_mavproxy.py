"""MAVProxy flies the simulated robot: connects, fetches every parameter, changes mode, arms,
sets a speed, disarms; with the vehicle's signing key it loads a speed mission (`wp load`),
flies it in AUTO and reads it back (`wp list`). MAVProxy is heavy (opencv, vtk), so it is not
a test dependency: ``make mavproxy-check`` installs it into .venv and runs these tests; without
it they skip."""

from __future__ import annotations

import hashlib
import importlib.util
import re
import shutil
import socket
import subprocess
import sys
import threading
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
        tools.stop_process(vehicle)
    assert "Detected vehicle 1:1" in out
    assert re.search(r"Received \d+ parameters", out), out[-2000:]
    assert "DO_SET_MODE: ACCEPTED" in out
    assert "COMPONENT_ARM_DISARM: ACCEPTED" in out
    assert "DO_CHANGE_SPEED: ACCEPTED" in out
    assert "fence breach" not in out


class MavproxySession:
    """MAVProxy on udpin:127.0.0.1:``port``, driven by what it prints (commands typed on its
    console, each answer awaited)."""

    def __init__(self, port: int, tmp_path: Path, env: Any) -> None:
        mavproxy = shutil.which("mavproxy.py") or str(
            Path(sys.executable).with_name("mavproxy.py"))
        self.proc = subprocess.Popen(
            [sys.executable, mavproxy, f"--master=udpin:127.0.0.1:{port}",
             f"--state-basedir={tmp_path / 'mavproxy'}"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            env=env,
        )
        self.lines: list[str] = []
        self._mark = 0
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line)

    @property
    def out(self) -> str:
        return "".join(self.lines)

    def send(self, command: str) -> None:
        assert self.proc.stdin is not None
        self._mark = len(self.lines)
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def expect(self, pattern: str, timeout_s: float = 30.0) -> bool:
        """Whether MAVProxy printed ``pattern`` (a regex) since the last command."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if re.search(pattern, "".join(self.lines[self._mark:])):
                return True
            time.sleep(0.1)
        return False

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()
        self._reader.join(timeout=5.0)


def test_given_mavproxy_with_the_signing_key_then_it_flies_a_speed_mission(
    client_stack: Any, tools: Any, tmp_path: Path
) -> None:
    passphrase = "sphere-test"
    key = tmp_path / "vehicle.key"
    key.write_bytes(hashlib.sha256(passphrase.encode()).digest())  # MAVProxy's key derivation
    key.chmod(0o600)
    stack = client_stack("--signing-key", str(key))
    wpl = tmp_path / "speed.wpl"
    wpl.write_text("QGC WPL 110\n0\t1\t2\t178\t1\t0.8\t-1\t0\t0\t0\t0\t1\n"
                   "1\t0\t2\t93\t3\t-1\t-1\t-1\t0\t0\t0\t1\n")
    proxy = MavproxySession(stack.port, tmp_path, tools.env())
    try:
        assert proxy.expect("Detected vehicle 1:1", 60.0), proxy.out[-3000:]
        proxy.send(f"signing key {passphrase}")
        assert proxy.expect("Setup signing key")
        assert proxy.expect(r"Received \d+ parameters", 60.0), proxy.out[-3000:]
        proxy.send(f"wp load {wpl}")
        assert proxy.expect("Sent all 2 waypoints"), proxy.out[-3000:]
        proxy.send("wp list")
        assert proxy.expect(r"93 2 .* p1=3\.0 p2=-1\.0"), proxy.out[-3000:]  # read back
        proxy.send("mode GUIDED")
        assert proxy.expect("DO_SET_MODE: ACCEPTED")
        for _ in range(30):  # arm as soon as the prearm checks pass
            proxy.send("arm throttle")
            if proxy.expect("COMPONENT_ARM_DISARM: (ACCEPTED|FAILED)", 10.0) and proxy.expect(
                    "ACCEPTED", 0.1):
                break
        else:
            raise AssertionError(proxy.out[-3000:])
        proxy.send("mode AUTO")
        assert proxy.expect("Mode AUTO")
        assert proxy.expect("Mode HOLD", 60.0), proxy.out[-3000:]  # the mission ended
        proxy.send("disarm")
        assert proxy.expect("COMPONENT_ARM_DISARM: ACCEPTED")
    finally:
        proxy.close()
    signed = proxy.out.split("Setup signing key", 1)[1]
    assert re.findall(r"Signing: refused \d+ unsigned", signed) in (
        [], ["Signing: refused 1 unsigned"])  # at most the summary of a request sent before
    assert "Time has wrapped" not in proxy.out
