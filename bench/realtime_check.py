"""``make realtime-check``: the paper's experiments flown through the whole stack on the wall
clock (``serve --realtime`` + ``onboard run`` + ``spherepilot-gcs run``), as processes.

Per run it reports: ok (completed, no failsafe disarm, no prearm refusal), completed or not,
failsafe disarms and prearm refusals (the vehicle's own STATUSTEXTs), late encoder frames, the
onboard loop's period p99/max, and the estimate against the simulator's ``--truth-log`` (RMS
and max of x, xd, phi errors; rows matched on the ``time.monotonic`` clock both logs stamp).
``--hog`` runs a bounded busy loop of one core beside the stack for the whole check (started
and killed here). ``--sched robot`` (default) runs the onboard service as deployed and the
simulator as the hardware it stands in for; ``--sched normal`` neither (see :func:`fly`).

``python -m bench.realtime_check [--hog] [--sched robot|normal] [--runs 1:fai-hsmc ...]
[--json FILE]``
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import json
import os
import select
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from onboard.log import LogReader

ROOT = Path(__file__).resolve().parents[1]
CONTROLLERS = ("fai-hsmc", "ahsmc", "hsmc", "pid")
EXPERIMENTS = (1, 2, 3)
START_TIMEOUT_S = 30.0
RUN_TIMEOUT_S = 180.0
HARDWARE_SCHED = ("chrt", "--fifo", "60")  # the simulator and its hub: hardware, above the host
HOG_MAX_S = 3600.0  # the hog ends by itself after this long even if nobody kills it
HOG_CODE = ("import time\nend = time.monotonic() + {s}\nwhile time.monotonic() < end:\n"
            "    pass\n")


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    return env


def _stop(proc: subprocess.Popen[bytes], timeout_s: float = 15.0) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@contextlib.contextmanager
def cpu_hog(seconds: float = HOG_MAX_S) -> Iterator[subprocess.Popen[bytes]]:
    """A busy loop on one core (bounded: it exits after ``seconds``), killed on exit."""
    proc = subprocess.Popen([sys.executable, "-c", HOG_CODE.format(s=seconds)],
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
    try:
        yield proc
    finally:
        proc.kill()
        proc.wait()


@functools.lru_cache(maxsize=1)
def hardware_sched() -> tuple[str, ...]:
    """``HARDWARE_SCHED`` if this user may use it (``chrt`` present, SCHED_FIFO allowed),
    else () with a warning: the simulator then runs at normal priority."""
    try:
        ok = subprocess.run([*HARDWARE_SCHED, "true"], capture_output=True,
                            check=False).returncode == 0
    except OSError:
        ok = False
    if not ok:
        print("realtime-check: SCHED_FIFO not permitted: the simulator runs at normal "
              "priority", file=sys.stderr)
    return HARDWARE_SCHED if ok else ()


def _free_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def fly(workdir: Path, exp: int, controller: str, seed: int, course: str = "paper",
        sim_args: tuple[str, ...] = (), sched: str = "robot",
        clock: str = "realtime") -> dict[str, Any]:
    """One run; returns its row of the report. ``sched`` "robot": the onboard service as
    deployed (``[loop] realtime = true``: SCHED_FIFO 50, locked memory) and the simulator
    with its hub, which stand in for the drives and sensors, at SCHED_FIFO 60: hardware never
    waits for the host's computation (below the onboard service, at 40, the onboard loop
    stalled 85-170 ms; at nice -15 the simulator itself stalled 50-1,200 ms under load);
    "normal": everything on the default scheduler, as in issue 21's runs."""
    workdir.mkdir(parents=True, exist_ok=True)
    robot = sched == "robot"
    config = workdir / "onboard.toml"
    config.write_text("[loop]\nrealtime = true\n" if robot else "[loop]\nrealtime = false\n")
    endpoints, truth = workdir / "endpoints.json", workdir / "truth.splog"
    procs: list[subprocess.Popen[bytes]] = []
    hub_pid = None
    row: dict[str, Any] = {"exp": exp, "controller": controller, "seed": seed,
                           "course": course, "sched": sched, "ok": False}
    began = time.monotonic()
    try:
        with open(workdir / "serve.stderr", "wb") as err:
            serve = subprocess.Popen(
                [*(hardware_sched() if robot else ()),
                 sys.executable, "-m", "sim_bridge.cli", "serve", f"--{clock}", "--course",
                 course, "--seed", str(seed), "--truth-log", str(truth), "--endpoints",
                 str(endpoints), *sim_args],
                stdout=subprocess.PIPE, stderr=err, stdin=subprocess.DEVNULL, env=_env())
        procs.append(serve)
        assert serve.stdout is not None
        ready, _, _ = select.select([serve.stdout], [], [], START_TIMEOUT_S)
        line = serve.stdout.readline() if ready else b""
        if not line:
            row.update(completed=False, reason="the simulator did not start")
            return row
        hub_pid = json.loads(line).get("hub_pid")
        port = _free_udp_port()
        with open(workdir / "onboard.stderr", "wb") as err:
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "onboard", "run", "--config", str(config),
                 "--sim-endpoints", str(endpoints),
                 "--mavlink", f"udpout:127.0.0.1:{port}", "--params", str(workdir / "p.parm"),
                 "--log-dir", str(workdir / "logs")],
                stdout=subprocess.DEVNULL, stderr=err, stdin=subprocess.DEVNULL, env=_env()))
        gcs = subprocess.run(
            [sys.executable, "-m", "ground.cli", "--master", f"udpin:127.0.0.1:{port}",
             "--timeout", "10", "run", "--exp", str(exp), "--controller", controller, "--json",
             "--catalog", str(workdir / "runs.sqlite")],
            capture_output=True, env=_env(), timeout=RUN_TIMEOUT_S, check=False)
        row.update(_gcs_outcome(gcs))
    except subprocess.TimeoutExpired:
        row.update(completed=False, reason=f"no result within {RUN_TIMEOUT_S:.0f} s")
    finally:
        for proc in reversed(procs):
            _stop(proc)
        if isinstance(hub_pid, int):
            with contextlib.suppress(ProcessLookupError):
                os.kill(hub_pid, signal.SIGKILL)
    row["wall_s"] = round(time.monotonic() - began, 1)
    row.update(_onboard_figures(workdir / "logs", truth, workdir / "onboard.stderr",
                                "mono_s" if clock == "realtime" else "t_s"))
    return row


