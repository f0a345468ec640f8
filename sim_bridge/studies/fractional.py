"""Why the paper's second layer loses position stiffness for alpha < 1, and whether the operator
or the structure is to blame (issue 15; derivation in docs/fractional.md).

Two parts, both used by ``make results`` (section 5):

- **Frequency responses** (no simulation): from ``e`` to the second-layer signal of one
  subsystem, with each operator's actual discrete response,

      "derivative" (eq. 30, as built):  H(w) = jw [D^a(w) + 2k + k^2 D^-a(w)]
      "d-alpha" (the variant):          H(w) = jw D^(2a-1)(w) + 2k jw D^(a-1)(w) + k^2

  (``e'`` is measured, so its ``jw`` is exact). The ideal limits at ``w -> 0`` are
  ``k^2 (jw)^(1-a) -> 0`` and ``k^2``. ``alpha = 1`` is the integer law, the same for both.
- **Closed-loop check**: the same gains with each second layer and each operator, the accurate
  long-memory ones included, on the paper's experiments (desk, ideal sensing): if accurate
  operators do not rescue the printed structure, the structure is the cause.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from onboard.fractional import make_operator
from paper.text_table import render_table
from sim_bridge.desk.experiment import DeskSetup
from sim_bridge.desk.grid import GridJob, run_grid, stderr_progress

DT_S = 0.002
RUN_S = 20.0
ALPHAS = (0.5, 0.65, 0.8, 0.9, 1.0)
K_PER_S = 0.697
"""``k1`` of the paper: the position surface, whose stiffness matters."""
OPERATORS: Mapping[str, tuple[str, tuple[tuple[str, Any], ...]]] = {
    "gl-2s": ("gl", ()),
    "gl-20s": ("gl", (("memory_s", RUN_S),)),
    "cfe-3": ("cfe", ()),
    "oustaloup": ("oustaloup", ()),
    "oustaloup-0.05": ("oustaloup", (("band_rad_s", (1.0 / RUN_S, 2.0 * math.pi / DT_S)),)),
}
"""Realisations compared: the defaults (GL 2 s, CFE order 3, Oustaloup 0.01 rad/s-2 pi/T) and
the run-length ones (GL memory = run, Oustaloup band from 1/run)."""
FORMS = ("derivative", "d-alpha")
PROBE_RAD_S = (1.0 / RUN_S, 0.2, 1.0)
"""Frequencies tabulated: the inverse run length, the slow closed-loop pair's region, 1 rad/s."""


def _response(order: float, method: str, options: Mapping[str, Any], w: np.ndarray) -> Any:
    if order == 0.0:
        return np.ones_like(w, dtype=complex)
    if method == "ideal":
        return (1j * w) ** order
    operator: Any = make_operator(order, DT_S, method, **dict(options))
    return operator.frequency_response(w)


def layer_response(form: str, alpha: float, method: str, options: Mapping[str, Any],
                   w_rad_s: np.ndarray, k: float = K_PER_S) -> np.ndarray:
    """Complex response from ``e`` to the second-layer signal (module docstring);
    ``method = "ideal"`` is ``(jw)^order`` exactly."""
    w = np.asarray(w_rad_s, dtype=float)
    jw = 1j * w
    if alpha == 1.0:
        return jw * jw + 2.0 * k * jw + k * k
    if form == "derivative":
        return jw * (_response(alpha, method, options, w) + 2.0 * k
                     + k * k * _response(-alpha, method, options, w))
    if form == "d-alpha":
        return (jw * _response(2.0 * alpha - 1.0, method, options, w)
                + 2.0 * k * jw * _response(alpha - 1.0, method, options, w) + k * k)
    raise ValueError(f"unknown second layer {form!r}: choose from {', '.join(FORMS)}")


