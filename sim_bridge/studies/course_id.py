"""The paper's course identified from its stage-2 figures (issue 15, docs/fractional.md s. 5).

The feature heights and the sponge of docs/paper.md section 7 are estimates. This fits them by
bounded least squares (``scipy.optimize.least_squares``, trust-region reflective) over the
published stage-2 indicators of Tables 2-4: for each of the paper's three controllers in each
experiment, ``e_x max``, ``e_phi max`` and the convergence time after D1, D2 and D3. The runs
are desk runs with ideal sensing on :meth:`Course.paper` built from the parameter vector

    p = (D1 height m, D3 height m, D1 top length m, sponge thickness m,
         log10 foam stiffness scale, log10 foam damping scale)

Residuals (45 of them, equal weights):

    r_max = ln(sim / paper)                            e_x max, e_phi max (scale-free)
    r_t   = (min(t_sim, T_CAP) - min(t_paper, T_CAP)) / 1 s    t_r per disturbance
                                                       (not converged counts as T_CAP)

The controllers carry the paper's own gains where the paper gives them: F-AIHSMC
``paper-alpha1`` (the paper's gains, alpha = 1 and the corrections of docs/paper.md section 9:
the paper's alpha = 0.65 does not converge in stage 1 here, so the stage-2 figures would not
be the paper's situation); HSMC and AHSMC ``default`` (the reconstruction: the paper gives
neither law nor gains for them). Not the tuned gains of docs/gains: those are ours, not the
paper's robot's. Uncertainty: ``sigma = sqrt(diag(s^2 (J^T J)^+))`` in log10 of each
parameter, ``s^2 = 2 cost / (m - n)``
with ``J`` the Jacobian at the optimum (finite differences), and the spread over the starts.

``python -m sim_bridge.studies.course_id [--out docs/course-identified.json] [--max-nfev N]``
(one worker; a few minutes).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim_bridge.desk.experiment import DeskSetup
from sim_bridge.desk.grid import GridJob, run_grid
from sim_bridge.plant.course import Course

PaperController = tuple[str, str, str]
PAPER_CONTROLLERS: tuple[PaperController, ...] = (
    ("F-AIHSMC", "fai-hsmc", "paper-alpha1"),
    ("AHSMC", "ahsmc", "default"),
    ("HSMC", "hsmc", "default"),
)
"""(paper name, our controller, preset): the paper's gains where it gives them."""
FITTED_CONTROLLERS = tuple(name for name, _, _ in PAPER_CONTROLLERS)
EXPERIMENTS = (1, 2, 3)
DISTURBANCES = ("D1", "D2", "D3")
T_CAP_S = 3.0
"""A convergence time counts at most this much (not converged = this)."""
T_SCALE_S = 1.0


STEP_LOG10 = 0.05
"""Forward-difference step of the Jacobian, in log10 of every parameter (12 %)."""


@dataclass(frozen=True, slots=True)
class CourseParameter:
    """One entry of the parameter vector: course keyword, bounds and start (harsh course).
    The optimiser sees its log10 (every parameter is positive; relative steps)."""

    name: str
    low: float
    high: float
    start: float

    def to_value(self, coordinate: float) -> float:
        return float(10.0 ** coordinate)

    def to_coordinate(self, value: float) -> float:
        return math.log10(value)


PARAMETERS: tuple[CourseParameter, ...] = (
    CourseParameter("ramp_height_m", 0.001, 0.040, 0.030),
    CourseParameter("d3_height_m", 0.001, 0.040, 0.030),
    CourseParameter("d1_top_length_m", 0.05, 1.0, 0.20),
    CourseParameter("sponge_thickness_m", 0.001, 0.040, 0.030),
    CourseParameter("foam_stiffness_scale", 0.03, 30.0, 1.0),
    CourseParameter("foam_damping_scale", 0.03, 30.0, 1.0),
)


def course_of(values: Mapping[str, float], name: str = "candidate") -> Course:
    """The paper's course layout with the parameter ``values`` (keywords of Course.paper)."""
    return Course.paper(name=name, **dict(values))


def paper_targets() -> dict[tuple[int, str], dict[str, Any]]:
    """Published stage 2 per (experiment, paper controller): ex_max, ephi_max, t_r per D."""
    from paper.tables import paper_results

    published = paper_results()
    return {(exp, paper_name): published[(exp, controller)]["stage2"]
            for exp in EXPERIMENTS for paper_name, controller, _ in PAPER_CONTROLLERS}


def stage2_reports(values: Mapping[str, float],
                   controllers: Sequence[str] = FITTED_CONTROLLERS,
                   ) -> dict[tuple[int, str], dict[str, Any]]:
    """Our stage-2 indicators per (experiment, paper controller) on the course ``values``."""
    course = course_of(values)
    jobs = [GridJob(ctl, DeskSetup(experiment=exp, course=course), preset=preset,
                    label=paper_name)
            for exp in EXPERIMENTS for paper_name, ctl, preset in PAPER_CONTROLLERS
            if paper_name in controllers]
    return {(r.job.setup.experiment, r.job.label): r.report["stage2"]
            for r in run_grid(jobs, workers=1)}


def _capped(t: float | None) -> float:
    return T_CAP_S if t is None or not math.isfinite(t) else min(t, T_CAP_S)


