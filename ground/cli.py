"""``spherepilot-gcs``: the ground-station command line (docs/interfaces.md).

It speaks only MAVLink to the vehicle (it never imports ``onboard``) and works with any
MAVLink 2 vehicle for the generic parts. Each subcommand is one ``_add_<name>(sub)`` function
that sets ``handler`` (a function of the parsed arguments returning the exit status); add a new
subcommand (``run``, ``logs``, ``demo``) the same way and register it in :func:`build_parser`.
Vehicle handlers open the link with :func:`ground.commands.common.vehicle_link`.

Exit status: 0 success, 1 the operation failed (refused, no answer, no vehicle), 2 bad usage or
bad input (one line on stderr, never a traceback).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from importlib.metadata import PackageNotFoundError, version
from typing import NoReturn

from ground.closed_pipe import run_quietly_on_closed_pipe
from ground.commands import demo as demo_command
from ground.commands import fullstack_mc, keygen
from ground.commands import logs as cli_logs
from ground.commands import params as cli_params
from ground.commands import run as run_command
from ground.commands.common import (
    PROG,
    add_catalog_option,
    add_json,
    add_link_options,
    emit,
    vehicle_link,
)
from ground.errors import EXIT_USAGE, GcsError, InputError
from ground.experiment.procedure import CONTROLLERS
from ground.experiment.profile import Profile, ProfileError, load_profile
from ground.mavlink import commands
from ground.web.command import add_web, add_web_options

EXIT_OK = 0
WATCH_PERIOD_S = 1.0
_CLEAR = "\033[H\033[2J"


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2) instead of usage + message."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see --help)\n")


def _version() -> str:
    try:
        return version("spherepilot")
    except PackageNotFoundError:
        return "unknown"


def _subcommand(sub: argparse._SubParsersAction[_Parser], name: str, help_text: str,
                description: str) -> _Parser:
    p = sub.add_parser(name, help=help_text, description=description)
    add_link_options(p, top=False)
    add_json(p)
    return p


# --- status ----------------------------------------------------------------------------------
def _add_status(sub: argparse._SubParsersAction[_Parser]) -> None:
    p = _subcommand(sub, "status", "mode, armed, position, pendulum, GPS, battery, sensors",
                    "Listen to the vehicle's telemetry and report its state; --watch keeps "
                    "refreshing until Ctrl-C.")
    p.add_argument("--watch", action="store_true", help="refresh every second until Ctrl-C")
    p.set_defaults(handler=_status)


def _status(args: argparse.Namespace) -> int:
    from ground.mavlink.status import TelemetryCache, collect, current_status, format_status

    if args.watch and args.json:
        raise InputError("--watch and --json do not combine (--json prints one document)")
    with vehicle_link(args) as link:
        cache = TelemetryCache(link)
        link.add_listener(cache)
        collect(link, cache)
        if not args.watch:
            doc = current_status(link, cache)
            emit(args, doc, format_status(doc))
            return EXIT_OK
        clear = _CLEAR if sys.stdout.isatty() else "\n"
        try:
            while True:
                doc = current_status(link, cache)
                print(clear + format_status(doc), flush=True)
                link.pump(WATCH_PERIOD_S)
        except KeyboardInterrupt:
            return EXIT_OK  # Ctrl-C is how --watch ends


# --- arm / disarm ----------------------------------------------------------------------------
def _add_arm(sub: argparse._SubParsersAction[_Parser]) -> None:
    p = _subcommand(sub, "arm", "arm the vehicle",
                    "Arm; a refusal prints the vehicle's reason (PreArm: ...) and exits 1.")
    p.add_argument("--force", action="store_true", help="skip the vehicle's pre-arm checks")
    p.set_defaults(handler=_arm, arm=True)


def _add_disarm(sub: argparse._SubParsersAction[_Parser]) -> None:
    p = _subcommand(sub, "disarm", "disarm the vehicle", "Disarm the vehicle.")
    p.add_argument("--force", action="store_true", help="disarm even where the vehicle refuses")
    p.set_defaults(handler=_arm, arm=False)


def _arm(args: argparse.Namespace) -> int:
    with vehicle_link(args) as link:
        action = commands.arm if args.arm else commands.disarm
        reply = action(link, force=args.force)
        word = "armed" if args.arm else "disarmed"
        emit(args, {"command": "arm" if args.arm else "disarm", "result": reply.result_name,
                    "armed": args.arm, "force": args.force, "attempts": reply.attempts},
             f"{word}{' (forced)' if args.force else ''}")
    return EXIT_OK


# --- mode / speed / stop ---------------------------------------------------------------------
def _mode_arg(text: str) -> commands.ModeRequest:
    try:
        return commands.ModeRequest.parse(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _add_mode(sub: argparse._SubParsersAction[_Parser]) -> None:
    p = _subcommand(sub, "mode", "change the flight mode",
                    "Change the mode: HOLD, GUIDED, AUTO (SpherePilot), any mode name pymavlink "
                    "knows for the vehicle's type, or a custom_mode number.")
    p.add_argument("mode", type=_mode_arg, metavar="{HOLD,GUIDED,AUTO,N}")
    p.set_defaults(handler=_mode)


def _mode(args: argparse.Namespace) -> int:
    with vehicle_link(args) as link:
        reply, number, label = commands.set_mode(link, args.mode)
        emit(args, {"command": "mode", "mode": label, "custom_mode": number,
                    "result": reply.result_name}, f"mode {label} ({number})")
    return EXIT_OK


def _speed_arg(text: str) -> float:
    try:
        return commands.parse_speed(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _add_speed(sub: argparse._SubParsersAction[_Parser]) -> None:
    p = _subcommand(sub, "speed", "set the target speed (m/s)",
                    "MAV_CMD_DO_CHANGE_SPEED: the ground speed to drive at in GUIDED (the "
                    "vehicle refuses speeds beyond its SPD_MAX).")
    p.add_argument("speed", type=_speed_arg, metavar="M_PER_S")
    p.set_defaults(handler=_speed)


def _speed(args: argparse.Namespace) -> int:
    with vehicle_link(args) as link:
        reply = commands.change_speed(link, args.speed)
        emit(args, {"command": "speed", "speed_m_s": args.speed, "result": reply.result_name},
             f"speed {args.speed:g} m/s")
    return EXIT_OK


def _add_stop(sub: argparse._SubParsersAction[_Parser]) -> None:
    p = _subcommand(sub, "stop", "HOLD, then speed 0",
                    "Switch to HOLD at once, then set the target speed to 0 so that a later "
                    "GUIDED does not resume the old speed.")
    p.set_defaults(handler=_stop)


def _stop(args: argparse.Namespace) -> int:
    with vehicle_link(args) as link:
        commands.stop(link)
        emit(args, {"command": "stop", "mode": "HOLD", "speed_m_s": 0.0}, "stopped: HOLD, speed 0")
    return EXIT_OK


# --- params ----------------------------------------------------------------------------------
def _add_params(sub: argparse._SubParsersAction[_Parser]) -> None:
    p = sub.add_parser("params", help="list, get, set, save, load, diff parameters",
                       description="The vehicle's parameters (MAVLink parameter protocol). "
                       "Files use MAVProxy's 'NAME VALUE' layout.")
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True,
                               parser_class=_Parser)
    lst = _subcommand(actions, "list", "every parameter (optionally matching a pattern)",
                      "Fetch every parameter and print those matching PATTERN (MAVProxy's "
                      "'param show FS_*'), case-insensitive.")
    lst.add_argument("pattern", nargs="?", metavar="PATTERN", default=None,
                     help="shell pattern, e.g. 'FS_*' (quote it from the shell)")
    lst.add_argument("--pattern", dest="pattern_option", metavar="GLOB", default=None,
                     help="the same pattern as an option")
    lst.set_defaults(handler=cli_params.list_params)
    get = _subcommand(actions, "get", "one parameter's value", "Read one parameter.")
    get.add_argument("name", type=cli_params.name_arg, metavar="NAME")
    get.set_defaults(handler=cli_params.get_param)
    put = _subcommand(actions, "set", "set one parameter",
                      "Set one parameter; a refusal prints the vehicle's reason and exits 1.")
    put.add_argument("name", type=cli_params.name_arg, metavar="NAME")
    put.add_argument("value", type=cli_params.value_arg, metavar="VALUE")
    put.set_defaults(handler=cli_params.set_param)
    for name, help_text, handler in (
        ("save", "write every parameter to FILE (MAVProxy format)", cli_params.save_params),
        ("load", "set every parameter in FILE; report refused/unknown ones",
         cli_params.load_params),
        ("diff", "compare FILE with the vehicle", cli_params.diff_params),
    ):
        q = _subcommand(actions, name, help_text, help_text[0].upper() + help_text[1:] + ".")
        q.add_argument("file", metavar="FILE")
        q.set_defaults(handler=handler)


# --- run / logs / demo -----------------------------------------------------------------------
def _profile_arg(text: str) -> Profile:
    try:
        return load_profile(text)
    except ProfileError as exc:
        raise argparse.ArgumentTypeError(exc.message) from None


def _experiment_args(p: _Parser, *, default_exp: int | None) -> None:
    """``--exp`` or ``--profile`` (one of them required when there is no default experiment)."""
    what = p.add_mutually_exclusive_group(required=default_exp is None)
    default = "" if default_exp is None else f"; default {default_exp}"
    what.add_argument("--exp", type=int, choices=(1, 2, 3), default=default_exp,
                      help="the paper's experiment: 1 (3.0 m/s), 2 (3.5 m/s), 3 (4.0 m/s)"
                           + default)
    what.add_argument("--profile", type=_profile_arg, metavar="FILE", default=None,
                      help="a speed-profile TOML file instead: name = \"...\" and "
                           "[[segment]] tables of speed_m_s with duration_s or distance_m")
    p.add_argument("--controller", choices=tuple(CONTROLLERS), default=None,
                   help="set CTL_TYPE first (default: keep the vehicle's controller)")
    add_catalog_option(p)


def _add_run(sub: argparse._SubParsersAction[_Parser]) -> None:
    p = _subcommand(sub, "run", "run one of the paper's experiments or a profile, log, report",
                    "Upload the experiment's (or --profile FILE's) speed profile, arm, AUTO, "
                    "wait for the end, HOLD, disarm; log a tlog of both directions into the run "
                    "catalog and print the indicators from telemetry (an experiment's beside "
                    "the paper's; a profile's per segment) with progress on stderr.")
    _experiment_args(p, default_exp=None)
    p.add_argument("--course", choices=("paper", "flat"), default="paper",
                   help="the course the vehicle drives on (serve --course): its features D1-D3 "
                        "are reported and plotted, a flat course has none (default paper)")
    p.set_defaults(handler=run_command.run_handler)


def _add_logs(sub: argparse._SubParsersAction[_Parser]) -> None:
    p = sub.add_parser("logs", help="the run catalog: list, show, report, export, plot, compare",
                       description="Runs recorded by `run` and `demo` and their tlogs.")
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True,
                               parser_class=_Parser)
    cli_logs.add_logs_actions(actions, _subcommand)


def _seed_arg(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"a seed is >= 0, got {value}")
    return value


def _add_demo(sub: argparse._SubParsersAction[_Parser]) -> None:
    p = _subcommand(sub, "demo", "simulator + onboard service here, then `run` through them",
                    "Start spherepilot-sim serve and the onboard service as processes on this "
                    "machine, run the experiment (or --profile FILE) through the whole stack "
                    "(CAN, serial, MAVLink), plot it, leave the run in the catalog, stop "
                    "everything. The simulator's truth log gives the indicators of the true "
                    "state beside telemetry's, the estimation error and a lost robot "
                    "(pendulum past 150 deg) that telemetry cannot see.")
    _experiment_args(p, default_exp=1)
    clock = p.add_mutually_exclusive_group()
    clock.add_argument("--lockstep", dest="realtime", action="store_false", default=False,
                       help="the simulator steps with the controller (default)")
    clock.add_argument("--realtime", dest="realtime", action="store_true",
                       help="the simulator runs on the wall clock")
    p.add_argument("--seed", type=_seed_arg, default=0,
                   help="the simulator's sensor-noise seed (default 0; the desk experiment's "
                        "--sensors noisy --seed N replays the same sensors in-process)")
    p.add_argument("--gains", metavar="FILE", default=None,
                   help="set the controller's gains first: a TOML gains file (e.g. "
                        "docs/gains/pid.toml, converted by spherepilot-sim tune --convert) or "
                        "a .parm file (default: the vehicle's parameters)")
    p.add_argument("--web", action="store_true",
                   help="instead of one run: keep the stack up and serve the browser ground "
                        "station on it (lockstep at real time) until Ctrl-C")
    add_web_options(p)
    p.set_defaults(handler=demo_command.demo_handler)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = _Parser(prog=PROG, description="SpherePilot ground station over MAVLink 2: "
                     "status, arm, mode, speed, stop, params, run, logs, demo, fullstack-mc, "
                     "keygen, web")
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    add_link_options(parser, top=True)
    add_json(parser, top=True)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True,
                                parser_class=_Parser)
    _add_status(sub)
    _add_arm(sub)
    _add_disarm(sub)
    _add_mode(sub)
    _add_speed(sub)
    _add_stop(sub)
    _add_params(sub)
    _add_run(sub)
    _add_logs(sub)
    _add_demo(sub)
    fullstack_mc.add_fullstack_mc(sub, _subcommand)
    keygen.add_keygen(sub, add_json)
    add_web(sub, _subcommand)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``spherepilot-gcs`` with ``argv`` (default: sys.argv); return the exit status."""
    return run_quietly_on_closed_pipe(lambda: _main(argv))


def _main(argv: Sequence[str] | None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help, --version, or a usage error already printed
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    try:
        return int(args.handler(args))
    except GcsError as exc:
        print(f"{PROG}: {exc.message}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
