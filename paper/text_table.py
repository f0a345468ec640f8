"""Plain-text tables: columns padded to their widest cell, the first ``left`` columns
left-aligned and the others right-aligned (numbers), two spaces between columns."""

from __future__ import annotations

from collections.abc import Sequence


def render_table(head: Sequence[str], body: Sequence[Sequence[str]], *, left: int = 1,
                 notes: Sequence[str] = ()) -> str:
    """``head`` and ``body`` rows as aligned text, a dashed rule under the head, ``notes``
    appended as lines."""
    rows = [list(head), *(list(r) for r in body)]
    if any(len(r) != len(head) for r in rows):
        raise ValueError("every table row needs as many cells as the head")
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]

    def line(cells: Sequence[str]) -> str:
        return "  ".join(c.ljust(w) if i < left else c.rjust(w)
                         for i, (c, w) in enumerate(zip(cells, widths, strict=True))).rstrip()

    out = [line(rows[0]), "  ".join("-" * w for w in widths)]
    out += [line(r) for r in rows[1:]]
    return "\n".join([*out, *notes])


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
