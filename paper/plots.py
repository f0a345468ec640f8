"""Figures like the paper's Fig. 6-9: trajectory error, pendulum error, speed and control signal.

Pure plotting of :class:`~paper.indicators.Trace` objects to a PNG (matplotlib, Agg).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from paper.indicators import Trace


def plot_traces(
    traces: Mapping[str, Trace],
    path: str | Path,
    *,
    title: str = "",
    features_s: Sequence[float] = (),
) -> Path:
    """Write a 4-panel PNG comparing ``traces`` (label -> trace); returns the path.

    ``features_s`` marks the times at which the course features were reached."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, 1, figsize=(8.0, 9.0), sharex=True)
    for label, trace in traces.items():
        t = trace.t_s
        speed = np.gradient(trace.x_m, t) if len(t) > 1 else np.zeros_like(t)
        axes[0].plot(t, trace.x_ref_m - trace.x_m, label=label, lw=1.0)
        axes[1].plot(t, np.degrees(trace.phi_ref_rad - trace.phi_rad), label=label, lw=1.0)
        axes[2].plot(t, speed, label=label, lw=1.0)
        axes[3].plot(t, trace.torque_nm, label=label, lw=0.8)
    labels = ("e_x (m)", "e_phi (deg)", "speed (m/s)", "torque (N m)")
    for axis, label in zip(axes, labels, strict=True):
        axis.set_ylabel(label)
        axis.grid(True, alpha=0.3)
        for t_feature in features_s:
            axis.axvline(t_feature, color="grey", lw=0.6, ls=":")
    axes[0].legend(loc="upper right", fontsize="small")
    axes[-1].set_xlabel("time (s)")
    if title:
        fig.suptitle(title)
    return save_figure(fig, path, dpi=110)


def save_figure(fig: Any, path: str | Path, *, dpi: int) -> Path:
    """Lay ``fig`` out, write it as a PNG at ``path`` (parents created), close it; the path."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