def _gcs_outcome(gcs: subprocess.CompletedProcess[bytes]) -> dict[str, Any]:
    stderr = gcs.stderr.decode(errors="replace")
    try:
        report = json.loads(gcs.stdout)
    except ValueError:
        report = {}
    texts = [str(t) for t in report.get("vehicle_warnings", [])]
    complete = gcs.returncode == 0 and bool(report.get("telemetry", {}).get("complete", False))
    reason = report.get("ended_early")
    if not report:
        reason = (stderr.strip().splitlines() or ["no report"])[-1]
    disarms = sum("disarming" in t for t in texts)
    return {
        "ok": complete and disarms == 0,
        "completed": complete,
        "reason": reason,
        "failsafe_disarms": disarms,
        "prearm_refused": "PreArm" in stderr and "arm refused" in stderr,
        "warnings": texts[:8],
    }


def _onboard_figures(log_dir: Path, truth_path: Path, stderr: Path,
                     clock_column: str = "mono_s") -> dict[str, Any]:
    logs = sorted(log_dir.glob("*.splog"))
    out: dict[str, Any] = {"late_frames": None, "encoder_frames": None, "period_p99_us": None,
                           "period_max_us": None, "error": None}
    if not logs:
        return out
    try:
        log = LogReader(logs[0]).read()
    except Exception as exc:  # noqa: BLE001 - a torn log is reported, not raised
        out["error"] = f"onboard log unreadable: {exc}"
        return out
    if "late_frames" in log:
        out["late_frames"] = int(log["late_frames"][-1])
        out["encoder_frames"] = int(log["enc_frames"][-1])
    stats = _loop_stats(stderr)
    out["loop"] = stats
    if "mono_s" in log:
        periods = np.diff(log["mono_s"]) * 1e6  # over the whole run (a dropped block: a gap)
        periods = periods[periods > 0]
        if periods.size:
            out["period_p99_us"] = round(float(np.percentile(periods, 99)), 1)
            out["period_max_us"] = stats.get("period_max_us", round(float(periods.max()), 1))
        with contextlib.suppress(Exception):
            truth = LogReader(truth_path).read()
            if clock_column in truth:
                out["error"] = estimate_error(log, truth, clock_column)
    return out


def _loop_stats(stderr: Path) -> dict[str, Any]:
    """The onboard service's ``loop stats {...}`` line (written at shutdown), or {}."""
    with contextlib.suppress(OSError):
        for line in reversed(stderr.read_text(errors="replace").splitlines()):
            if "loop stats " in line:
                with contextlib.suppress(ValueError):
                    return dict(json.loads(line.split("loop stats ", 1)[1]))
    return {}


def estimate_error(log: dict[str, np.ndarray], truth: dict[str, np.ndarray],
                   clock_column: str = "mono_s") -> dict[str, Any]:
    """RMS and max of the onboard estimate minus the truth while armed, the truth taken at the
    ticks' times: wall times in real time (both logs stamp ``time.monotonic``, one clock for
    every process), vehicle time ``t_s`` in lockstep (the simulator's time)."""
    armed = log["armed"] > 0.5
    t = log[clock_column][armed]
    if t.size == 0:
        return {}
    errors = {}
    for name in ("x_m", "xd_m_s", "phi_rad"):
        err = log[name][armed] - np.interp(t, truth[clock_column], truth[name])
        err = err[np.isfinite(err)]
        errors[name] = {"rms": round(float(np.sqrt(np.mean(err ** 2))), 4),
                        "max": round(float(np.max(np.abs(err))), 4)} if err.size else None
    return errors


