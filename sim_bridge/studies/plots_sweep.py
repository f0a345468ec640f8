"""The robustness study against speed: failure rate and metric means per controller (Agg PNG).

Input is the ``cells`` list of ``spherepilot-sim robustness --json`` (plain dicts), so the
figure can be redrawn from a saved document.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from paper.plots import save_figure

_PANELS = (("failure_rate", "failure rate"), ("t_r_s", "t_r (s), converged runs"),
           ("ex_rmse1_m", "stage-1 e_x RMSE (m)"), ("tau_tv_nm_per_s", "tau TV (N m/s)"))
_STYLES = {"plant": "-", "noise": "--", "combined": ":"}


def plot_speed_sweep(cells: Sequence[Mapping[str, Any]], path: str | Path) -> Path:
    """A 2x2 PNG: per controller (colour) and family (solid plant, dashed noise, dotted
    combined), the failure rate and the mean of t_r, stage-1 e_x RMSE and tau TV against
    speed, with the 10-90 % band shaded. Returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(9.0, 6.5), sharex=True)
    lines = sorted({(c["family"], c["controller"]) for c in cells})
    controllers = list(dict.fromkeys(c["controller"] for c in cells))
    for axis, (key, label) in zip(axes.ravel(), _PANELS, strict=True):
        for family, controller in lines:
            mine = sorted((c for c in cells if c["family"] == family
                           and c["controller"] == controller), key=lambda c: c["speed_mps"])
            colour = f"C{controllers.index(controller)}"
            v = [c["speed_mps"] for c in mine]
            if key == "failure_rate":
                axis.plot(v, [c[key] for c in mine], _STYLES.get(family, ":"), color=colour,
                          marker="o", ms=3, label=f"{controller} ({family})")
                continue
            keep = [c for c in mine if c[key]["mean"] is not None]
            vs = [c["speed_mps"] for c in keep]
            axis.plot(vs, [c[key]["mean"] for c in keep], _STYLES.get(family, ":"),
                      color=colour, marker="o", ms=3)
            axis.fill_between(vs, [c[key]["p10"] for c in keep], [c[key]["p90"] for c in keep],
                              color=colour, alpha=0.12, lw=0)
        axis.set_ylabel(label)
        axis.grid(True, alpha=0.3)
    axes[0][0].legend(fontsize="x-small")
    for axis in axes[-1]:
        axis.set_xlabel("reference speed (m/s)")
    fig.suptitle("Robustness against speed (solid: plant/course perturbed, dashed: sensor "
                 "noise, dotted: both)", fontsize="medium")
    return save_figure(fig, path, dpi=100)
