"""What the desk studies (``compare``, ``ablate``, ``robustness``) share: argument checks,
the gains of each controller, and the JSON output. Light to import (the CLI imports it to
build its parser); the desk is imported when a study runs.

Bad input raises :class:`StudyUsageError` (a ``ValueError``): the CLI prints it as one line and
exits with status 2.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sim_bridge.desk.grid import Gains

PAPER_EXPERIMENTS = (1, 2, 3)
CONTROLLER_ORDER = ("fai-hsmc", "ahsmc", "hsmc", "pid")


class StudyUsageError(ValueError):
    """Bad arguments of a desk study (one line, exit status 2)."""


def check_controllers(names: Sequence[str]) -> list[str]:
    """``names`` without repeats, each a known controller, else :class:`StudyUsageError`."""
    from onboard.control.registry import CONTROLLER_NAMES

    for name in names:
        if name not in CONTROLLER_NAMES:
            raise StudyUsageError(
                f"unknown controller {name!r}: choose from {', '.join(CONTROLLER_NAMES)}")
    return list(dict.fromkeys(names))


def check_workers(workers: int | None) -> int | None:
    if workers is not None and workers < 1:
        raise StudyUsageError(f"--workers must be at least 1, got {workers}")
    return workers


def controller_gains(names: Sequence[str], gains_dir: str | None) -> dict[str, Gains]:
    """Gains per controller: ``gains_dir/<name>.toml`` when it exists, else the default."""
    from sim_bridge.desk.grid import gains_from_dir

    if gains_dir is not None and not os.path.isdir(gains_dir):
        raise StudyUsageError(f"--gains-dir {gains_dir}: no such directory")
    return {name: gains_from_dir(name, gains_dir) for name in names}


def add_common(parser: argparse.ArgumentParser, *, experiments: bool = True,
               controllers: bool = True, out: bool = True, gains_dir: bool = True) -> None:
    """The options every study takes."""
    if experiments:
        parser.add_argument("--exp", type=int, nargs="+", choices=PAPER_EXPERIMENTS,
                            default=list(PAPER_EXPERIMENTS), metavar="N",
                            help="the paper's experiments to run (default 1 2 3)")
    if controllers:
        parser.add_argument("--controllers", nargs="+", default=list(CONTROLLER_ORDER),
                            metavar="NAME", help="controllers (default: all four)")
    if gains_dir:
        parser.add_argument("--gains-dir", metavar="DIR",
                            help="use DIR/<controller>.toml gains files where present")
    parser.add_argument("--json", action="store_true", help="print one JSON document only")
    if out:
        parser.add_argument("--out", metavar="DIR", help="write PNG figures into DIR")
    parser.add_argument("--workers", type=int, metavar="N",
                        help="worker processes (default: one per core)")


def finite(value: Any) -> Any:
    """A JSON-ready copy: non-finite floats become None, tuples lists."""
    if isinstance(value, dict):
        return {str(k): finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def dump_json(document: Any) -> str:
    """``document`` as one strict JSON text (no NaN)."""
    return json.dumps(finite(document), allow_nan=False)
