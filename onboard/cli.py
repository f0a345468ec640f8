"""``spherepilot-onboard``: the onboard autopilot service and its hardware tools.

Subcommands (docs/interfaces.md): ``probe`` (the bring-up tool) and ``run`` (the autopilot). Each
subcommand is one ``_add_<name>(subparsers)`` function that sets ``handler``; the device options
shared by every subcommand that opens hardware are added by :func:`add_device_options` and
resolved by :func:`load_devices`.

Exit status: 0 success, 1 the operation failed, 2 bad usage or bad configuration (one line on
stderr, never a traceback).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from importlib.metadata import version
from typing import NoReturn

from onboard.setup.devices import DeviceConfig
from onboard.support.closed_pipe import run_quietly_on_closed_pipe
from onboard.support.errors import ConfigError, SpherePilotError

PROG = "spherepilot-onboard"
EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2
DEFAULT_PROBE_S = 2.0
MAX_PROBE_S = 3600.0


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2) instead of usage + message."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see --help)\n")


def add_device_options(parser: argparse.ArgumentParser) -> None:
    """``--config FILE`` and ``--sim-endpoints FILE`` (the latter replaces [devices])."""
    parser.add_argument("--config", metavar="FILE",
                        help="TOML configuration file; its [devices] table says what to open")
    parser.add_argument("--sim-endpoints", metavar="FILE",
                        help="endpoints JSON written by 'spherepilot-sim serve' (replaces the "
                             "[devices] table of --config)")


def load_devices(args: argparse.Namespace) -> DeviceConfig:
    """The devices of ``--sim-endpoints`` if given, else of ``--config``; ConfigError if
    neither is given or the file is bad."""
    if args.sim_endpoints:
        return DeviceConfig.from_sim_endpoints(args.sim_endpoints)
    if args.config:
        return DeviceConfig.from_toml(args.config)
    raise ConfigError("no devices: give --config FILE (with a [devices] table) or "
                      "--sim-endpoints FILE")


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and 0.0 < value <= MAX_PROBE_S):
        raise argparse.ArgumentTypeError(f"must be in (0, {MAX_PROBE_S:g}] s, not {text}")
    return value


def _add_probe(sub: argparse._SubParsersAction[_Parser]) -> None:
    p = sub.add_parser("probe", help="open every device, listen, report what answers",
                       description="Open every configured device, ask the drives for their "
                       "bus voltage, listen for S seconds and report per device: found or "
                       "not, message rates, errors, last values.")
    add_device_options(p)
    p.add_argument("--seconds", type=_seconds, default=DEFAULT_PROBE_S, metavar="S",
                   help=f"how long to listen (default {DEFAULT_PROBE_S:g})")
    p.add_argument("--json", action="store_true", help="print one JSON document on stdout")
    p.set_defaults(handler=_probe)


def _probe(args: argparse.Namespace) -> int:
    from onboard.setup.probe import format_report, run_probe  # imports python-can and pyserial

    devices = load_devices(args)
    print(f"{PROG} probe: listening {args.seconds:g} s ...", file=sys.stderr)
    report = run_probe(devices, args.seconds)
    if args.json:
        print(json.dumps(report, allow_nan=False))
    else:
        print(format_report(report))
    if report["missing"]:
        print(f"{PROG} probe: not found: {', '.join(report['missing'])}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def _add_run(sub: argparse._SubParsersAction[_Parser]) -> None:
    p = sub.add_parser("run", help="run the autopilot",
                       description="Run the autopilot: devices, estimator, controller, modes, "
                       "safety, MAVLink endpoint and onboard log, until SIGINT/SIGTERM.")
    add_device_options(p)
    p.add_argument("--mavlink", action="append", metavar="URL",
                   help="MAVLink endpoint (pymavlink URL, repeatable); replaces the configured "
                        "ones (default udpout:127.0.0.1:14550)")
    p.add_argument("--signing-key", metavar="FILE",
                   help="MAVLink 2 signing key (32 raw bytes, 'spherepilot-gcs keygen FILE'): "
                        "sign everything sent, refuse unsigned, wrongly signed and replayed "
                        "commands, parameter sets, mission uploads and setpoints (overrides "
                        "[signing] key)")
    p.add_argument("--signing-allow-unsigned-read", action="store_true",
                   help="with a key: still let a ground station without it request telemetry "
                        "(SET_MESSAGE_INTERVAL, REQUEST_MESSAGE) and read parameters and the "
                        "mission; anything that changes state stays refused "
                        "([signing] allow_unsigned_read)")
    p.add_argument("--params", metavar="FILE",
                   help="parameter file to load at start and keep up to date (overrides "
                        "[storage] params)")
    p.add_argument("--log-dir", metavar="DIR", help="where the onboard log goes "
                   "(overrides [storage] log_dir)")
    p.add_argument("--log-level", default="INFO",
                   choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    p.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    import dataclasses
    import logging
    from pathlib import Path

    from onboard.mavlink.signing import read_key_file
    from onboard.service import ServiceOptions, run_service
    from onboard.setup.config import VehicleConfig

    logging.basicConfig(level=args.log_level, stream=sys.stderr,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    devices = load_devices(args)
    config = VehicleConfig.from_toml(args.config) if args.config else VehicleConfig()
    changes: dict[str, object] = {}
    if args.mavlink:
        changes["mavlink_urls"] = tuple(args.mavlink)
    if args.params:
        changes["params_path"] = Path(args.params)
    if args.log_dir:
        changes["log_dir"] = Path(args.log_dir)
    if args.signing_allow_unsigned_read:
        changes["signing_allow_unsigned_read"] = True
    config = dataclasses.replace(config, **changes)  # type: ignore[arg-type]
    key = read_key_file(args.signing_key) if args.signing_key else None
    return run_service(ServiceOptions(config, devices, key))


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = _Parser(prog=PROG, description="SpherePilot onboard autopilot and hardware tools")
    parser.add_argument("--version", action="version",
                        version=f"%(prog)s {version('spherepilot')}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True,
                                parser_class=_Parser)
    _add_probe(sub)
    _add_run(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``spherepilot-onboard`` with ``argv`` (default: sys.argv); return the exit status."""
    return run_quietly_on_closed_pipe(lambda: _main(argv))


def _main(argv: Sequence[str] | None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help, or a usage error already printed
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    try:
        return int(args.handler(args))
    except ConfigError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except SpherePilotError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
