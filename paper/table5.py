"""The paper's Table 5: F-AIHSMC's improvement over each baseline, per experiment and indicator.

For an indicator where lower is better (every one here), the improvement over a baseline is
``(baseline - fai) / baseline`` in percent: "↓10.66%" means F-AIHSMC is 10.66 % lower (better),
"↑" that it is higher (worse), "—" that it cannot be compared (a run did not converge, the
value is missing or the baseline is 0). Several reports of one (experiment, controller) are
averaged per indicator (``None`` if any of them is ``None``: a run that did not converge).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

FAI = "fai-hsmc"
BASELINE_ORDER = ("ahsmc", "hsmc", "pid")
_STATS = (("ex_max_m", "e_x max"), ("ex_rmse_m", "e_x RMSE"),
          ("ephi_max_rad", "e_phi max"), ("ephi_rmse_rad", "e_phi RMSE"))


def improvement_pct(fai: float | None, baseline: float | None) -> float | None:
    """``(baseline - fai) / baseline * 100`` (positive = F-AIHSMC lower), None if undefined."""
    if fai is None or baseline is None or baseline <= 0.0:
        return None
    return (baseline - fai) / baseline * 100.0


def _mean(values: Sequence[Any]) -> float | None:
    if not values or any(not isinstance(v, (int, float)) or isinstance(v, bool)
                         for v in values):
        return None
    return float(sum(values) / len(values))


def _columns(reports: Sequence[Mapping[str, Any]]) -> list[tuple[str, str, str | None, str]]:
    """(stage, indicator, feature, label) of every compared indicator."""
    features: list[str] = []
    for r in reports:
        features += [f for f in r.get("stage2", {}).get("t_r_s", {}) or {} if f not in features]
    cols: list[tuple[str, str, str | None, str]] = [("stage1", "t_r_s", None, "t_r")]
    cols += [("stage2", "t_r_s", f, f"t_r {f}") for f in features]
    cols += [(stage, key, None, label) for stage in ("stage1", "stage2") for key, label in _STATS]
    cols += [("run", "tau_tv_nm_per_s", None, "tau TV")]
    return cols


def _value(report: Mapping[str, Any], stage: str, key: str, feature: str | None) -> Any:
    node: Any = report if stage == "run" else report.get(stage, {})
    node = node.get(key) if isinstance(node, Mapping) else None
    if feature is not None:
        node = node.get(feature) if isinstance(node, Mapping) else None
    return node


def compare(reports: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One row per (experiment, baseline, indicator): values and ``improvement_pct``."""
    groups: dict[tuple[int, str], list[Mapping[str, Any]]] = {}
    for r in reports:
        groups.setdefault((int(r.get("experiment", 0)), str(r.get("controller", ""))),
                          []).append(r)
    rows: list[dict[str, Any]] = []
    cols = _columns(reports)
    for exp in sorted({e for e, _ in groups}):
        fai = groups.get((exp, FAI))
        if not fai:
            continue
        others = sorted((c for e, c in groups if e == exp and c != FAI),
                        key=lambda c: (BASELINE_ORDER.index(c) if c in BASELINE_ORDER
                                       else len(BASELINE_ORDER), c))
        for base in others:
            for stage, key, feature, _label in cols:
                f = _mean([_value(r, stage, key, feature) for r in fai])
                b = _mean([_value(r, stage, key, feature) for r in groups[(exp, base)]])
                rows.append({"experiment": exp, "baseline": base, "stage": stage,
                             "indicator": key, "feature": feature, "fai": f, "baseline_value": b,
                             "improvement_pct": improvement_pct(f, b)})
    return rows


def _cell(pct: float | None) -> str:
    if pct is None:
        return "—"
    if round(pct, 2) == 0.0:
        return "0.00%"
    return f"{'↓' if pct >= 0 else '↑'}{abs(pct):.2f}%"


def compare_table(reports: Sequence[Mapping[str, Any]]) -> str:
    """Table 5 as text: per experiment and baseline, a stage-1, a stage-2 and a run line."""
    cols = _columns(reports)
    labels = list(dict.fromkeys(label for _s, _k, _f, label in cols))
    body: list[list[str]] = []
    rows = compare(reports)
    pct = {(r["experiment"], r["baseline"], r["stage"], r["indicator"], r["feature"]):
           r["improvement_pct"] for r in rows}
    for exp, base in dict.fromkeys((r["experiment"], r["baseline"]) for r in rows):
        for stage in ("stage1", "stage2", "run"):
            cells = {label: _cell(pct[(exp, base, s, key, feature)])
                     for s, key, feature, label in cols if s == stage}
            body.append([f"{exp}", base, stage.replace("stage", "stage "),
                         *[cells.get(label, "") for label in labels]])
    if not body:
        return "nothing to compare: give F-AIHSMC and at least one baseline of one experiment"
    head = ["exp", "vs", "stage", *labels]
    widths = [max(len(row[i]) for row in [head, *body]) for i in range(len(head))]
    out = ["  ".join(c.ljust(w) if i < 3 else c.rjust(w)
                     for i, (c, w) in enumerate(zip(row, widths, strict=True))).rstrip()
           for row in [head, *body]]
    out.append("F-AIHSMC against the baseline: ↓ = lower (better), ↑ = higher (worse), "
               "— = not comparable (not converged or missing)")
    return "\n".join(out)
