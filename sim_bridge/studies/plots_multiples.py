"""Small-multiples figures: one panel per run against a reference run (matplotlib, Agg).

For ablations, where a dozen overlaid curves would be unreadable.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from paper.indicators import Trace
from paper.plots import save_figure


def plot_error_multiples(base: Trace, traces: Mapping[str, Trace], path: str | Path, *,
                         title: str = "", columns: int = 3) -> Path:
    """A PNG with one ``e_x(t)`` panel per entry of ``traces`` (label -> trace), the ``base``
    run in grey behind each; shared axes scaled to the base (1.5 x its range). A run leaving
    that scale is clipped and its largest ``|e_x|`` printed in the panel. Returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = max(1, len(traces))
    cols = min(columns, n)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.1 * rows + 0.6),
                             sharex=True, sharey=True, squeeze=False)
    flat = axes.ravel()
    base_err = base.x_ref_m - base.x_m
    finite = base_err[np.isfinite(base_err)]
    span = max(0.1, float(np.max(np.abs(finite)))) if finite.size else 1.0
    lo, hi = 1.5 * min(-0.1 * span, float(np.min(finite, initial=0.0))), \
        1.5 * max(0.1 * span, float(np.max(finite, initial=0.0)))
    for axis, (label, trace) in zip(flat, traces.items(), strict=False):
        err = trace.x_ref_m - trace.x_m
        axis.plot(base.t_s, base_err, color="0.7", lw=1.0)
        axis.plot(trace.t_s, np.clip(err, lo, hi), color="C0", lw=1.0)
        axis.set_title(label, fontsize="small")
        axis.set_ylim(lo, hi)
        axis.grid(True, alpha=0.3)
        peak = float(np.nanmax(np.abs(err))) if np.any(np.isfinite(err)) else math.inf
        if not lo <= -peak or peak > hi:
            axis.text(0.02, 0.05, f"off scale: max |e_x| {peak:.3g} m", fontsize="x-small",
                      transform=axis.transAxes, color="C3")
    for axis in flat[len(traces):]:
        axis.set_visible(False)
    for axis in axes[-1]:
        axis.set_xlabel("time (s)")
    if title:
        fig.suptitle(title, fontsize="medium")
    return save_figure(fig, path, dpi=100)