def response_document(alphas: Sequence[float] = ALPHAS) -> dict[str, Any]:
    """``|H| / k^2`` (the fraction of the position stiffness kept) at :data:`PROBE_RAD_S`."""
    w = np.array(PROBE_RAD_S)
    rows = []
    for form in FORMS:
        for alpha in alphas:
            names = ("ideal",) if alpha == 1.0 else ("ideal", *OPERATORS)
            for name in names:
                method, options = ("ideal", ()) if name == "ideal" else OPERATORS[name]
                h = layer_response(form, alpha, method, dict(options), w)
                rows.append({"form": form, "alpha": alpha, "operator": name,
                             "stiffness": [float(v) for v in np.abs(h) / K_PER_S**2]})
    return {"k_per_s": K_PER_S, "probe_rad_s": list(PROBE_RAD_S), "rows": rows}


HELD_AT_S = (1.0, 5.0, 20.0)


def held_error_response(form: str, alpha: float, method: str, options: Mapping[str, Any],
                        k: float = K_PER_S, times_s: Sequence[float] = HELD_AT_S) -> list[float]:
    """The second-layer signal ``/ k^2`` at ``times_s`` after a unit step of ``e`` held from
    t = 0 (``e' `` a unit impulse), with the streaming operators themselves: a position error
    that the surface keeps "seeing" gives ~1, a forgotten one tends to 0."""
    if alpha == 1.0:
        return [1.0 for _ in times_s]
    steps = round(max(times_s) / DT_S) + 1
    wanted = {round(t / DT_S): t for t in times_s}
    if form == "derivative":
        orders, weights = (alpha, -alpha), (1.0, k * k)
        constant = 0.0
    else:
        orders, weights = (2.0 * alpha - 1.0, alpha - 1.0), (1.0, 2.0 * k)
        constant = k * k
    ops = [make_operator(order, DT_S, method, **dict(options)) for order in orders]
    out = {}
    for n in range(steps):
        ed = 1.0 / DT_S if n == 0 else 0.0
        value = sum(w * op.step(ed) for w, op in zip(weights, ops, strict=True)) + constant
        if form == "derivative":
            value += 2.0 * k * ed
        if n in wanted:
            out[wanted[n]] = value / (k * k)
    return [out[t] for t in times_s]


def held_document(alphas: Sequence[float] = ALPHAS,
                  operators: Sequence[str] = ("cfe-3", "gl-2s", "gl-20s",
                                              "oustaloup-0.05")) -> dict[str, Any]:
    """:func:`held_error_response` for both second layers, every alpha and operator."""
    rows = []
    for form in FORMS:
        for alpha in alphas:
            for name in ("integer",) if alpha == 1.0 else operators:
                method, options = OPERATORS.get(name, ("cfe", ()))
                rows.append({"form": form, "alpha": alpha, "operator": name,
                             "held": held_error_response(form, alpha, method,
                                                         dict(options))})
    return {"times_s": list(HELD_AT_S), "rows": rows}


def held_table(doc: Mapping[str, Any]) -> str:
    """The held-error responses as a text table."""
    head = ["second layer", "alpha", "operator"] + [f"t = {t:g} s" for t in doc["times_s"]]
    body = [[r["form"], f"{r['alpha']:g}", r["operator"]] + [f"{v:.3f}" for v in r["held"]]
            for r in doc["rows"]]
    return render_table(head, body)


def response_table(doc: Mapping[str, Any]) -> str:
    """The stiffness fractions as a text table."""
    head = ["second layer", "alpha", "operator"] + [f"|H|/k^2 @ {w:g} rad/s"
                                                    for w in doc["probe_rad_s"]]
    body = [[r["form"], f"{r['alpha']:g}", r["operator"]] + [f"{v:.3f}" for v in r["stiffness"]]
            for r in doc["rows"]]
    return render_table(head, body)


