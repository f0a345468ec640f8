"""No data loss: SIGKILL of the onboard service and of the ground station at random moments
of a run (seeded), then count what the logs lost.

Onboard: every tick sends one torque command, on which the lockstep simulator takes one step,
so the simulator's step count is the number of rows the log should hold; the log is written in
blocks (``rows_per_block`` rows or 0.5 s), so a kill may lose the block being filled, no more.
Ground station: the tlog takes every record with one ``write(2)``; it must parse with pymavlink
to its end, and the catalog must list the run as ``incomplete``.
"""

from __future__ import annotations

import json
import random
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from pymavlink import mavutil

from ground.runlog import RunCatalog, TlogReader

KILLS = 3
SEED = 7
SPEED_M_S = 1.0


def test_given_the_onboard_service_killed_at_random_then_its_log_loses_at_most_one_block(
    rig: Any, faults: Any, tmp_path: Path
) -> None:
    rng = random.Random(SEED)
    lost = []
    for k in range(KILLS):
        r = rig()
        r.drive(SPEED_M_S)
        r.watch(r.seen.t_s + rng.uniform(0.3, 3.0))
        r.vehicle.proc.kill()
        r.vehicle.proc.wait(10)
        out = r.read(r.vehicle.proc.returncode)
        ticks = out.summary["core"]["steps"]  # = torque commands = ticks (no disarm here)
        path = next(r.log_dir.glob("*.splog"))
        csv = subprocess.run(
            [sys.executable, "-m", "onboard.log", str(path), "--json", "--out",
             str(tmp_path / f"kill-{k}.csv")], capture_output=True, text=True, timeout=60,
            env=faults.child_env(), check=False)
        assert csv.returncode == 0, csv.stderr
        report = json.loads(csv.stdout)
        assert report["rows"] == out.log_rows
        lost.append((ticks - out.log_rows, ticks, out.log["t_s"][-1], out.log_torn))
        assert 0 <= ticks - out.log_rows <= out.rows_per_block, (ticks, out.log_rows)
        assert out.log["armed"][-1] == 1.0  # it was killed while driving
    print(f"onboard kills: (rows lost, ticks, last row t_s, torn tail) {lost}; block "
          f"{out.rows_per_block} rows")


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def gcs(port: int, env: dict[str, str], *args: str, timeout_s: float = 60.0) -> Any:
    return subprocess.run(
        [sys.executable, "-m", "ground.cli", "--master", f"udpin:127.0.0.1:{port}", *args],
        capture_output=True, text=True, env=env, timeout=timeout_s, stdin=subprocess.DEVNULL,
        check=False)


def list_runs(catalog: str) -> list[Any]:
    """The catalog's runs, read in-process (the CLI is checked once, at the end)."""
    if not Path(catalog).exists():
        return []
    with RunCatalog(catalog) as cat:
        return cat.list()


def disarm(r: Any) -> None:
    """Disarm what the killed station may have left armed (its ACK goes to the station that
    spoke last, so wait for a disarmed HEARTBEAT instead)."""
    r.vehicle.gcs.mav.command_long_send(1, 1, 400, 0, *([0.0] * 7))
    n = len(r.seen.heartbeats)
    r.watch(1e9, timeout_s=10.0, stop=lambda seen: any(
        not armed for _t, armed, _m in seen.heartbeats[n:]))
    assert not r.seen.heartbeats[-1][1]


def count_pymavlink(path: Path) -> tuple[int, float]:
    """Messages pymavlink reads from a tlog, and the last one's timestamp (Unix s)."""
    log = mavutil.mavlink_connection(str(path))
    count, last = 0, 0.0
    while (msg := log.recv_match()) is not None:
        count += 1
        last = msg._timestamp
    log.close()
    return count, last


def test_given_the_ground_station_killed_at_random_then_tlog_and_catalog_stay_consistent(
    rig: Any, faults: Any, tmp_path: Path
) -> None:
    rng = random.Random(SEED)
    port = free_udp_port()
    r = rig(onboard_args=("--mavlink", f"udpout:127.0.0.1:{port}"))  # a second GCS link
    r.vehicle.heartbeat()
    catalog = str(tmp_path / "runs.sqlite")
    env = dict(faults.child_env(), XDG_DATA_HOME=str(tmp_path / "xdg"))
    results = []
    for _ in range(KILLS):
        known = {run.id for run in list_runs(catalog)}
        proc = subprocess.Popen(
            [sys.executable, "-m", "ground.cli", "--master", f"udpin:127.0.0.1:{port}",
             "--timeout", "20", "run", "--exp", "1", "--catalog", catalog],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL,
            env=env)
        try:
            run_id, tlog = None, None
            deadline = time.monotonic() + 60.0
            while tlog is None and time.monotonic() < deadline:
                time.sleep(0.2)
                new = [run for run in list_runs(catalog) if run.id not in known]
                if new and new[0].tlog is not None:
                    run_id, tlog = new[0].id, new[0].tlog
            assert tlog is not None and run_id is not None, "the run never started"
            time.sleep(rng.uniform(0.5, 4.0))
            proc.kill()  # SIGKILL: no cleanup at all
            killed_at = time.time()
            proc.wait(10)
        finally:
            faults.stop_process(proc, sig=signal.SIGKILL)
        reader = TlogReader(tlog)
        records = sum(1 for _ in reader)
        count, last_s = count_pymavlink(tlog)
        results.append((run_id, records, count, reader.skipped_bytes, reader.torn_tail,
                        round(killed_at - last_s, 3)))
        assert count == records > 0 and reader.skipped_bytes == 0 and not reader.torn_tail
        assert killed_at - last_s < 0.5  # telemetry streams at >= 20 Hz: nothing held back
        disarm(r)
    runs = {run["id"]: run for run in json.loads(
        gcs(port, env, "logs", "list", "--json", "--catalog", catalog).stdout)}
    print(f"ground-station kills: (run, records, pymavlink messages, skipped bytes, torn, "
          f"last record before the kill s) {results}; outcomes "
          f"{[runs[res[0]]['outcome'] for res in results]}")
    assert [runs[res[0]]["outcome"] for res in results] == ["incomplete"] * KILLS
