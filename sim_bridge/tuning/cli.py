"""``spherepilot-sim tune``: the parser and the handler (heavy imports only when it runs)."""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Container, Iterable
from typing import Any

DEFAULT_BUDGET = 200
"""Evaluations per tuning run, the same for every controller (a fair comparison). One
evaluation (the 7 desk runs of COST_HELP) of a candidate that survives them all takes 1.1 s of
processor time for hsmc, pid and ahsmc and 1.9 s for fai-hsmc (its default preset; measured
2026-12-18 in one process, time.process_time); 200 of them on 2 free cores: ~2 min for hsmc,
~3 min for fai-hsmc, plus the pool's start. Lost candidates cost less. A shared machine is
slower in proportion: 20 hsmc evaluations took 229 s at a load of 14 on 2 cores."""

COST_HELP = (
    "Cost (the same for every controller; sim_bridge/tuning/cost.py): over experiments 1-3 "
    "(desk, paper course, ideal sensing, 500 Hz) and experiments 2 and 3 on two perturbed "
    "robots (plant-family samples of seed 1), the sum of t_r/5 s (stage 1; not converged = "
    "2x the stage length) + e_x RMSE stage 1/1 m + e_x RMSE stage 2/0.3 m + e_phi RMSE/0.2 rad + "
    "tau TV/6 N m/s; a lost robot costs 100-200 per run, refused gains 1000."
)


class TuneUsageError(ValueError):
    """Bad input to ``tune`` (one line, exit 2)."""


def add_tune_parser(sub: Any, controllers: Iterable[str] | Container[str]) -> None:
    """Register ``tune`` on the ``spherepilot-sim`` subparsers."""
    p = sub.add_parser(
        "tune", help="tune a controller's gains (differential evolution, fixed budget)",
        description="Tune a controller's gains with scipy's differential evolution under an "
                    "exact evaluation budget, starting from its default preset. " + COST_HELP,
    )
    p.add_argument("--controller", choices=controllers, metavar="NAME",
                   help="one of %(choices)s (required unless --convert)")
    p.add_argument("--budget", type=int, default=DEFAULT_BUDGET,
                   help="cost evaluations, exactly (default %(default)s: ~2 min for hsmc, "
                        "~3 min for fai-hsmc on 2 free cores)")
    p.add_argument("--seed", type=int, default=0, help="optimiser seed (default %(default)s)")
    p.add_argument("--out", metavar="FILE.toml",
                   help="write the best gains here (experiment --gains reads it)")
    p.add_argument("--out-parm", metavar="FILE.parm",
                   help="also write them as onboard parameters (NAME VALUE lines for "
                        "'spherepilot-gcs params load'); for fai-hsmc this keeps the Oustaloup "
                        "band, which has no parameter, at its default")
    p.add_argument("--convert", metavar="GAINS.toml",
                   help="no tuning: convert this gains file to --out-parm and exit")
    p.add_argument("--fractional-only", action="store_true",
                   help="fai-hsmc: search alpha in [0.5, 0.95] only, never the integer law (does "
                        "a fractional configuration beat the best alpha = 1 one?)")
    p.add_argument("--preset", default="default",
                   help="start from this preset (its unsearched fields are kept; default "
                        "%(default)s)")
    p.add_argument("--workers", type=int,
                   help="local worker processes (default: every core)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the evaluations on this dask.distributed scheduler instead "
                        "(e.g. tcp://127.0.0.1:8786; needs the 'cluster' extra)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON document (no progress bar)")
    p.set_defaults(handler=tune_command)


def _check(args: argparse.Namespace) -> None:
    if args.convert:
        if not args.out_parm:
            raise TuneUsageError("--convert needs --out-parm FILE")
        return
    if args.controller is None:
        raise TuneUsageError("--controller NAME is required")
    if args.budget < 1:
        raise TuneUsageError(
            f"--budget must be a positive number of evaluations, not {args.budget}"
        )
    if args.workers is not None and args.workers < 1:
        raise TuneUsageError(f"--workers must be at least 1, got {args.workers}")
    if args.workers is not None and args.scheduler:
        raise TuneUsageError("give --workers or --scheduler, not both")