def plot_responses(path: Path, alphas: Sequence[float] = ALPHAS) -> Path:
    """Figure: ``|H(w)| / k^2`` for both second layers (rows) and three operators (columns)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    w = np.logspace(-3, math.log10(math.pi / DT_S) - 0.01, 300)
    columns = ("gl-2s", "cfe-3", "oustaloup-0.05")
    fig, axes = plt.subplots(2, len(columns), figsize=(12, 6.5), sharex=True, sharey=True)
    colours = plt.get_cmap("viridis")(np.linspace(0.0, 0.9, len(alphas)))
    for row, form in enumerate(FORMS):
        for col, name in enumerate(columns):
            ax = axes[row][col]
            method, options = OPERATORS[name]
            for colour, alpha in zip(colours, alphas, strict=True):
                ideal = layer_response(form, alpha, "ideal", {}, w)
                ax.loglog(w, np.abs(ideal) / K_PER_S**2, ":", color=colour, lw=1.0)
                if alpha != 1.0:
                    h = layer_response(form, alpha, method, dict(options), w)
                    ax.loglog(w, np.abs(h) / K_PER_S**2, "-", color=colour, lw=1.4,
                              label=f"alpha {alpha:g}")
                else:
                    ax.loglog([], [], ":", color=colour, label="alpha 1 (integer)")
            ax.axvline(1.0 / RUN_S, color="grey", lw=0.6)
            ax.set_title(f"{form}: {name}", fontsize=9)
            ax.grid(True, which="both", lw=0.3)
            ax.set_ylim(1e-3, 1e4)
            if row == 1:
                ax.set_xlabel("w (rad/s)")
            if col == 0:
                ax.set_ylabel("|H| / k^2 (e -> second layer)")
    axes[0][0].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"Second-layer response per subsystem (k = {K_PER_S}; dotted: ideal s^a; grey: "
                 f"1/run = {1.0 / RUN_S:g} rad/s)", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


CHECK_OPERATORS = ("cfe-3", "gl-2s", "gl-20s", "oustaloup-0.05")


def check_jobs(experiments: Sequence[int], preset: str = "paper",
               operators: Sequence[str] = CHECK_OPERATORS) -> list[GridJob]:
    """The closed-loop check: ``preset``'s gains x second layer x operator x experiment."""
    jobs: list[GridJob] = []
    for form in FORMS:
        for name in operators:
            method, options = OPERATORS[name]
            settings = (("second_layer", form), ("fractional", method),
                        ("fractional_options", options))
            jobs.extend(GridJob("fai-hsmc", DeskSetup(experiment=exp, course="paper",
                                                      sensors="ideal"),
                                preset=preset, settings=settings, label=f"{form}/{name}")
                        for exp in experiments)
    return jobs


def run_check(experiments: Sequence[int], *, preset: str = "paper", workers: int = 1,
              quiet: bool = True,
              operators: Sequence[str] = CHECK_OPERATORS) -> dict[str, Any]:
    """Run :func:`check_jobs`; rows of stage-1 ``t_r``, ``e_x`` max and stage-2 ``e_x`` RMSE."""
    jobs = check_jobs(experiments, preset, operators)
    results = run_grid(jobs, workers, None if quiet else stderr_progress("fractional"))
    rows = []
    for res in results:
        rep = res.report
        exp_number = res.job.setup.experiment
        rows.append({"label": res.job.label, "experiment": exp_number,
                     "t_r_s": rep["stage1"]["t_r_s"], "ex1_max_m": rep["stage1"]["ex_max_m"],
                     "ex1_rmse_m": rep["stage1"]["ex_rmse_m"],
                     "ex2_max_m": rep["stage2"]["ex_max_m"],
                     "ex2_rmse_m": rep["stage2"]["ex_rmse_m"], "lost": res.lost,
                     "wall_s": rep["wall_s"]})
    return {"preset": preset, "rows": rows}


def check_table(doc: Mapping[str, Any]) -> str:
    """The closed-loop check as a text table."""
    def f(value: float | None, digits: int = 2) -> str:
        return "n.c." if value is None else f"{value:.{digits}f}"

    head = ["second layer/operator", "exp", "t_r s", "e_x max st1 m", "e_x RMSE st2 m",
            "e_x max st2 m", "desk wall s"]
    body = [[r["label"], str(r["experiment"]), "lost" if r["lost"] else f(r["t_r_s"]),
             f(r["ex1_max_m"]), f(r["ex2_rmse_m"], 3), f(r["ex2_max_m"], 3), f(r["wall_s"], 1)]
            for r in doc["rows"]]
    return render_table(head, body)
