"""``spherepilot-sim``: the simulator and the desk experiments (docs/interfaces.md).

Exit status: 0 success (no convergence is a result, not a failure), 1 the operation failed,
2 bad usage or bad input (one line on stderr).
"""

from __future__ import annotations

import argparse
import json
import sys
import typing
from collections.abc import Iterator, Sequence
from importlib.metadata import version
from typing import cast

from onboard.support.closed_pipe import run_quietly_on_closed_pipe
from sim_bridge.service.serve import add_serve_parser
from sim_bridge.studies.cli import add_study_parsers
from sim_bridge.tuning.cli import add_tune_parser


class _ControllerNames:
    """``choices`` for --controller that imports the controller registry only when argparse
    actually checks or lists them (it pulls in scipy: 1.4 s that ``serve`` does not need)."""

    def _names(self) -> tuple[str, ...]:
        from onboard.control.registry import CONTROLLER_NAMES

        return CONTROLLER_NAMES

    def __contains__(self, item: object) -> bool:
        return item in self._names()

    def __iter__(self) -> Iterator[str]:
        return iter(self._names())


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (docs/interfaces.md):
    ``spherepilot-sim: error: ...``, exit 2."""

    def error(self, message: str) -> typing.NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


class UsageError(Exception):
    """Bad input: reported as one line, exit status 2."""


def _parse_setting(controller: str, text: str) -> tuple[str, object]:
    """``--set NAME=VALUE`` as ``(name, value of the field's type)``; the value is checked (range
    of its onboard parameter) when the controller is built."""
    from onboard.control.setting_check import setting_from_text

    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise UsageError(f"--set expects NAME=VALUE, got {text!r}")
    return key, setting_from_text(controller, key, raw)


def _experiment(args: argparse.Namespace) -> int:
    from onboard.control.gains_file import load_gains_file
    from onboard.control.registry import make_controller
    from paper.indicator_table import format_table
    from paper.indicators import Band
    from paper.plots import plot_traces
    from paper.tables import paper_results
    from sim_bridge.desk.experiment import DeskSetup, run_experiment

    preset, settings = args.preset or "default", {}
    controller_name = args.controller
    if args.gains:
        if args.preset:
            raise UsageError("give either --preset or --gains, not both")
        gains = load_gains_file(args.gains)
        if gains.controller != controller_name:
            raise UsageError(
                f"gains file {args.gains} is for {gains.controller}, not {controller_name}"
            )
        preset, settings = gains.preset, dict(gains.settings)
    if args.fractional:
        if controller_name != "fai-hsmc":
            raise UsageError("--fractional applies to the fai-hsmc controller only")
        settings["fractional"] = args.fractional
    settings.update(_parse_setting(controller_name, item) for item in args.set)
    controller = make_controller(
        controller_name, preset=preset, settings=settings, gravity_factor=args.gravity_factor
    )
    setup = DeskSetup(
        experiment=args.exp,
        course=args.course,
        rate_hz=args.rate_hz,
        band=Band(args.eps_x, args.hold),
        sensors=args.sensors,
        seed=args.seed,
    )
    run = run_experiment(controller, setup)
    report = dict(run.report)
    report["preset"] = args.gains or preset
    report["variant"] = settings  # what --gains, --fractional and --set changed from the preset
    report["seed"] = args.seed
    if args.plot:
        arrivals = cast(dict[str, float | None], run.report.get("feature_reached_s", {}))
        reached = [t for t in arrivals.values() if t is not None]
        title = f"Experiment {args.exp}, {controller_name} ({report['preset']}), {args.course}"
        plot_traces({controller_name: run.trace}, args.plot, title=title, features_s=reached)
        report["plot"] = str(args.plot)
    if args.json:
        print(json.dumps(report))
    else:
        print(format_table([report], paper=paper_results()))
        if run.lost:
            print(f"robot LOST at t = {run.trace.t_s[-1]:.2f} s (pendulum over 150 deg)")
        if args.plot:
            print(f"plot written to {args.plot}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="spherepilot-sim", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version",
                        version=f"%(prog)s {version('spherepilot')}")
    sub = parser.add_subparsers(dest="command", required=True)
    exp = sub.add_parser("experiment", help="run one of the paper's experiments in-process")
    exp.add_argument("--exp", type=int, choices=(1, 2, 3), default=1)
    exp.add_argument("--controller", choices=_ControllerNames(), default="fai-hsmc",
                     metavar="NAME", help="one of %(choices)s (default %(default)s)")
    exp.add_argument("--json", action="store_true", help="print the indicator JSON only")
    exp.add_argument(
        "--seed", type=int, default=0,
        help="seed of the emulated sensors' noise (noisy sensing; the plant is deterministic)",
    )
    exp.add_argument("--preset", help="built-in gains (e.g. default, paper, paper-printed)")
    exp.add_argument("--gains", help="a gains TOML file (as written by 'tune')")
    exp.add_argument("--fractional", choices=("cfe", "oustaloup", "gl"))
    exp.add_argument("--gravity-factor", type=float, choices=(1.0, 2.0))
    exp.add_argument("--course", choices=("paper", "flat"), default="paper")
    exp.add_argument(
        "--sensors", choices=("ideal", "noisy"), default="ideal",
        help="ideal: the controller sees the true state; noisy: emulated drives, IMU and RTK "
             "through the onboard Kalman filter",
    )
    exp.add_argument("--plot", metavar="FILE.png")
    exp.add_argument("--rate-hz", type=float, default=500.0, help="control rate (default 500)")
    exp.add_argument("--eps-x", type=float, default=0.05, help="convergence band (m)")
    exp.add_argument("--hold", type=float, default=1.0, help="convergence hold time (s)")
    exp.add_argument(
        "--set", action="append", default=[], metavar="NAME=VALUE",
        help="override one gain or variant field (repeatable), e.g. --set k1=0.8; checked "
             "against the range of its onboard parameter",
    )
    exp.set_defaults(handler=_experiment)
    add_serve_parser(sub)
    add_tune_parser(sub, _ControllerNames())
    add_study_parsers(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """The program with ``argv`` (default: sys.argv); return the exit status."""
    return run_quietly_on_closed_pipe(lambda: _main(argv))


def _main(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if getattr(args, "rate_hz", 500.0) <= 0:
            raise UsageError("--rate-hz must be positive")
        return int(args.handler(args))
    except (UsageError, ValueError) as exc:  # includes ControllerConfigError, FaultConfigError
        print(f"spherepilot-sim: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("spherepilot-sim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
