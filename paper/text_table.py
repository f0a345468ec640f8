"""Plain-text tables, the one renderer of the project: columns padded to their widest cell, two
spaces between columns; :func:`render_table` (the studies, results and Table 5: the first
``left`` columns left-aligned, the others right-aligned, a dashed rule under the head) and
:func:`table` (the ground station's output: numeric columns right-aligned, no rule)."""

from __future__ import annotations

from collections.abc import Sequence


def _widths(rows: Sequence[Sequence[str]]) -> list[int]:
    return [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]


def aligned_line(cells: Sequence[str], widths: Sequence[int], right: Sequence[bool], *,
                 gap: str = "  ") -> str:
    """One table line: each cell padded to its width, right-aligned where ``right`` says."""
    return gap.join(c.rjust(w) if r else c.ljust(w)
                    for c, w, r in zip(cells, widths, right, strict=True)).rstrip()


def render_table(head: Sequence[str], body: Sequence[Sequence[str]], *, left: int = 1,
                 notes: Sequence[str] = ()) -> str:
    """``head`` and ``body`` rows as aligned text, a dashed rule under the head, ``notes``
    appended as lines."""
    rows = [list(head), *(list(r) for r in body)]
    if any(len(r) != len(head) for r in rows):
        raise ValueError("every table row needs as many cells as the head")
    widths = _widths(rows)
    right = [i >= left for i in range(len(head))]
    out = [aligned_line(rows[0], widths, right), "  ".join("-" * w for w in widths)]
    out += [aligned_line(r, widths, right) for r in rows[1:]]
    return "\n".join([*out, *notes])


def table(headers: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """Left-aligned columns (numbers right-aligned) under a header row."""
    cells = [[str(h) for h in headers]] + [[_cell(v) for v in row] for row in rows]
    widths = _widths(cells)
    numeric = [all(_is_number(row[i]) for row in rows) and bool(rows)
               for i in range(len(headers))]
    lines = [aligned_line(cells[0], widths, [False] * len(headers))]
    return "\n".join(lines + [aligned_line(r, widths, numeric) for r in cells[1:]])


def pairs(rows: Sequence[tuple[str, str]]) -> str:
    """``key  value`` lines with the keys in one column."""
    width = max((len(k) for k, _v in rows), default=0)
    return "\n".join(f"{k.ljust(width)}  {v}".rstrip() for k, v in rows)


def _is_number(value: object) -> bool:
    if isinstance(value, str):
        try:
            float(value)
        except ValueError:
            return False
        return True
    return isinstance(value, int | float) and not isinstance(value, bool)


def _cell(value: object) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:g}"
    return "-" if value is None else str(value)


def num(value: float | None, digits: int = 3, missing: str = "—") -> str:
    """``value`` with ``digits`` significant digits, ``missing`` for None."""
    return missing if value is None else f"{value:.{digits}g}"


def fixed(value: float | None, decimals: int = 3, missing: str = "—") -> str:
    """``value`` with an explicit sign and ``decimals`` decimals (``+0.120``), ``missing`` for
    None."""
    return missing if value is None else f"{value:+.{decimals}f}"


def pct_cell(pct: float | None) -> str:
    """Table 5's notation: ``↓10.66%`` F-AIHSMC lower (better), ``↑`` higher, ``—`` undefined."""
    if pct is None:
        return "—"
    if round(pct, 2) == 0.0:
        return "0.00%"
    return f"{'↓' if pct >= 0 else '↑'}{abs(pct):.2f}%"
