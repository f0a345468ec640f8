"""What every ``spherepilot-gcs`` subcommand shares: link and catalog options, connecting, output.

Output rule (docs/interfaces.md): with ``--json`` exactly one JSON document on stdout; progress
(``--verbose``) and errors on stderr; errors are one line.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ground.errors import InputError
from ground.mavlink.link import DEFAULT_MASTER, DEFAULT_TIMEOUT_S, Link, LinkOptions
from ground.mavlink.mavtypes import read_signing_key
from ground.runlog import RunCatalog, RunLogError, default_catalog_path

PROG = "spherepilot-gcs"
CATALOG_ENV = "SPHEREPILOT_CATALOG"
MAX_TIMEOUT_S = 3600.0


def _sysid(text: str) -> int:
    try:
        value = int(text, 0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if not 1 <= value <= 255:
        raise argparse.ArgumentTypeError(f"must be 1-255, not {value}")
    return value


def _timeout(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and 0.0 < value <= MAX_TIMEOUT_S):
        raise argparse.ArgumentTypeError(f"must be in (0, {MAX_TIMEOUT_S:g}] s, not {text}")
    return value


def add_link_options(parser: argparse.ArgumentParser, *, top: bool) -> None:
    """``--master``, ``--sysid``, ``--signing-key``, ``--timeout``, ``--verbose``. On the top
    parser they carry the defaults; on subcommands (``top=False``) they may be repeated after
    the subcommand name and then win."""
    def default(value: object) -> object:
        return value if top else argparse.SUPPRESS

    group = parser.add_argument_group("link options")
    group.add_argument("--master", metavar="URL", default=default(DEFAULT_MASTER),
                       help="pymavlink URL of the vehicle link: udpin:HOST:PORT, udpout:..., "
                            f"tcp:HOST:PORT, /dev/ttyUSB0,57600 (default {DEFAULT_MASTER})")
    group.add_argument("--sysid", type=_sysid, metavar="N", default=default(None),
                       help="the vehicle's MAVLink system id, when several share the link "
                            "(default: the first vehicle heard)")
    group.add_argument("--signing-key", metavar="FILE", default=default(None),
                       help="MAVLink 2 signing key file (32 raw bytes; make one with "
                            "'keygen FILE'): sign everything we send, accept only correctly "
                            "signed messages")
    group.add_argument("--timeout", type=_timeout, metavar="S", default=default(
        DEFAULT_TIMEOUT_S), help="how long to wait for the vehicle and for each answer "
                                 f"(default {DEFAULT_TIMEOUT_S:g} s)")
    group.add_argument("-v", "--verbose", action="store_true", default=default(False),
                       help="progress on stderr")


def add_json(parser: argparse.ArgumentParser, *, top: bool = False) -> None:
    """``--json``, accepted before and after the subcommand name."""
    parser.add_argument("--json", action="store_true",
                        default=False if top else argparse.SUPPRESS,
                        help="print exactly one JSON document on stdout")


def link_options(args: argparse.Namespace) -> LinkOptions:
    """LinkOptions from the parsed arguments (InputError for a bad key file)."""
    key = read_signing_key(args.signing_key) if args.signing_key else None
    return LinkOptions(master=args.master, sysid=args.sysid, signing_key=key,
                       timeout_s=args.timeout)


def open_link(args: argparse.Namespace) -> Link:
    """Connect and find the vehicle (NoVehicleError after ``--timeout``)."""
    options = link_options(args)
    progress(args, f"waiting for a vehicle on {options.master} ...")
    link = Link.connect(options)
    v = link.vehicle
    progress(args, f"vehicle sysid {v.sysid} comp {v.compid}: {v.type_name} / "
                   f"{v.autopilot_name}{', signed' if v.signed else ''}")
    return link


@contextlib.contextmanager
def vehicle_link(args: argparse.Namespace) -> Iterator[Link]:
    """The connected link for one subcommand; closed (and other vehicles warned of) after."""
    link = open_link(args)
    try:
        yield link
    finally:
        with contextlib.suppress(Exception):
            warn_other_vehicles(args, link)
        link.close()


def warn_other_vehicles(args: argparse.Namespace, link: Link) -> None:
    """One stderr warning when other vehicles were heard and no ``--sysid`` was given."""
    others = link.other_vehicles()
    if others and args.sysid is None:
        print(f"{PROG}: warning: other vehicles on this link (sysid "
              f"{', '.join(map(str, others))}); this went to sysid {link.vehicle.sysid} "
              "(choose with --sysid)", file=sys.stderr)


def progress(args: argparse.Namespace, text: str) -> None:
    if getattr(args, "verbose", False):
        print(f"{PROG}: {text}", file=sys.stderr, flush=True)


def emit(args: argparse.Namespace, document: Any, human: str) -> None:
    """The result: ``document`` as JSON with ``--json``, else the ``human`` text."""
    if getattr(args, "json", False):
        print(json.dumps(finite(document), allow_nan=False))
    elif human:
        print(human)


def finite(value: Any) -> Any:
    """``value`` with every NaN or infinity replaced by None (JSON has neither)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite(v) for v in value]
    return value


def catalog_path(args: argparse.Namespace) -> Path:
    """``--catalog``, else ``$SPHEREPILOT_CATALOG``, else the runlog default."""
    given = getattr(args, "catalog", None) or os.environ.get(CATALOG_ENV)
    return Path(given).expanduser() if given else default_catalog_path()


def open_catalog(args: argparse.Namespace) -> RunCatalog:
    try:
        return RunCatalog(catalog_path(args))
    except RunLogError as exc:
        raise InputError(str(exc)) from exc


def add_catalog_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--catalog", metavar="FILE", default=None,
                        help=f"run catalog (default ${CATALOG_ENV}, else "
                             "$XDG_DATA_HOME/spherepilot/runs.sqlite)")


def say(text: str) -> None:
    """Progress on stderr (always: a run takes a while)."""
    print(f"{PROG}: {text}", file=sys.stderr, flush=True)
