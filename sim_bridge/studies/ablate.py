"""``spherepilot-sim ablate``: F-AIHSMC with one ingredient changed at a time.

The base is the default preset (the tuned gains of ``docs/gains/fai-hsmc.toml``, alpha = 1 and
the four corrections of docs/paper.md section 9) or a gains file; each variant changes one
:class:`~onboard.control.faihsmc.FaiHsmcVariant` field or gain, except ``paper-alpha1`` (the
paper's gains at alpha = 1, the default before tuning) and ``paper-printed`` (the paper's law
and gains exactly as printed). Every variant runs
the paper's experiments on the desk (ideal sensing, paper course, 500 Hz); the table gives its
indicator deltas against the base (+ = higher = worse), convergence and loss.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

from onboard.control.gains_file import load_gains_file
from paper.indicators import Trace
from paper.text_table import fixed, num, render_table
from sim_bridge.desk.experiment import DeskSetup
from sim_bridge.desk.grid import GridJob, GridResult, Settings, run_grid, stderr_progress
from sim_bridge.studies.common import StudyUsageError, check_workers, dump_json


@dataclass(frozen=True, slots=True)
class Variant:
    """One ablation: ``settings`` over the base, or a whole ``preset`` instead of it."""

    name: str
    what: str
    settings: Settings = ()
    preset: str | None = None


BASE = "base"
VARIANTS: tuple[Variant, ...] = (
    Variant(BASE, "the base: default preset (alpha = 1, corrections of section 9) or --gains"),
    Variant("alpha-1", "alpha = 1 (integer-order surfaces)", (("alpha", 1.0),)),
    Variant("cfe-0.65", "alpha = 0.65, Al-Alaoui CFE order 3 (the paper's operator)",
            (("alpha", 0.65), ("fractional", "cfe"))),
    Variant("oustaloup-0.65", "alpha = 0.65, Oustaloup recursive approximation",
            (("alpha", 0.65), ("fractional", "oustaloup"))),
    Variant("gl-0.65", "alpha = 0.65, Grunwald-Letnikov short memory",
            (("alpha", 0.65), ("fractional", "gl"))),
    Variant("gravity-2", "gravity factor 2 in N (eq. 1 as printed)", (("gravity_factor", 2.0),)),
    Variant("sign", "sign() instead of tanh/sat (eq. 29, 34)", (("switching", "sign"),)),
    Variant("adapt-printed", "adaptive laws as printed (eq. 28)", (("adaptation", "printed"),)),
    Variant("adapt-off", "no adaptation (mu, eta fixed at mu0, eta0)", (("adaptation", "off"),)),
    Variant("ff-printed", "friction feed-forward as printed (u - tau_fc, eq. 8)",
            (("feedforward", "printed"),)),
    Variant("ff-off", "no friction feed-forward", (("feedforward", "off"),)),
    Variant("torque-previous", "operators fed with the previous torque (not solved for u_k)",
            (("torque_solve", "previous"),)),
    Variant("balance-rolling", "balance angle without drag", (("balance", "rolling"),)),
    Variant("balance-printed", "balance angle as printed (eq. 13)", (("balance", "printed"),)),
    Variant("paper-alpha1", "the paper's gains at alpha = 1, corrected law (preset paper-alpha1)",
            preset="paper-alpha1"),
    Variant("fractional", "alpha < 1 with the d-alpha second layer (preset fractional, "
            "docs/fractional.md)", preset="fractional"),
    Variant("d-alpha-0.65", "alpha = 0.65, CFE order 3, second layer D^a S_i (docs/fractional.md)",
            (("alpha", 0.65), ("fractional", "cfe"), ("second_layer", "d-alpha"))),
    Variant("paper-printed", "the paper's gains (alpha = 0.65, CFE-3) and law as printed",
            preset="paper-printed"),
)
_DELTAS = (("t_r", "stage1", "t_r_s"), ("e_x RMSE 1", "stage1", "ex_rmse_m"),
           ("e_x max 2", "stage2", "ex_max_m"), ("e_x RMSE 2", "stage2", "ex_rmse_m"),
           ("e_phi RMSE 1", "stage1", "ephi_rmse_rad"), ("tau TV", "run", "tau_tv_nm_per_s"))
_DECIMALS = {"t_r": 2, "e_x RMSE 1": 3, "e_x max 2": 3, "e_x RMSE 2": 3, "e_phi RMSE 1": 4,
             "tau TV": 2}


def select_variants(names: Sequence[str] | None) -> list[Variant]:
    """The base plus ``names`` (all variants if None), in table order."""
    known = {v.name: v for v in VARIANTS}
    for name in names or ():
        if name not in known:
            raise StudyUsageError(f"unknown variant {name!r}: choose from {', '.join(known)}")
    wanted = set(names) if names is not None else set(known)
    return [v for v in VARIANTS if v.name == BASE or v.name in wanted]


def _effective(variant: Variant, base_preset: str, base: Settings) -> tuple[str, Settings]:
    if variant.preset is not None:
        return variant.preset, ()
    merged = dict(base)
    merged.update(variant.settings)
    return base_preset, tuple(sorted(merged.items()))


def run_ablation(experiments: Sequence[int], variants: Sequence[Variant], *,
                 gains_file: str | None = None, workers: int | None = None,
                 keep_traces: bool = False, quiet: bool = True) -> dict[str, list[GridResult]]:
    """Results per variant name (one per experiment). Variants identical to an earlier one
    (e.g. alpha-1 on an alpha = 1 base) reuse its runs."""
    base_preset, base = "default", cast(Settings, ())
    if gains_file is not None:
        loaded = load_gains_file(gains_file)
        if loaded.controller != "fai-hsmc":
            raise StudyUsageError(f"--gains {gains_file} is for {loaded.controller}, "
                                  "not fai-hsmc")
        base_preset, base = loaded.preset, tuple(sorted(loaded.settings.items()))
    configs = {v.name: _effective(v, base_preset, base) for v in variants}
    by_effect: dict[Any, tuple[str, Settings]] = {}  # same controller config: run once
    for name, cfg in configs.items():
        effect = GridJob("fai-hsmc", preset=cfg[0], settings=cfg[1]).build().config
        configs[name] = by_effect.setdefault(effect, cfg)
    unique = list(dict.fromkeys(configs.values()))
    jobs = [GridJob("fai-hsmc", DeskSetup(experiment=exp), preset=preset, settings=settings,
                    keep_trace=keep_traces)
            for preset, settings in unique for exp in experiments]
    progress = None if quiet else stderr_progress("ablate")
    results = run_grid(jobs, check_workers(workers), progress)
    n = len(experiments)
    by_config = {cfg: results[i * n:(i + 1) * n] for i, cfg in enumerate(unique)}
    return {name: by_config[cfg] for name, cfg in configs.items()}


def _value(report: Mapping[str, Any], stage: str, key: str) -> float | None:
    node = report if stage == "run" else report.get(stage, {})
    value = node.get(key) if isinstance(node, Mapping) else None
    return float(value) if isinstance(value, (int, float)) else None


def deltas(report: Mapping[str, Any], base: Mapping[str, Any]) -> dict[str, float | None]:
    """Variant minus base per compared indicator (None if either is missing)."""
    out: dict[str, float | None] = {}
    for label, stage, key in _DELTAS:
        v, b = _value(report, stage, key), _value(base, stage, key)
        out[label] = None if v is None or b is None else v - b
    return out


def ablation_document(results: Mapping[str, list[GridResult]],
                      variants: Sequence[Variant]) -> dict[str, Any]:
    """The ``--json`` document: per variant, its configuration and per-experiment reports and
    deltas against the base."""
    base = {r.job.setup.experiment: r.report for r in results[BASE]}
    rows = []
    for v in variants:
        for r in results[v.name]:
            exp = r.job.setup.experiment
            rows.append({"variant": v.name, "what": v.what, "experiment": exp,
                         "preset": r.job.preset, "settings": dict(r.job.settings),
                         "converged": bool(r.report.get("converged")), "lost": r.lost,
                         "delta": deltas(r.report, base[exp]), "report": r.report})
    return {"base": BASE, "rows": rows}


def ablation_table(document: Mapping[str, Any]) -> str:
    """One line per (variant, experiment): convergence, loss, t_r and the deltas vs the base."""
    head = ["variant", "exp", "conv", "lost", "t_r (s)",
            *(f"Δ{label}" for label, _s, _k in _DELTAS)]
    body = []
    for row in document["rows"]:
        report = row["report"]
        if row["variant"] == BASE:  # its own values, not its (zero) deltas
            cells = [num(_value(report, stage, key), 4) for _l, stage, key in _DELTAS]
        else:
            cells = [fixed(row["delta"][label], _DECIMALS[label]) for label, _s, _k in _DELTAS]
        body.append([row["variant"], str(row["experiment"]),
                     "yes" if row["converged"] else "no", "LOST" if row["lost"] else "no",
                     num(report["stage1"]["t_r_s"], 3, "n.c."), *cells])
    notes = ["base rows: the base's values; other rows: Δ = variant - base (s, m, rad, N m/s; "
             "+ = higher = worse); 1/2 = stage; — = not comparable (not converged or lost)"]
    notes += [f"  {v}: {w}" for v, w in dict.fromkeys(
        (row["variant"], row["what"]) for row in document["rows"])]
    return render_table(head, body, left=2, notes=notes)


def write_ablation_figures(results: Mapping[str, list[GridResult]], out_dir: str | Path,
                           prefix: str = "ablate") -> list[Path]:
    """Per experiment, small multiples of e_x(t): each variant against the base."""
    from sim_bridge.studies.plots_multiples import plot_error_multiples

    paths = []
    for i, base in enumerate(results[BASE]):
        if base.trace is None:
            continue
        exp = base.job.setup.experiment
        traces: dict[str, Trace] = {}
        for name, rs in results.items():
            trace = rs[i].trace
            if name != BASE and trace is not None:
                traces[name] = trace
        paths.append(plot_error_multiples(
            base.trace, traces, Path(out_dir) / f"{prefix}-exp{exp}.png",
            title=f"F-AIHSMC ablations, experiment {exp}: e_x (m), base in grey"))
    return paths


def main(args: argparse.Namespace) -> int:
    """``spherepilot-sim ablate`` (parser in :mod:`sim_bridge.studies.cli`)."""
    variants = select_variants(args.variants)
    experiments = list(dict.fromkeys(args.exp))
    results = run_ablation(experiments, variants, gains_file=args.gains, workers=args.workers,
                           keep_traces=bool(args.out), quiet=False)  # stderr, with --json too
    document = ablation_document(results, variants)
    paths = write_ablation_figures(results, args.out) if args.out else []
    if args.json:
        print(dump_json(document))
        return 0
    print(f"F-AIHSMC ablations against {args.gains or 'the default preset'} "
          "(desk: ideal sensing, paper course, 500 Hz)")
    print(ablation_table(document))
    for path in paths:
        print(f"figure written to {path}")
    return 0
