"""The lockstep stack is independent of the machine's load: ``spherepilot-sim serve --lockstep``
and ``spherepilot-onboard run`` (disarmed, ``LOG_DISARMED 1``: every tick logged, the estimator
running on the seeded sensor noise) with a ground-station link streaming telemetry at the demo's
rates, once alone and once beside two busy loops, give the same truth log and the same onboard
log, row for row and bit for bit (wall-clock columns aside).

What it guards: every path by which a period's data reaches its tick (the encoder frames on the
CAN hub, the IMU and RTK bytes on the ptys, the stale-data tick of the lockstep clock). What it
does not: commands from a ground station land at whatever tick the wall clock says (README,
"Reproducing a run"), so nothing here is commanded.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ground.demo.processes import free_udp_port, stop_process
from ground.experiment.procedure import raise_stream_rates
from ground.mavlink.link import Link, LinkOptions
from onboard.log import LogReader

RUN_S = 4.0  # simulated: 2000 ticks
SEED = 3
BUSY_LOOPS = 2
WALL_CLOCK_COLUMNS = {"mono_s", "compute_us"}  # time.monotonic() at the tick, its compute time
START_TIMEOUT_S = 20.0
RUN_TIMEOUT_S = 120.0

# alone: it loads the machine (two busy loops) and its point is what load does
pytestmark = pytest.mark.alone


def lockstep_run(workdir: Path, busy_loops: int) -> dict[str, Any]:
    """Serve RUN_S in lockstep, run the onboard service against it with a telemetry link, beside
    ``busy_loops`` busy loops; the truth log, the onboard log and the simulator's summary."""
    workdir.mkdir()
    params = workdir / "params.parm"
    params.write_text("LOG_DISARMED 1\n")
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"],
                             stdin=subprocess.DEVNULL) for _ in range(busy_loops)]
    procs: list[subprocess.Popen[bytes]] = []
    try:
        with open(workdir / "serve.stderr", "wb") as err:
            serve = subprocess.Popen(
                [sys.executable, "-m", "sim_bridge.cli", "serve", "--lockstep", "--course",
                 "paper", "--seed", str(SEED), "--duration", str(RUN_S),
                 "--truth-log", str(workdir / "truth.splog"),
                 "--endpoints", str(workdir / "sim.json")],
                stdout=subprocess.DEVNULL, stderr=err, stdin=subprocess.DEVNULL)
        procs.append(serve)
        port = free_udp_port()
        _wait_for_file(workdir / "sim.json", serve)
        with open(workdir / "onboard.stderr", "wb") as err:
            onboard = subprocess.Popen(
                [sys.executable, "-m", "onboard", "run", "--sim-endpoints",
                 str(workdir / "sim.json"), "--mavlink", f"udpout:127.0.0.1:{port}",
                 "--params", str(params), "--log-dir", str(workdir / "logs")],
                stdout=subprocess.DEVNULL, stderr=err, stdin=subprocess.DEVNULL)
        procs.append(onboard)
        with Link.connect(LinkOptions(master=f"udpin:127.0.0.1:{port}",
                                      timeout_s=START_TIMEOUT_S)) as link:
            raise_stream_rates(link)
            serve.wait(RUN_TIMEOUT_S)  # it stops by itself after RUN_S of simulated time
        stop_process(onboard, sig=signal.SIGINT)
    finally:
        for proc in (*procs, *busy):
            stop_process(proc, 5.0, signal.SIGKILL if proc in busy else signal.SIGTERM)
    serve_err = (workdir / "serve.stderr").read_text(errors="replace")
    summary = json.loads(serve_err.rsplit("stopped: ", 1)[1].splitlines()[0])
    (onboard_log,) = (workdir / "logs").glob("onboard-*.splog")
    return {"truth": LogReader(workdir / "truth.splog").read(),
            "onboard": LogReader(onboard_log).read(), "summary": summary}


def _wait_for_file(path: Path, proc: subprocess.Popen[bytes]) -> None:
    deadline = time.monotonic() + START_TIMEOUT_S
    while not (path.exists() and path.stat().st_size):
        assert proc.poll() is None and time.monotonic() < deadline, "serve did not start"
        time.sleep(0.05)


def first_difference(a: dict[str, np.ndarray], b: dict[str, np.ndarray],
                     rows: int) -> tuple[int, str] | None:
    """The first row (and its column) where two logs differ in their first ``rows`` rows."""
    first: tuple[int, str] | None = None
    for name in a:
        if name in WALL_CLOCK_COLUMNS:
            continue
        x, y = a[name][:rows], b[name][:rows]
        differs = ~((x == y) | (np.isnan(x) & np.isnan(y)))
        if differs.any():
            row = int(np.argmax(differs))
            if first is None or row < first[0]:
                first = (row, name)
    return first


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    tmp = tmp_path_factory.mktemp("lockstep-determinism")
    return {"alone": lockstep_run(tmp / "alone", 0),
            "loaded": lockstep_run(tmp / "loaded", BUSY_LOOPS)}


def test_the_simulated_world_is_the_same_beside_busy_loops(runs: dict[str, Any]) -> None:
    alone, loaded = runs["alone"]["truth"], runs["loaded"]["truth"]
    steps = round(RUN_S * 500)
    assert len(alone["t_s"]) == len(loaded["t_s"]) == steps
    assert first_difference(alone, loaded, steps) is None


def test_every_tick_sees_the_same_data_beside_busy_loops(runs: dict[str, Any]) -> None:
    # the ticks that follow the simulator's last step (it exits; its last bytes may be unread,
    # and the lockstep clock ticks on stale data until it is lost) are not compared
    steps = len(runs["alone"]["truth"]["t_s"])
    alone, loaded = runs["alone"]["onboard"], runs["loaded"]["onboard"]
    assert min(len(alone["t_s"]), len(loaded["t_s"])) >= steps
    diff = first_difference(alone, loaded, steps)
    assert diff is None, (
        f"first difference at tick {diff[0]} (t = {alone['t_s'][diff[0]]:.3f} s), "
        f"column {diff[1]}; simulator: alone {runs['alone']['summary']}, "
        f"loaded {runs['loaded']['summary']}")
