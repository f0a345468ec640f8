"""``spherepilot-gcs run``: one of the paper's experiments (or a speed-profile file) through
MAVLink, by ``ground.experiment.procedure.execute_run`` against whatever vehicle ``--master``
reaches, and its report; ``demo`` (``ground.commands.demo``) drives the same run against the
simulator and the onboard service it starts as processes.

``run --profile FILE`` uses a speed-profile file (``ground.experiment.profile``: timed and
distance segments) instead of an experiment; its indicators are per segment and per run
against the vehicle's own reference (``ground.analysis.profile_metrics``).
"""

from __future__ import annotations

import argparse
from typing import Any

from ground.commands.common import emit, finite, link_options, open_catalog, say
from ground.errors import InputError
from ground.experiment.procedure import CONTROLLERS, execute_run
from ground.mavlink.link import Link


def format_report(report: dict[str, Any]) -> str:
    """The human report: a profile's segments, or the indicator table beside the paper's
    (with a ``truth`` column and the estimation error when the report has them)."""
    from ground.analysis.profile_metrics import format_profile_report
    from paper.indicator_table import format_table
    from paper.tables import paper_results

    truth = report.get("truth")
    if report.get("segments") is not None:
        table = format_profile_report(report)
    elif isinstance(truth, dict):
        seen = {k: v for k, v in report.items() if k not in ("lost", "lost_at_s")}
        table = format_table([seen, truth], paper_results(), share_paper=True)
    else:
        table = format_table([report], paper_results())
    if "estimation_error" in report:
        from ground.analysis.truth import format_truth_notes

        table += "\n" + format_truth_notes(report)
    if isinstance(report.get("auto_ended"), dict):  # the vehicle's stated cause
        table += f"\nthe vehicle: {report['auto_ended']['text']}"
    return table


def print_report(args: argparse.Namespace, report: dict[str, Any]) -> None:
    human = format_report(report) + f"\nrun {report.get('run_id')}  tlog {report.get('tlog')}"
    if report.get("plot"):
        human += f"\nplot {report['plot']}"
    emit(args, finite(report), human)


def check_controller(args: argparse.Namespace) -> None:
    if args.controller is not None and args.controller not in CONTROLLERS:
        raise InputError(f"unknown controller {args.controller!r}: "
                         f"choose {', '.join(CONTROLLERS)}")


def run_handler(args: argparse.Namespace) -> int:
    """``spherepilot-gcs run``."""
    check_controller(args)
    with open_catalog(args) as catalog:
        link = Link.connect(link_options(args))
        try:
            report = execute_run(link, catalog, args.exp, args.controller,
                                 profile=getattr(args, "profile", None),
                                 course=getattr(args, "course", "paper"))
        finally:
            link.close()
    print_report(args, report)
    return exit_status(report)


def exit_status(report: dict[str, Any]) -> int:
    """0, or 1 (after the report) when the vehicle cut the experiment short."""
    if report.get("ended_early"):
        say(f"run {report.get('run_id')} failed: {report['ended_early']}")
        return 1
    return 0
