"""``spherepilot-gcs demo``: the simulator and the onboard service as PROCESSES on this machine
(``ground.demo.processes``: ``python -m sim_bridge.cli serve --truth-log`` and ``python -m
onboard run``; never imported), one run through them
(``ground.experiment.procedure.execute_run``), the truth beside telemetry, and everything
stopped in a ``finally``.

After the run the simulator's truth log and the onboard log are read
(``ground.analysis.truth``): the report gains ``truth`` (indicators from the true state),
``estimation_error`` (estimate minus truth), ``lost`` and ``truth_alignment``; both logs are
kept in the run's catalog folder (artifacts ``truth`` and ``onboard-log``). A lost robot makes
the demo fail (exit 1) even when telemetry saw nothing wrong.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from ground.commands.common import link_options, open_catalog, say
from ground.commands.run import check_controller, exit_status, print_report
from ground.demo.processes import DEMO_START_TIMEOUT_S, demo_stack
from ground.errors import GcsError, InputError
from ground.experiment.procedure import CONTROLLER_NAMES, CONTROLLERS, StageError, execute_run
from ground.mavlink.link import Link, LinkOptions
from ground.mavlink.paramfile import read_params
from ground.runlog import RunCatalog, RunLogError

CONVERT_TIMEOUT_S = 120.0


def gains_params(path: Path, controller: str | None, workdir: Path) -> dict[str, float]:
    """The onboard parameters of a gains file: a ``.parm`` as is, a TOML gains file converted
    by ``spherepilot-sim tune --convert`` (a process); InputError if it is unusable or is for
    another controller than ``controller``."""
    if not path.is_file():
        raise InputError(f"gains file {path} not found")
    parm = path
    if path.suffix != ".parm":
        parm = workdir / "gains.parm"
        try:
            done = subprocess.run([sys.executable, "-m", "sim_bridge.cli", "tune", "--convert",
                                   str(path), "--out-parm", str(parm)], capture_output=True,
                                  text=True, timeout=CONVERT_TIMEOUT_S, stdin=subprocess.DEVNULL)
        except subprocess.TimeoutExpired:
            raise StageError(f"converting {path} took over {CONVERT_TIMEOUT_S:g} s") from None
        if done.returncode != 0:
            why = (done.stderr.strip().splitlines() or ["no message"])[-1]
            raise InputError(f"gains file {path}: {why}")
    values = read_params(parm)
    ctl = values.get("CTL_TYPE")
    if ctl is not None and controller is not None and int(ctl) != CONTROLLERS[controller]:
        raise InputError(f"gains file {path} is for {CONTROLLER_NAMES.get(int(ctl), ctl)}, "
                         f"not {controller}")
    return values


def _keep_log(catalog: RunCatalog, run_id: str, src: Path, kind: str) -> Path | None:
    """Move ``src`` into the run's catalog folder and attach it (None if it is missing)."""
    if not src.is_file():
        return None
    dst = catalog.runs_dir / run_id / f"{kind}.splog"
    try:
        shutil.move(str(src), dst)
        catalog.attach(run_id, kind, dst)
    except (OSError, RunLogError) as exc:
        say(f"warning: {kind} not kept in the catalog: {exc}")
        return src
    return dst


def add_truth(report: dict[str, Any], truth_path: Path, onboard_path: Path | None,
              clock: str) -> None:
    """Add ``truth``, ``estimation_error``, ``lost`` and ``truth_alignment`` to an
    experiment's report (InputError for an unusable truth log)."""
    from ground.analysis.telemetry import TelemetryError, build_run
    from ground.analysis.telemetry_log import read_telemetry
    from ground.analysis.truth import TruthError, read_onboard_estimate, read_truth, truth_report

    try:
        truth = read_truth(truth_path)
        estimate = None if onboard_path is None else read_onboard_estimate(onboard_path)
        log = read_telemetry(report["tlog"])
        run = build_run(log, int(report["experiment"]))
        tau = log.named.get("tau_nm")
        extra = truth_report(truth, run, estimate, clock=clock,
                             controller=str(report.get("controller", "")),
                             torque_samples=None if tau is None else tau.in_epoch(
                                 run.start.epoch))
    except (TruthError, TelemetryError) as exc:
        raise InputError(f"truth of run {report.get('run_id')}: {exc}") from None
    report.update(extra)


