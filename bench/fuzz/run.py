"""``python -m bench.fuzz [--budget N] [--seed S] [--only NAME ...] [--json]``: runs every
target with its share of the budget and prints, per target, the inputs tried, refusals,
crashes, property violations, the largest |torque| commanded and the wall time. Exit status 1
when anything crashed or broke a property, 2 for bad usage."""

from __future__ import annotations

import argparse
import json
import logging
import random
import sys
import time
from collections.abc import Callable
from dataclasses import asdict

from bench.fuzz import devices_target, files_target, mavlink_target, vehicle_target
from bench.fuzz.harness import Tally

Runner = Callable[[Tally, int, random.Random], None]
TARGETS: dict[str, tuple[float, str, Runner]] = {
    "mavlink": (0.22, "MAVLink datagrams -> endpoint + real Vehicle", mavlink_target.run),
    "can": (0.18, "CAN frames -> CanDriveClient", devices_target.run_can),
    "torque": (0.08, "torque commands -> CanDriveClient", devices_target.run_torque),
    "xbus": (0.14, "Xbus chunks -> ImuReader", devices_target.run_imu),
    "nmea": (0.14, "NMEA lines -> RtkReader", devices_target.run_rtk),
    "vehicle": (0.12, "CAN/Xbus/NMEA -> Vehicle armed or not", vehicle_target.run),
    "config": (0.07, "config TOML / endpoint JSON -> loaders", files_target.run_config),
    "gains": (0.05, "gains files -> load + build + step", files_target.run_gains),
}
"""name -> (share of the budget, what it feeds to what, runner)."""
DEFAULT_BUDGET = 200_000


def run(budget: int, seed: int, only: list[str]) -> list[Tally]:
    names = only or list(TARGETS)
    total = sum(TARGETS[n][0] for n in names)
    tallies = []
    for name in names:
        share, _what, runner = TARGETS[name]
        tally = Tally(name)
        started = time.perf_counter()
        runner(tally, max(1, round(budget * share / total)), random.Random(f"{seed}:{name}"))
        tally.wall_s = round(time.perf_counter() - started, 2)
        tallies.append(tally)
        print(f"  {name}: {tally.inputs} inputs in {tally.wall_s:.1f} s", file=sys.stderr)
    return tallies


def table(tallies: list[Tally]) -> str:
    rows = [f"{'target':<9} {'inputs':>8} {'refused':>8} {'crashes':>7} {'broken':>6} "
            f"{'max|tau| N m':>12} {'wall s':>7}  what"]
    for t in tallies:
        rows.append(f"{t.target:<9} {t.inputs:>8,} {t.refusals:>8,} {t.crashes:>7} "
                    f"{t.violations:>6} {t.torque_max_nm:>12.3f} {t.wall_s:>7.1f}  "
                    f"{TARGETS[t.target][1]}")
    n = sum(t.inputs for t in tallies)
    rows.append(f"{'total':<9} {n:>8,} {sum(t.refusals for t in tallies):>8,} "
                f"{sum(t.crashes for t in tallies):>7} {sum(t.violations for t in tallies):>6} "
                f"{max((t.torque_max_nm for t in tallies), default=0.0):>12.3f} "
                f"{sum(t.wall_s for t in tallies):>7.1f}")
    for t in tallies:
        rows.extend(f"  {t.target}: {text}" for text in t.first_failures)
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.fuzz", description=__doc__)
    parser.add_argument("--budget", type=int, default=DEFAULT_BUDGET,
                        help=f"inputs over all targets (default {DEFAULT_BUDGET:,})")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--only", nargs="+", choices=list(TARGETS), default=[])
    parser.add_argument("--json", action="store_true", help="one JSON document on stdout")
    args = parser.parse_args(argv)
    logging.disable(logging.WARNING)  # refusals are counted; their log lines would flood
    if args.budget < 1:
        parser.error("--budget must be >= 1")
    tallies = run(args.budget, args.seed, args.only)
    if args.json:
        print(json.dumps({"seed": args.seed, "targets": [asdict(t) for t in tallies]}))
    else:
        print(table(tallies))
    return 1 if any(t.crashes or t.violations for t in tallies) else 0


if __name__ == "__main__":
    sys.exit(main())
