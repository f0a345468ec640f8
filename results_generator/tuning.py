"""The tuning section of ``docs/results.md``: every controller's tuned gains (``docs/gains``)
against the gains it started from, both costed again here with the tuning cost
(:mod:`sim_bridge.tuning.cost`), and the optimiser's record (``<controller>.tune.json``).

F-AIHSMC started from the paper's gains at alpha = 1 (preset ``paper-alpha1``, the default
until its tuned set replaced it); the baselines from their ``default`` presets.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from sim_bridge.desk.grid import Gains

STARTING_PRESET = {"fai-hsmc": "paper-alpha1", "ahsmc": "default", "hsmc": "default",
                   "pid": "default"}
_RECORD_KEYS = ("budget", "evaluations", "seed", "wall_s", "workers")
FRACTIONAL_ROW = "fai-hsmc (alpha < 1)"
FRACTIONAL_FILE = "fai-hsmc-fractional.toml"
"""Where ``make results`` looks for the fractional-only tuning (beside the gains files)."""


def _controller(row: str) -> str:
    return "fai-hsmc" if row == FRACTIONAL_ROW else row


def _cost(job: tuple[str, str, tuple[tuple[str, Any], ...]]) -> dict[str, Any]:
    from sim_bridge.tuning.cost import CostSpec, run_candidate

    controller, preset, settings = job
    evaluation = run_candidate(controller, dict(settings), CostSpec(), preset)
    return {"cost": evaluation.cost, "runs": {str(k): v for k, v in
                                              evaluation.experiments.items()}}


def tuning_document(gains: Mapping[str, Gains], workers: int,
                    fractional: Gains | None = None) -> dict[str, Any]:
    """Per controller: the cost and runs of the starting preset, of the tuned gains and of
    today's built-in ``default`` preset (so the text can say which one the default is), and the
    optimiser's budget, seed and wall time when its record is beside the gains file.
    ``fractional``: the best F-AIHSMC of a ``tune --fractional-only`` run (alpha < 1), costed
    as one more row."""
    gains = dict(gains)
    if fractional is not None:
        gains[FRACTIONAL_ROW] = fractional
    names = [n for n in gains if gains[n].source != "default"]
    jobs: list[tuple[str, str, tuple[tuple[str, Any], ...]]]
    jobs = [(_controller(n), STARTING_PRESET.get(_controller(n), "default"), ()) for n in names]
    jobs += [(_controller(n), gains[n].preset, gains[n].settings) for n in names]
    jobs += [(_controller(n), "default", ()) for n in names]
    unique = list(dict.fromkeys(jobs))  # a baseline's default is its starting preset
    with ProcessPoolExecutor(max_workers=max(1, min(workers, len(unique) or 1))) as pool:
        cost_of = dict(zip(unique, pool.map(_cost, unique), strict=True))
    costs = [cost_of[job] for job in jobs]
    rows = []
    for i, name in enumerate(names):
        record_path = Path(gains[name].source).with_suffix(".tune.json")
        record = json.loads(record_path.read_text()) if record_path.is_file() else {}
        start, tuned, default = costs[i], costs[len(names) + i], costs[2 * len(names) + i]
        rows.append({"controller": name, "gains": gains[name].source,
                     "start_preset": jobs[i][1], "start": start, "tuned": tuned,
                     "default_is": "tuned" if default["cost"] == tuned["cost"] else
                     "start" if default["cost"] == start["cost"] else "other",
                     "default_cost": default["cost"],
                     "alpha": dict(gains[name].settings).get("alpha"),
                     "record": {k: record.get(k) for k in _RECORD_KEYS}})
    return {"rows": rows}


def _t_r(run: Mapping[str, Any]) -> str:
    if run.get("t_r_s") is None:
        return "lost" if run.get("lost") else "n.c."
    return f"{run['t_r_s']:.2f}"


def tuning_table(doc: Mapping[str, Any]) -> str:
    """A text table: cost and stage-1 t_r per run, starting gains -> tuned."""
    rows = doc.get("rows", [])
    if not rows:
        return "(no tuned gains files)"
    keys = list(rows[0]["tuned"]["runs"])
    head = ["controller", "from preset", "cost", *(f"t_r exp {k} (s)" for k in keys),
            "evaluations", "wall (s)", "default preset"]
    lines = [head]
    for row in rows:
        start, tuned, rec = row["start"], row["tuned"], row["record"]
        lines.append([
            row["controller"], row["start_preset"],
            f"{start['cost']:.2f} -> {tuned['cost']:.2f}",
            *(f"{_t_r(start['runs'][k])} -> {_t_r(tuned['runs'][k])}" for k in keys),
            str(rec.get("evaluations") or "—"),
            f"{rec['wall_s']:.0f}" if rec.get("wall_s") else "—",
            {"tuned": "= tuned", "start": "= from preset"}.get(row["default_is"],
                                                             f"cost {row['default_cost']:.2f}"),
        ])
    widths = [max(len(r[c]) for r in lines) for c in range(len(head))]
    out = ["  ".join(cell.ljust(w) for cell, w in zip(r, widths, strict=True)).rstrip()
           for r in lines]
    out.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(out)


_NAMES = {"fai-hsmc": "F-AIHSMC", "ahsmc": "AHSMC", "hsmc": "HSMC", "pid": "PID",
          FRACTIONAL_ROW: "F-AIHSMC, fractional only (tune --fractional-only)"}
_DEFAULT_IS = {"tuned": "the built-in default preset IS this tuned set",
               "start": "the built-in default preset is still the starting one",
               "other": "the built-in default preset is neither (cost {:.2f})",
               "fractional": "the default (alpha = 1) costs {:.2f}, so no fractional "
                             "configuration found beats it"}


def _default_is(row: Mapping[str, Any]) -> str:
    beaten = row["controller"] == FRACTIONAL_ROW and row["default_cost"] < row["tuned"]["cost"]
    return "fractional" if beaten else row["default_is"]


def tuning_findings(doc: Mapping[str, Any]) -> list[str]:
    """One sentence per controller: starting and tuned cost, which one is the default."""
    lines = []
    for row in doc.get("rows", []):
        alpha = f", alpha = {row['alpha']:g}" if row.get("alpha") is not None else ""
        runs = row["tuned"]["runs"].values()
        converged = sum(1 for r in runs if r.get("t_r_s") is not None)
        lines.append(
            f"{_NAMES.get(row['controller'], row['controller'])}: cost "
            f"{row['start']['cost']:.2f} with preset `{row['start_preset']}`, "
            f"{row['tuned']['cost']:.2f} tuned (`{row['gains']}`{alpha}; stage 1 converges in "
            f"{converged} of {len(runs)} runs); "
            + _DEFAULT_IS[_default_is(row)].format(row["default_cost"]) + ".")
    return lines
