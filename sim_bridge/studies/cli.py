"""The desk studies on ``spherepilot-sim``: ``compare``, ``ablate``, ``robustness``.

Only argument parsing lives here; each handler imports its study module (and with it the desk,
scipy and the controllers) when it runs, so ``serve`` starts quickly.
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Callable
from typing import Any

from sim_bridge.studies.common import add_common

DEFAULT_SPEEDS_M_S = (3.0, 3.5, 4.0, 5.0, 6.0, 8.0)


def _lazy(module: str) -> Callable[[argparse.Namespace], int]:
    """A handler that imports ``sim_bridge.studies.<module>`` and calls its ``main(args)``."""

    def handler(args: argparse.Namespace) -> int:
        return int(importlib.import_module(f"sim_bridge.studies.{module}").main(args))

    return handler


def add_study_parsers(sub: Any) -> None:
    """Add ``compare``, ``ablate`` and ``robustness`` to the CLI's subparsers."""
    compare = sub.add_parser(
        "compare", help="the paper's Tables 2-5 and Fig. 6-9 from the desk (all controllers)")
    add_common(compare)
    compare.set_defaults(handler=_lazy("compare"))

    ablate = sub.add_parser(
        "ablate", help="F-AIHSMC with one ingredient changed at a time (vs the default preset)")
    add_common(ablate, controllers=False, gains_dir=False)
    ablate.add_argument("--gains", metavar="FILE",
                        help="a fai-hsmc gains file as the base instead of the default preset")
    ablate.add_argument("--variants", nargs="+", metavar="NAME",
                        help="only these variants (default: all; the base always runs)")
    ablate.set_defaults(handler=_lazy("ablate"))

    robust = sub.add_parser(
        "robustness", help="Monte Carlo over plant, course and sensor noise, per speed")
    add_common(robust, experiments=False)
    robust.add_argument("--seeds", type=int, default=8, metavar="N",
                        help="random samples per family, controller and speed (default 8)")
    robust.add_argument("--speeds", type=float, nargs="+", default=list(DEFAULT_SPEEDS_M_S),
                        metavar="M_S", help="reference speeds in m/s (default 3 3.5 4 5 6 8)")
    robust.add_argument("--families", nargs="+", choices=("plant", "noise", "combined"),
                        default=["plant", "noise"],
                        help="plant: masses, inertias, rolling resistance and course heights "
                             "perturbed, ideal sensing; noise: nominal robot, noisy sensors "
                             "through the onboard estimator; combined: both at once (default "
                             "plant noise)")
    robust.add_argument("--seed", type=int, default=0,
                        help="base seed of the numpy Generator (default 0)")
    robust.set_defaults(handler=_lazy("robustness"))
