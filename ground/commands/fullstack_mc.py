"""``spherepilot-gcs fullstack-mc``: the full-stack Monte Carlo (issue 12, point 5).

Every (experiment, controller, seed) is one ``spherepilot-gcs demo --json`` run, started as a
PROCESS (simulator, onboard service and ground station each a process, lockstep, paper course),
with the controller's tuned gains ``GAINS_DIR/<controller>.toml`` where present. Each row says
whether the robot was lost (from the simulator's truth), whether it converged (telemetry and
truth), the main indicators from both and the estimation error; the summary counts lost and
converged runs and gives the worst estimation errors. All runs go into one catalog under
``--out`` (``runs.sqlite``, with each run's tlog, truth and onboard logs), the document into
``--out/report.json``, each demo's stderr into ``--out/stderr/``.

Exit status: 0 when every run ran and no robot was lost, 1 otherwise (a lost robot or a run
that did not produce a report), 2 for bad usage.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from ground.commands.common import emit, finite, say
from ground.errors import InputError
from ground.experiment.procedure import CONTROLLERS

RUN_TIMEOUT_S = 400.0
_ERR_KEYS = ("x_rms_m", "x_max_m", "xd_rms_m_s", "xd_max_m_s", "phi_rms_rad", "phi_max_rad")
_IND_KEYS = (("stage1", "t_r_s"), ("stage1", "ex_rmse_m"), ("stage1", "ephi_rmse_rad"),
             ("stage2", "ex_rmse_m"), ("stage2", "ephi_max_rad"))


def add_fullstack_mc(sub: Any, subcommand: Any) -> None:
    """Register the subcommand (``subcommand`` is ``cli._subcommand``)."""
    p = subcommand(sub, "fullstack-mc", "the full-stack Monte Carlo with the simulator's truth",
                   "Run `demo` (simulator, onboard service, ground station as processes) for "
                   "every experiment x controller x seed with the tuned gains; report per run "
                   "lost (truth), converged, indicators from truth and telemetry, estimation "
                   "error, and a summary. Exit 1 if any robot was lost.")
    p.add_argument("--exp", type=int, nargs="+", choices=(1, 2, 3), default=[1, 2, 3],
                   help="experiments (default 1 2 3)")
    p.add_argument("--controllers", nargs="+", choices=tuple(CONTROLLERS),
                   default=list(CONTROLLERS), help="controllers (default all four)")
    p.add_argument("--seeds", type=int, default=3, help="seeds per cell (default 3)")
    p.add_argument("--base-seed", type=int, default=0, help="first seed (default 0)")
    p.add_argument("--gains-dir", default="docs/gains",
                   help="<controller>.toml tuned gains (default docs/gains; a missing file "
                        "keeps the vehicle's default gains)")
    p.add_argument("--jobs", type=int, default=1,
                   help="demos at once (default 1; each needs about one core)")
    p.add_argument("--out", default="fullstack-mc", metavar="DIR",
                   help="catalog, report.json and the demos' stderr (default fullstack-mc)")
    p.set_defaults(handler=fullstack_mc_handler)


def _pick(report: dict[str, Any] | None, path: tuple[str, ...]) -> Any:
    node: Any = report
    for key in path:
        node = node.get(key) if isinstance(node, dict) else None
    return node


def _row(exp: int, controller: str, seed: int, gains: str | None, rc: int,
         report: dict[str, Any] | None, wall_s: float, stderr: Path) -> dict[str, Any]:
    truth = (report or {}).get("truth")
    err = (report or {}).get("estimation_error") or {}
    row: dict[str, Any] = {
        "experiment": exp, "controller": controller, "seed": seed, "gains": gains,
        "exit_status": rc, "ran": report is not None and truth is not None,
        "lost": None if truth is None else bool(truth.get("lost")),
        "lost_at_s": None if truth is None else truth.get("lost_at_s"),
        "lost_phase": None if truth is None else truth.get("lost_phase"),
        "converged": _pick(report, ("converged",)),
        "converged_truth": _pick(truth, ("converged",)),
        "ended_early": (report or {}).get("ended_early"),
        "telemetry": {"/".join(k): _pick(report, k) for k in _IND_KEYS},
        "truth": {"/".join(k): _pick(truth, k) for k in _IND_KEYS},
        "estimation_error": {k: err.get(k) for k in _ERR_KEYS},
        "run_id": (report or {}).get("run_id"), "wall_s": round(wall_s, 1),
        "stderr": str(stderr),
    }
    if report is None:
        lines = stderr.read_text(errors="replace").strip().splitlines() if stderr.is_file() \
            else []
        row["error"] = lines[-1] if lines else f"exit status {rc}, no report"
    return row


def _one(exp: int, controller: str, seed: int, args: argparse.Namespace,
         out: Path) -> dict[str, Any]:
    gains_file = Path(args.gains_dir) / f"{controller}.toml"
    gains = str(gains_file) if gains_file.is_file() else None
    cmd = [sys.executable, "-m", "ground.cli", "demo", "--exp", str(exp), "--controller",
           controller, "--seed", str(seed), "--json", "--catalog", str(out / "runs.sqlite")]
    cmd += [] if gains is None else ["--gains", gains]
    stderr = out / "stderr" / f"exp{exp}-{controller}-seed{seed}.txt"
    began = time.monotonic()
    report: dict[str, Any] | None = None
    with stderr.open("w") as err:
        try:
            done = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=err, text=True,
                                  timeout=RUN_TIMEOUT_S, stdin=subprocess.DEVNULL)
            rc = done.returncode
            try:
                parsed = json.loads(done.stdout) if done.stdout.strip() else None
                report = parsed if isinstance(parsed, dict) else None
            except json.JSONDecodeError:
                report = None
        except subprocess.TimeoutExpired:
            rc = -1
            err.write(f"timed out after {RUN_TIMEOUT_S:g} s\n")
    row = _row(exp, controller, seed, gains, rc, report, time.monotonic() - began, stderr)
    lost = "LOST" if row["lost"] else ("kept" if row["ran"] else "NO REPORT")
    say(f"exp {exp} {controller:8s} seed {seed}: {lost}, converged {row['converged']} "
        f"(truth {row['converged_truth']}), {row['wall_s']:.0f} s")
    return row


def _max(rows: Sequence[dict[str, Any]], key: str) -> float | None:
    values = [r["estimation_error"][key] for r in rows
              if r["estimation_error"].get(key) is not None]
    return max(values) if values else None


def summary(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Counts over ``rows``: runs, ran, lost, converged (telemetry, truth), per controller and
    experiment, and the worst estimation errors."""
    ran = [r for r in rows if r["ran"]]

    def counts(group: Sequence[dict[str, Any]]) -> dict[str, int]:
        ok = [r for r in group if r["ran"]]
        return {"runs": len(group), "ran": len(ok), "lost": sum(bool(r["lost"]) for r in ok),
                "lost_in_experiment": sum(r["lost_phase"] == "experiment" for r in ok),
                "converged": sum(r["converged"] is True for r in ok),
                "converged_truth": sum(r["converged_truth"] is True for r in ok)}

    return {
        **counts(rows),
        "by_controller": {c: counts([r for r in rows if r["controller"] == c])
                          for c in dict.fromkeys(r["controller"] for r in rows)},
        "by_experiment": {str(e): counts([r for r in rows if r["experiment"] == e])
                          for e in dict.fromkeys(r["experiment"] for r in rows)},
        "worst_estimation_error": {k: _max(ran, k) for k in _ERR_KEYS},
        "lost_runs": [f"exp {r['experiment']} {r['controller']} seed {r['seed']} at t = "
                      f"{r['lost_at_s']:.2f} s ({r['lost_phase']})" for r in ran if r["lost"]],
        "failed_runs": [f"exp {r['experiment']} {r['controller']} seed {r['seed']}: "
                        f"{r.get('error', '')}" for r in rows if not r["ran"]],
    }


