"""What a tuning run leaves behind: the gains TOML and the onboard parameter file.

The gains file is the format of :mod:`onboard.control.gains_file` (``controller``, ``preset``,
``[gains]``, ``[variant]`` for F-AIHSMC, plus ``[meta]`` with the run's figures), headed by
comments recording budget, seed, costs, the per-experiment indicators and the date, so
``spherepilot-sim experiment --controller NAME --gains FILE`` reruns exactly the tuned gains.
The parameter file is MAVProxy's ``NAME VALUE`` layout (what ``spherepilot-gcs params load``
sends), names from :func:`onboard.control.params.params_from_settings`, each value checked
against its parameter's range.
"""

from __future__ import annotations

import datetime
import math
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from onboard.control.faihsmc import FaiHsmcVariant
from onboard.control.gains_file import GainsFile
from onboard.control.params import controller_params, params_from_settings
from onboard.params import ParamStore, format_value
from onboard.support.errors import ConfigError
from sim_bridge.tuning.cost import TERMS
from sim_bridge.tuning.driver import TuneResult
from sim_bridge.tuning.space import ALPHA_INTEGER_FROM, Space

_VARIANT_FIELDS = frozenset(FaiHsmcVariant.__dataclass_fields__)


def toml_value(value: Any) -> str:
    """A TOML literal for a float, int, bool, string or a tuple of them / of ``(key, value)``
    pairs (written as an inline table, which the gains-file reader turns back into pairs)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        escaped = value.replace("\\", "\\\\").replace('"', '\\"')
        return f'"{escaped}"'
    if isinstance(value, (tuple, list)):
        if value and all(isinstance(v, tuple) and len(v) == 2 and isinstance(v[0], str)
                         for v in value):
            return "{ " + ", ".join(f"{k} = {toml_value(v)}" for k, v in value) + " }"
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} to TOML")


def json_settings(settings: Mapping[str, Any]) -> dict[str, Any]:
    """Settings as JSON-ready values (operator options as an object)."""
    out: dict[str, Any] = {}
    for key, value in settings.items():
        if key == "fractional_options":
            out[key] = {k: list(v) if isinstance(v, tuple) else v for k, v in value}
        else:
            out[key] = value
    return out


def _fmt(value: Any) -> str:
    if value is None:
        return "n.c."
    if isinstance(value, bool):
        return "yes" if value else "no"
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def _seconds(value: Any) -> str:
    """``4.1 s``, or ``n.c.`` (not converged) without a unit."""
    return _fmt(value) if value is None else f"{_fmt(value)} s"


def indicator_lines(experiments: Mapping[int | str, Mapping[str, Any]]) -> list[str]:
    """One line per run (nominal experiments, then perturbed robots): cost, the indicators the
    cost reads."""
    lines = []
    for number, e in experiments.items():
        if e.get("skipped") or e.get("abandoned") or "t_r_s" not in e:
            lines.append(f"exp {number}: cost {e['cost']:.4g}, robot lost")
            continue
        lines.append(
            f"exp {number}: cost {e['cost']:.4g}; t_r {_seconds(e['t_r_s'])}, e_x RMSE "
            f"{_fmt(e['ex_rmse1_m'])} / {_fmt(e['ex_rmse2_m'])} m, e_phi RMSE "
            f"{_fmt(e['ephi_rmse1_rad'])} / {_fmt(e['ephi_rmse2_rad'])} rad, tau TV "
            f"{_fmt(e['tau_tv_nm_per_s'])} N m/s, tau max {_fmt(e['tau_max_nm'])} N m"
            + (", LOST" if e.get("lost") else "")
        )
    return lines


def _alpha_note(space: Space) -> str:
    alpha = next((d for d in space.dims if d.name == "alpha"), None)
    if alpha is None or alpha.high >= ALPHA_INTEGER_FROM:
        return ""
    return f" (fractional only: alpha {alpha.low:g}-{alpha.high:g})"


def gains_toml(result: TuneResult, *, date: str | None = None) -> str:
    """The gains file of ``result``'s best candidate (module docstring)."""
    best, base = result.best.evaluation, result.baseline.evaluation
    date = date or datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    head = [
        f"tuned by spherepilot-sim tune on {date}",
        f"controller {result.controller}, base preset {result.preset}; budget {result.budget}, "
        f"{result.evaluations} evaluations, seed {result.seed}, {result.backend} backend with "
        f"{result.workers} workers, {result.wall_s:.0f} s",
        f"cost {best.cost:.6g} (preset {result.preset}: {base.cost:.6g}); cost = sum over "
        f"experiments 1-3 and 2-3 perturbed of {' + '.join(TERMS)} (sim_bridge/tuning/cost.py)",
        f"searched ({len(result.space.dims)} dims, sim_bridge/tuning/space.py): "
        + ", ".join(result.space.names) + _alpha_note(result.space),
        "indicators of these gains (stage 1 / stage 2; desk, paper course, ideal sensing, 500 Hz):",
        *("  " + line for line in indicator_lines(best.experiments)),
    ]
    gains = {k: v for k, v in best.settings.items() if k not in _VARIANT_FIELDS}
    variant = {k: v for k, v in best.settings.items() if k in _VARIANT_FIELDS}
    out = [f"# {line}" for line in head]
    out += ["", f"controller = {toml_value(result.controller)}",
            f"preset = {toml_value(result.preset)}", "", "[gains]"]
    out += [f"{k} = {toml_value(v)}" for k, v in gains.items()]
    if result.controller == "fai-hsmc":
        out += ["", "[variant]"]
        out += [f"{k} = {toml_value(v)}" for k, v in variant.items()]
    meta = {"budget": result.budget, "evaluations": result.evaluations, "seed": result.seed,
            "best_cost": best.cost, "baseline_cost": base.cost, "wall_s": round(result.wall_s, 1),
            "date": date}
    out += ["", "[meta]"] + [f"{k} = {toml_value(v)}" for k, v in meta.items()]
    return "\n".join(out) + "\n"


def write_text_atomically(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` via a temporary file and a rename (OSError on failure)."""
    target = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def onboard_params(gains: GainsFile) -> dict[str, float]:
    """The onboard parameters (``CTL_TYPE`` and the controller's prefix) that select and
    configure the gains file's controller; ConfigError for a setting without a parameter or a
    value outside a parameter's range."""
    values = params_from_settings(gains.controller, gains.settings, gains.preset)
    store = ParamStore(controller_params())
    refused = []
    for name, value in values.items():
        result = store.set(name, value)
        if not result.accepted:
            refused.append(f"{name} {value:g}: {result.reason}")
    if refused:
        raise ConfigError(f"the onboard parameters refuse {'; '.join(refused)}")
    return values


def params_text(values: Mapping[str, float], comment: str = "") -> str:
    """MAVProxy ``param save`` layout: ``%-16.16s %f`` lines sorted by name, ``#`` comment."""
    lines = [f"# {line}" for line in comment.splitlines()]
    lines += [f"{name:<16.16s} {format_value(value)}" for name, value in sorted(values.items())]
    return "\n".join(lines) + "\n"