def check(runs: list[tuple[int, str]], hog: bool, seed0: int = 1,
          sched: str = "robot", keep: Path | None = None,
          clock: str = "realtime") -> dict[str, Any]:
    """Fly ``runs`` one after the other; the whole report (``keep``: leave the runs' files
    there instead of in a temporary directory)."""
    rows = []
    where = (contextlib.nullcontext(str(keep)) if keep is not None
             else tempfile.TemporaryDirectory(prefix="spherepilot-rt-"))
    with where as tmp, cpu_hog() if hog else contextlib.nullcontext():
        for i, (exp, controller) in enumerate(runs):
            row = fly(Path(tmp) / f"run{i}", exp, controller, seed0 + i, sched=sched,
                      clock=clock)
            row["load_1min"] = round(os.getloadavg()[0], 2)
            print(_line(row), file=sys.stderr, flush=True)
            rows.append(row)
    done = sum(r["ok"] for r in rows)
    return {"hog": hog, "sched": sched, "runs": rows, "ok": done, "total": len(rows),
            "cpus": os.cpu_count(), "load_1min_end": round(os.getloadavg()[0], 2)}


BENCH_RUNS = ((1, "fai-hsmc"), (2, "hsmc"))


def bench() -> dict[str, Any]:
    """``make bench``'s real-time full stack: two paper runs as :func:`check` flies them (the
    readers active in the loop thread); runs completed, late frames per 1000 encoder frames,
    the onboard loop's period p99 (onboard log, whole run) and max (the loop's own timer)."""
    report = check(list(BENCH_RUNS), hog=False)
    rows = report["runs"]
    frames = sum(r.get("encoder_frames") or 0 for r in rows)
    late = sum(r.get("late_frames") or 0 for r in rows)
    p99 = [r["period_p99_us"] for r in rows if r.get("period_p99_us") is not None]
    pmax = [r["period_max_us"] for r in rows if r.get("period_max_us") is not None]
    return {"realtime_runs_completed": f"{report['ok']}/{report['total']}",
            "realtime_late_per_1000": round(1000.0 * late / frames, 2) if frames else None,
            "realtime_period_p99_us": max(p99) if p99 else None,
            "realtime_period_max_us": max(pmax) if pmax else None}


def _line(row: dict[str, Any]) -> str:
    err = row.get("error") or {}
    ex = (err.get("x_m") or {}) if isinstance(err, dict) else {}
    return (f"exp {row['exp']} {row['controller']:8s} seed {row['seed']}: "
            f"{'ok' if row['ok'] else 'NOT ok'} (completed {row['completed']}); failsafe disarms "
            f"{row.get('failsafe_disarms')}; late {row.get('late_frames')}/"
            f"{row.get('encoder_frames')}; period p99/max {row.get('period_p99_us')}/"
            f"{row.get('period_max_us')} us; x err rms/max {ex.get('rms')}/{ex.get('max')} m; "
            f"load {row.get('load_1min')}" + ("" if row["ok"] else f"; {row['reason']}"))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="realtime-check", description=__doc__.splitlines()[0])
    parser.add_argument("--hog", action="store_true", help="a busy loop of one core beside")
    parser.add_argument("--runs", nargs="*", metavar="EXP:CTL",
                        help="runs to fly (default: experiments 1-3 x the four controllers)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the first run")
    parser.add_argument("--json", metavar="FILE", help="write the report there too")
    parser.add_argument("--clock", choices=("realtime", "lockstep"), default="realtime",
                        help="the simulator's clock (lockstep: the same runs for comparison)")
    parser.add_argument("--keep", metavar="DIR", type=Path,
                        help="keep every run's logs under DIR")
    parser.add_argument("--sched", choices=("robot", "normal"), default="robot",
                        help="robot: onboard as deployed (SCHED_FIFO) and the simulator "
                             "standing in for hardware (SCHED_FIFO 40); normal: neither")
    args = parser.parse_args(argv)
    signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(143))  # clean up on the way
    runs = [(e, c) for c in CONTROLLERS for e in EXPERIMENTS]
    if args.runs:
        try:
            runs = [(int(r.split(":")[0]), r.split(":")[1]) for r in args.runs]
        except (IndexError, ValueError):
            parser.error("--runs takes EXP:CONTROLLER items, e.g. 1:fai-hsmc")
    report = check(runs, args.hog, args.seed, args.sched, args.keep, args.clock)
    text = json.dumps(report, indent=1)
    if args.json:
        Path(args.json).write_text(text + "\n")
    print(text)
    print(f"{report['ok']} of {report['total']} runs completed without a disarm"
          f"{' with a CPU hog' if args.hog else ''} (load {report['load_1min_end']})",
          file=sys.stderr)
    return 0 if report["ok"] == report["total"] else 1


if __name__ == "__main__":
    sys.exit(main())