def residuals(ours: Mapping[tuple[int, str], Any],
              paper: Mapping[tuple[int, str], Any]) -> list[tuple[str, float]]:
    """Named residuals (module docstring), in a fixed order."""
    out = []
    for key in sorted(paper):
        p, o = paper[key], ours[key]
        tag = f"exp{key[0]} {key[1]}"
        for indicator in ("ex_max_m", "ephi_max_rad"):
            out.append((f"{tag} {indicator}",
                        math.log(max(o[indicator], 1e-6) / p[indicator])))
        for d in DISTURBANCES:
            t_ours = (o.get("t_r_s") or {}).get(d)
            t_paper = (p.get("t_r_s") or {}).get(d)
            out.append((f"{tag} t_r {d}", (_capped(t_ours) - _capped(t_paper)) / T_SCALE_S))
    return out


def _values(coordinates: Sequence[float] | np.ndarray) -> dict[str, float]:
    return {p.name: p.to_value(float(c)) for p, c in zip(PARAMETERS, coordinates, strict=True)}


def identify(starts: Sequence[Mapping[str, float]], max_nfev: int,
             controllers: Sequence[str] = FITTED_CONTROLLERS,
             log: Any = None) -> dict[str, Any]:
    """Least squares from each start over the stage 2 of the paper's ``controllers``; the best
    fit with its uncertainty and residuals."""
    from scipy.optimize import least_squares

    paper = {k: v for k, v in paper_targets().items() if k[1] in controllers}
    evaluations = [0]
    memo: dict[bytes, np.ndarray] = {}

    def fun(coordinates: np.ndarray) -> np.ndarray:
        key = np.asarray(coordinates, dtype=float).tobytes()
        if key in memo:
            return memo[key]
        evaluations[0] += 1
        r = residuals(stage2_reports(_values(coordinates), controllers), paper)
        vector = np.array([v for _, v in r])
        memo[key] = vector
        if log is not None:
            log(f"eval {evaluations[0]}: cost {0.5 * float(vector @ vector):.3f} "
                + " ".join(f"{v:.4g}" for v in _values(coordinates).values()))
        return vector

    def jac(coordinates: np.ndarray) -> np.ndarray:
        """Forward differences of STEP_LOG10, stepping inwards at an upper bound."""
        f0 = fun(coordinates)
        columns = []
        for i in range(coordinates.size):
            h = STEP_LOG10 if coordinates[i] + STEP_LOG10 <= high[i] else -STEP_LOG10
            shifted = coordinates.copy()
            shifted[i] += h
            columns.append((fun(shifted) - f0) / h)
        return np.column_stack(columns)

    low = np.array([p.to_coordinate(p.low) for p in PARAMETERS])
    high = np.array([p.to_coordinate(p.high) for p in PARAMETERS])
    fits = []
    for start in starts:
        x0 = np.clip([p.to_coordinate(start[p.name]) for p in PARAMETERS], low, high)
        fit = least_squares(fun, x0, jac=jac, bounds=(low, high), max_nfev=max_nfev,
                            x_scale=high - low)
        fits.append(fit)
    best = min(fits, key=lambda f: f.cost)
    m, n = best.fun.size, best.x.size
    s2 = 2.0 * best.cost / max(m - n, 1)
    cov = s2 * np.linalg.pinv(best.jac.T @ best.jac)
    sigma = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    sigma[np.linalg.norm(best.jac, axis=0) < 1e-9] = np.nan  # no effect: not identified
    names = [name for name, _ in residuals(stage2_reports(_values(best.x), controllers),
                                           paper)]
    return {
        "parameters": {p.name: {"value": p.to_value(x),
                                "sigma": None if math.isnan(sd) else float(sd),
                                "sigma_of": "log10",
                                "bounds": [p.low, p.high],
                                "at_bound": bool(np.isclose(x, lo) or np.isclose(x, hi))}
                       for p, x, sd, lo, hi in zip(PARAMETERS, best.x, sigma, low, high,
                                                   strict=True)},
        "starts": [{"start": dict(s), "cost": float(f.cost), "x": _values(f.x),
                    "nfev": int(f.nfev)} for s, f in zip(starts, fits, strict=True)],
        "cost": float(best.cost),
        "cost_at_harsh": 0.5 * float(np.sum(fun(np.array(
            [p.to_coordinate(p.start) for p in PARAMETERS])) ** 2)),
        "residuals": dict(zip(names, (float(v) for v in best.fun), strict=True)),
        "evaluations": evaluations[0],
        "controllers": [{"paper": a, "controller": b, "preset": c}
                        for a, b, c in PAPER_CONTROLLERS if a in controllers],
    }


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sim_bridge.studies.course_id",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="docs/course-identified.json")
    parser.add_argument("--max-nfev", type=int, default=8,
                        help="least-squares iterations per start (each costs 1 + 6 runs of 9)")
    parser.add_argument("--controllers", nargs="+", default=list(FITTED_CONTROLLERS),
                        choices=FITTED_CONTROLLERS)
    parser.add_argument("--starts", nargs="+", default=["harsh", "gentle"],
                        choices=["harsh", "gentle"])
    args = parser.parse_args(argv)
    harsh = {p.name: p.start for p in PARAMETERS}
    gentle = {**harsh, "ramp_height_m": 0.005, "d3_height_m": 0.005,
              "sponge_thickness_m": 0.005}
    started = time.perf_counter()
    starts = {"harsh": harsh, "gentle": gentle}
    document = identify([starts[s] for s in args.starts], args.max_nfev, args.controllers,
                        log=lambda line: print(line, flush=True))
    document["wall_s"] = round(time.perf_counter() - started, 1)
    with open(args.out, "w", encoding="utf-8") as handle:
        json.dump(document, handle, indent=1)
        handle.write("\n")
    print(json.dumps(document["parameters"], indent=1))
    print(f"cost {document['cost']:.3f} (harsh {document['cost_at_harsh']:.3f}); "
          f"{document['evaluations']} evaluations, {document['wall_s']} s; written {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
