"""The indicator table: reports side by side (stage 1, stage 2 and run rows), the published
value beside each (``paper.tables``), as ``spherepilot-gcs run``, ``demo`` and
``spherepilot-sim experiment`` print it."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from paper.text_table import aligned_line

_STATS: tuple[tuple[str, str], ...] = (
    ("ex_max_m", "e_x max (m)"), ("ex_rmse_m", "e_x RMSE (m)"),
    ("ephi_max_rad", "e_phi max (rad)"), ("ephi_rmse_rad", "e_phi RMSE (rad)"),
)
_RECOVERED = ("stage2", "recovered")  # a computed row: features recovered / features
_HEAD_W = 9  # header cells are cut to this (or the widest value) to fit 4 reports + paper
_RUN: tuple[tuple[str, str], ...] = (
    ("converged", "stage 1 converged"), ("tau_max_nm", "tau max (N m)"),
    ("tau_tv_nm_per_s", "tau TV (N m/s)"), ("sim_s", "sim (s)"),
)


def _cell(value: Any, is_time: bool) -> str:
    """``n.c.`` for a convergence time that is ``None``, ``—`` for any other missing value."""
    if value is None:
        return "n.c." if is_time else "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return f"{value:.4g}" if isinstance(value, (int, float)) else str(value)


def _table_rows(names: Sequence[str],
                lost: bool = False) -> list[tuple[str, tuple[str, ...] | None]]:
    """(label, path into a report) per row; ``None`` path = a section heading."""
    rows: list[tuple[str, tuple[str, ...] | None]] = [("stage 1", None)]
    rows += [("  t_r (s)", ("stage1", "t_r_s"))]
    rows += [(f"  {label}", ("stage1", key)) for key, label in _STATS]
    rows += [("stage 2", None)]
    rows += [(f"  t_r {name} (s)", ("stage2", "t_r_s", name)) for name in names]
    if names:  # disturbance recovery, apart from stage 1's convergence
        rows += [(f"  recovered {names[0]}-{names[-1]}", _RECOVERED)]
    rows += [(f"  {label}", ("stage2", key)) for key, label in _STATS]
    rows += [("run", None)] + [(f"  {label}", (key,)) for key, label in _RUN]
    return rows + ([("  lost", ("lost",))] if lost else [])


def _lookup(report: Mapping | None, path: tuple[str, ...]) -> tuple[bool, Any]:
    """(found, value) at ``path`` in a (possibly partial) report."""
    node: Any = report
    for key in path:
        if not isinstance(node, Mapping) or key not in node:
            return False, None
        node = node[key]
    return True, node


def format_table(reports: Sequence[Mapping], paper: Mapping | None = None, *,
                 share_paper: bool = False) -> str:
    """Indicator reports side by side, one column each, stage 1, stage 2 and run rows.

    With ``paper`` (the mapping of ``paper.paper_results()``, keyed ``(experiment, controller)``)
    the published value stands beside each report; with ``share_paper``, once after consecutive
    reports of the same experiment and controller (telemetry and truth of one run). ``n.c.`` =
    not converged (or a feature never reached), ``—`` = not available. A ``lost`` row appears
    when a report says whether the robot was lost. The band of every report is printed under
    the table.
    """
    keys = [(r.get("experiment"), r.get("controller")) for r in reports]
    refs = [None if paper is None else paper.get(key) for key in keys]
    beside = [paper is not None and not (share_paper and i + 1 < len(keys)
                                         and keys[i + 1] == key) for i, key in enumerate(keys)]
    names: list[str] = []  # the features the runs' course has (a flat course: none)
    for report in reports:
        names += [n for n in report.get("stage2", {}).get("t_r_s", {}) if n not in names]
    head: list[list[str]] = [[], [], []]
    for r, ref_col in zip(reports, beside, strict=True):
        head[0] += [str(r.get("controller") or "?")] + ([""] if ref_col else [])
        head[1] += [f"exp {r.get('experiment', '?')}"] + ([""] if ref_col else [])
        head[2] += [str(r.get("source", ""))] + (["paper"] if ref_col else [])
    body: list[tuple[str, list[str]]] = []
    for label, path in _table_rows(names, lost=any("lost" in r for r in reports)):
        cells: list[str] = []
        if path == _RECOVERED:
            for r, ref, ref_col in zip(reports, refs, beside, strict=True):
                cells += [_recovered(r, names)] + ([_recovered(ref, names)] if ref_col else [])
        elif path is not None:
            for r, ref, ref_col in zip(reports, refs, beside, strict=True):
                for src in [r, ref] if ref_col else [r]:
                    found, value = _lookup(src, path)
                    cells.append(_cell(value, found and "t_r_s" in path))
        body.append((label, cells))
    width = max([7, *(min(len(c), _HEAD_W) for row in head for c in row),
                 *(len(c) for _, cs in body for c in cs)])
    head = [[c if len(c) <= width else c[: width - 1] + "…" for c in row] for row in head]
    label_w = max(len(label) for label, _ in body)

    def line(label: str, cells: Sequence[str]) -> str:
        return aligned_line([label, *cells], [label_w, *(width for _ in cells)],
                            [False, *(True for _ in cells)], gap=" ")

    out = [line("", row) for row in head] + [line(label, cells) for label, cells in body]
    for band in dict.fromkeys(
        f"band: |e_x| <= {r.get('band', {}).get('eps_x_m')} m held for "
        f"{r.get('band', {}).get('hold_s')} s" for r in reports
    ):
        out.append(band)
    out += [line for line in dict.fromkeys(_setup_line(r) for r in reports) if line]
    out.append("n.c. = not converged (or feature not reached); — = not available")
    return "\n".join(out)


def _recovered(report: Mapping | None, names: Sequence[str]) -> str:
    """``2/3``: the course features after which the run re-entered the band."""
    found, times = _lookup(report, ("stage2", "t_r_s"))
    if not found or not isinstance(times, Mapping):
        return "—"
    return f"{sum(times.get(n) is not None for n in names)}/{len(names)}"


def _setup_line(report: Mapping) -> str:
    """What a column ran: controller, preset and variant (settings changed from the preset),
    course; empty when the report does not say (telemetry of another vehicle)."""
    parts = [f"preset {report['preset']}"] if report.get("preset") else []
    variant = report.get("variant")
    if isinstance(variant, Mapping) and variant:
        parts.append("variant " + ", ".join(f"{k}={v}" for k, v in sorted(variant.items())))
    if report.get("course"):
        parts.append(f"course {report['course']}")
    if not parts:
        return ""
    return f"{report.get('controller') or '?'} exp {report.get('experiment', '?')} " \
        f"({report.get('source', '')}): " + ", ".join(parts)
