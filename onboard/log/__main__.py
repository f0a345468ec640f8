"""``python -m onboard.log FILE.splog [--out FILE.csv] [--json]``: convert a log to CSV.

Exit 0 on success (a torn tail, the normal result of a crash, is a warning on stderr), 1 when
the CSV cannot be written, 2 for bad usage or an unreadable log; errors are one line on stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import asdict
from typing import NoReturn

from onboard.log.convert import to_csv
from onboard.log.format import LogFormatError


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        print(f"error: {message} (see --help)", file=sys.stderr)
        raise SystemExit(2)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the converter; returns the exit status."""
    parser = _Parser(prog="python -m onboard.log", description="Convert a .splog log to CSV.")
    parser.add_argument("log", help="the .splog file")
    parser.add_argument("--out", help="CSV file to write (default: LOG with .csv; - = stdout)")
    parser.add_argument("--json", action="store_true", help="print a JSON report on stdout")
    args = parser.parse_args(argv)
    if args.json and args.out == "-":
        parser.error("--json and --out - both want stdout; pick one")
    try:
        report = to_csv(args.log, args.out)
    except LogFormatError as exc:
        print(f"error: {exc.message}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"error: cannot write CSV {args.out or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    if report.torn_tail:
        print(f"warning: {args.log}: stopped at damage ({report.damage}); "
              f"the {report.rows} rows before it were converted", file=sys.stderr)
    if args.json:
        print(json.dumps(asdict(report)))
    elif report.out != "-":
        print(f"wrote {report.rows} rows x {report.columns} columns to {report.out}",
              file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
