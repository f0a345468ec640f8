"""``spherepilot-gcs``: the ground-station command line (interfaces.md).

It speaks only MAVLink to the vehicle and never imports ``onboard``. The vehicle commands
(status, arm, mode, speed, params, run, logs, demo) are being built; this release offers
``--version`` and the help text.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from importlib.metadata import PackageNotFoundError, version


def _version() -> str:
    try:
        return version("spherepilot")
    except PackageNotFoundError:
        return "unknown"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="spherepilot-gcs", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    build_parser().parse_args(argv)
    print("spherepilot-gcs: no vehicle commands in this release; see --help", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