def _cell(value: Any, fmt: str = ".3g") -> str:
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return format(value, fmt)


def format_mc(doc: dict[str, Any]) -> str:
    """One line per run and the summary."""
    head = (f"{'exp':>3} {'controller':10} {'seed':>4} {'lost':>5} {'conv':>5} {'conv*':>5} "
            f"{'t_r':>6} {'t_r*':>6} {'x err':>7} {'xd err':>7} {'phi err':>8} {'wall':>5}")
    lines = [head]
    for r in doc["runs"]:
        e = r["estimation_error"]
        phi = None if e.get("phi_max_rad") is None else e["phi_max_rad"] * 57.29578
        lines.append(
            f"{r['experiment']:>3} {r['controller']:10} {r['seed']:>4} {_cell(r['lost']):>5} "
            f"{_cell(r['converged']):>5} {_cell(r['converged_truth']):>5} "
            f"{_cell(r['telemetry']['stage1/t_r_s']):>6} {_cell(r['truth']['stage1/t_r_s']):>6} "
            f"{_cell(e.get('x_max_m')):>7} {_cell(e.get('xd_max_m_s')):>7} {_cell(phi):>8} "
            f"{r['wall_s']:>5.0f}")
    s = doc["summary"]
    lines += ["* = from the simulator's truth; errors are max |estimate - truth| (m, m/s, deg)",
              f"{s['ran']}/{s['runs']} runs ran; lost {s['lost']} ({s['lost_in_experiment']} "
              f"during the experiment); converged {s['converged']} "
              f"(telemetry), {s['converged_truth']} (truth); wall {doc['wall_s']:.0f} s"]
    lines += [f"lost: {name}" for name in s["lost_runs"]]
    lines += [f"no report: {name}" for name in s["failed_runs"]]
    return "\n".join(lines)


def fullstack_mc_handler(args: argparse.Namespace) -> int:
    """``spherepilot-gcs fullstack-mc``."""
    if args.seeds < 1 or args.base_seed < 0 or args.jobs < 1:
        raise InputError("--seeds and --jobs must be >= 1 and --base-seed >= 0")
    out = Path(args.out)
    try:
        (out / "stderr").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create {out}: {exc.strerror or exc}") from None
    cells = [(e, c, s) for e in args.exp for c in args.controllers
             for s in range(args.base_seed, args.base_seed + args.seeds)]
    say(f"{len(cells)} full-stack runs, {args.jobs} at a time; results in {out}")
    began = time.monotonic()
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        rows = list(pool.map(lambda cell: _one(cell[0], cell[1], cell[2], args, out), cells))
    doc = {"runs": rows, "summary": summary(rows), "wall_s": round(time.monotonic() - began, 1),
           "catalog": str(out / "runs.sqlite"), "gains_dir": args.gains_dir,
           "clock": "lockstep", "course": "paper"}
    tmp = out / f".report.json.{os.getpid()}"
    tmp.write_text(json.dumps(finite(doc), indent=1) + "\n")
    tmp.replace(out / "report.json")
    emit(args, finite(doc), format_mc(doc) + f"\nreport {out / 'report.json'}")
    s = doc["summary"]
    return 0 if s["lost"] == 0 and s["ran"] == s["runs"] else 1