def add_profile_truth(report: dict[str, Any], truth_path: Path, onboard_path: Path,
                      clock: str) -> None:
    """A profile run's ``lost``, ``estimation_error`` and ``truth_alignment`` (its indicators
    are per segment, against the vehicle's own reference: no ``truth`` column)."""
    from ground.analysis.truth import TruthError, read_onboard_estimate, read_truth, truth_check

    try:
        report.update(truth_check(read_truth(truth_path), read_onboard_estimate(onboard_path),
                                  clock=clock))
    except TruthError as exc:
        raise InputError(f"truth of run {report.get('run_id')}: {exc}") from None


def _onboard_log(log_dir: Path) -> Path | None:
    logs = sorted(log_dir.glob("*.splog"))
    return logs[-1] if logs else None


def demo_handler(args: argparse.Namespace) -> int:
    """``spherepilot-gcs demo``."""
    from ground.analysis.run_traces import plot_traced_run
    from ground.analysis.telemetry import TelemetryError

    check_controller(args)
    if getattr(args, "web", False):
        from ground.web.command import web_demo

        return web_demo(args)
    profile = getattr(args, "profile", None)
    experiment = None if profile is not None else args.exp
    gains = getattr(args, "gains", None)
    began = time.monotonic()
    workdir = Path(tempfile.mkdtemp(prefix="spherepilot-demo-"))
    keep = False
    sim = "realtime" if args.realtime else "lockstep"
    try:
        values = None if gains is None else gains_params(Path(gains), args.controller, workdir)
    except GcsError:
        shutil.rmtree(workdir, ignore_errors=True)
        raise
    try:
        with open_catalog(args) as catalog:
            with demo_stack(workdir, args.realtime, args.seed) as stack:
                base = link_options(args)
                options = LinkOptions(master=stack.master, sysid=base.sysid,
                                      signing_key=base.signing_key,
                                      timeout_s=max(base.timeout_s, DEMO_START_TIMEOUT_S))
                link = Link.connect(options)
                try:
                    report = execute_run(link, catalog, experiment, args.controller,
                                         profile=profile, param_values=values,
                                         course="paper",  # the course serve runs above
                                         extra_parameters={"demo": True, "sim": sim,
                                                           "sim_seed": args.seed,
                                                           "gains": gains})
                finally:
                    link.close()
            run_id = report["run_id"]
            truth = _keep_log(catalog, run_id, stack.truth_log, "truth")
            onboard = _onboard_log(stack.onboard_log_dir)
            onboard = None if onboard is None else _keep_log(catalog, run_id, onboard,
                                                              "onboard-log")
            if truth is None:
                raise StageError(f"the simulator left no truth log ({stack.truth_log})")
            if experiment is not None:
                add_truth(report, truth, onboard, sim)
            elif onboard is not None:
                add_profile_truth(report, truth, onboard, sim)
            catalog.set_indicators(run_id, report)
            tlog = Path(report["tlog"])
            try:
                plot = plot_traced_run(catalog.show(run_id), tlog.with_suffix(".png"))
                catalog.attach(run_id, "plot", plot)
                report["plot"] = str(plot)
            except (TelemetryError, GcsError, RunLogError, OSError, ValueError) as exc:
                say(f"warning: no plot: {exc}")
    except BaseException:
        keep = True  # the process logs explain what went wrong
        say(f"demo process logs kept in {workdir}")
        raise
    finally:
        if not keep:
            shutil.rmtree(workdir, ignore_errors=True)
    report["demo_wall_s"] = round(time.monotonic() - began, 2)
    print_report(args, report)
    if report.get("lost"):
        say(f"run {report.get('run_id')} failed: the robot was LOST (truth: pendulum past 150 "
            f"deg at t = {report.get('lost_at_s'):.2f} s)")
        return 1
    return exit_status(report)