def _convert(args: argparse.Namespace) -> int:
    from onboard.control.gains_file import load_gains_file
    from sim_bridge.tuning.output import onboard_params, params_text, write_text_atomically

    gains = load_gains_file(args.convert)
    if args.controller and gains.controller != args.controller:
        raise TuneUsageError(f"gains file {args.convert} is for {gains.controller}, "
                             f"not {args.controller}")
    values = onboard_params(gains)
    _write(args.out_parm, params_text(values, f"from {args.convert}"), write_text_atomically)
    if args.json:
        print(json.dumps({"controller": gains.controller, "params": values,
                          "out_parm": args.out_parm}))
    else:
        print(f"{len(values)} parameters written to {args.out_parm}")
    return 0


def _write(path: str, text: str, writer: Any) -> None:
    try:
        writer(path, text)
    except OSError as exc:
        raise _FailedError(f"cannot write {path}: {exc.strerror or exc}") from exc


class _FailedError(Exception):
    """The operation failed (exit 1)."""


def tune_command(args: argparse.Namespace) -> int:
    """The ``tune`` handler: 0 done, 1 failed (one line), 2 bad usage (raised as ValueError)."""
    from onboard.support.errors import ConfigError

    _check(args)
    try:
        if args.convert:
            return _convert(args)
        return _tune(args)
    except _FailedError as exc:
        print(f"spherepilot-sim: error: {exc}", file=sys.stderr)
        return 1
    except ConfigError as exc:  # e.g. a setting without an onboard parameter
        print(f"spherepilot-sim: error: {exc}", file=sys.stderr)
        return 2


def _tune(args: argparse.Namespace) -> int:
    from sim_bridge.tuning.backends import Backend, BackendError, DaskBackend, ProcessBackend
    from sim_bridge.tuning.driver import tune

    try:
        backend: Backend = (DaskBackend(args.scheduler) if args.scheduler
                            else ProcessBackend(args.workers or os.cpu_count()))
    except BackendError as exc:
        raise _FailedError(str(exc)) from exc
    bar = None
    if not args.json:
        from tqdm import tqdm

        bar = tqdm(total=args.budget, desc=f"tune {args.controller}", unit="eval",
                   file=sys.stderr, dynamic_ncols=True)

    def progress(done: int, best: float) -> None:
        if bar is not None:
            bar.n = done
            bar.set_postfix_str(f"best {best:.4g}", refresh=False)
            bar.refresh()

    try:
        result = tune(args.controller, budget=args.budget, seed=args.seed, backend=backend,
                      onboard=bool(args.out_parm), fractional_only=args.fractional_only,
                      progress=progress, preset=args.preset)
    finally:
        if bar is not None:
            bar.close()
        backend.close()
    return _report(args, result)


def _report(args: argparse.Namespace, result: Any) -> int:
    from onboard.control.gains_file import GainsFile
    from sim_bridge.tuning.output import (
        gains_toml,
        indicator_lines,
        json_settings,
        onboard_params,
        params_text,
        write_text_atomically,
    )

    best, base = result.best.evaluation, result.baseline.evaluation
    text = gains_toml(result)
    if args.out:
        _write(args.out, text, write_text_atomically)
    if args.out_parm:
        values = onboard_params(GainsFile(result.controller, result.preset, dict(best.settings)))
        comment = "\n".join(line[2:] for line in text.splitlines()[:3])
        _write(args.out_parm, params_text(values, comment), write_text_atomically)
    if args.json:
        print(json.dumps({
            "controller": result.controller,
            "budget": result.budget,
            "evaluations": result.evaluations,
            "seed": result.seed,
            "best_cost": best.cost,
            "best": json_settings(best.settings),
            "baseline_cost": base.cost,
            "indicators": {str(k): v for k, v in best.experiments.items()},
            "baseline_indicators": {str(k): v for k, v in base.experiments.items()},
            "wall_s": round(result.wall_s, 2),
            "backend": result.backend,
            "workers": result.workers,
            "population": result.population,
            "generations": result.generations,
            "failures": result.failures,
            "space": list(result.space.names),
            "out": args.out,
            "out_parm": args.out_parm,
        }))
        return 0
    print(f"{result.controller}: cost {best.cost:.4g} (preset {result.preset}: {base.cost:.4g}) "
          f"after {result.evaluations} evaluations in {result.wall_s:.0f} s, seed {result.seed}")
    for line in indicator_lines(best.experiments):
        print(f"  {line}")
    if args.out:
        print(f"gains written to {args.out}")
    else:
        print(text, end="")
    if args.out_parm:
        print(f"onboard parameters written to {args.out_parm}")
    return 0
