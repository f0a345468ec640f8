"""Why the paper's pendulum swings 3-4 times less in stage 1 (issue 15, docs/fractional.md s. 5).

On the desk the pendulum leans 0.6-1.1 rad in stage 1 against the paper's 0.23-0.31 rad. Four
candidate explanations, each a knob between the controller and the robot
(:class:`ShapedController`, the controller itself unchanged):

- ``accel``: the SPEED reference starts with an acceleration limit ``a`` (m/s^2) instead of the
  step of ``x_d' = v``: ``v_r' = a`` until ``v_r = v``, ``xdd_r = v_r'``; the position
  reference stays ``x_d = v t`` (a ramped position reference would lag ``v t`` by
  ``v^2 / (2a)`` for ever, and the paper's runs converge to ``v t``).
- ``smooth``: the controller sees the state through a first-order low-pass of time constant
  ``T`` (s) on ``x, x', phi, phi'`` (a smoothing of the measurements).
- ``torque``: the motor torque is limited to ``+-tau_max`` (N m) after the controller (an
  actuator weaker than the 8 N m assumed; the controller does not know).
- ``lean``: beyond ``|phi| > phi_max`` (rad) the torque that would lean the pendulum further is
  limited to the holding torque ``m3 g L sin(phi_max)`` (a lean limiter).

The table: per knob value and controller, stage-1 ``e_phi max``, ``t_r``, ``e_x max`` and
``e_x RMSE`` of experiments 1 / 2 / 3 (desk, harsh course, ideal sensing), beside the paper's.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, cast

from onboard.control.base import Controller, Diagnostics, clamp
from onboard.model import BYQ_GS
from onboard.msgs import PlanarState, Reference

GRAVITY_M_S2 = 9.80665

KNOBS: tuple[tuple[str, tuple[float, ...]], ...] = (
    ("accel", (3.0, 2.0, 1.5, 1.0, 0.75)),
    ("smooth", (0.02, 0.05, 0.1, 0.2)),
    ("torque", (4.0, 3.0, 2.5, 2.0)),
    ("lean", (0.5, 0.35, 0.25, 0.2)),
)
"""Knob -> values (units: accel m/s^2, smooth s, torque N m, lean rad)."""
KNOB_UNITS = {"accel": "m/s^2", "smooth": "s", "torque": "N m", "lean": "rad"}
INDICATORS = (("ephi_max_rad", "e_phi max st1 (rad)", 3), ("t_r_s", "t_r (s)", 2),
              ("ex_max_m", "e_x max st1 (m)", 2), ("ex_rmse_m", "e_x RMSE st1 (m)", 2))


@dataclass(frozen=True, slots=True)
class Knob:
    """One knob setting (``value`` None: the plain desk)."""

    name: str = "none"
    value: float | None = None

    def label(self) -> str:
        if self.value is None:
            return "none (desk as built)"
        return f"{self.name} {self.value:g} {KNOB_UNITS[self.name]}"


class ShapedController:
    """``inner`` with one knob of the module docstring between it and the robot."""

    def __init__(self, inner: Controller, knob: Knob) -> None:
        self.inner = inner
        self.knob = knob
        self.name = inner.name
        self._hold_nm = BYQ_GS.pendulum_mass_kg * GRAVITY_M_S2 * BYQ_GS.arm_m
        self._v_r = 0.0
        self._seen: tuple[float, float, float, float] | None = None

    def reset(self) -> None:
        self.inner.reset()
        self._v_r, self._seen = 0.0, None

    def _reference(self, reference: Reference, dt_s: float) -> Reference:
        if self.knob.name != "accel" or self.knob.value is None:
            return reference
        accel = self.knob.value
        step = clamp(reference.xd_m_s - self._v_r, -accel * dt_s, accel * dt_s)
        self._v_r += step
        return Reference(reference.x_m, self._v_r, step / dt_s if dt_s > 0.0 else 0.0)

    def _state(self, state: PlanarState, dt_s: float) -> PlanarState:
        if self.knob.name != "smooth" or self.knob.value is None:
            return state
        raw = (state.x_m, state.xd_m_s, state.phi_rad, state.phid_rad_s)
        if self._seen is None:
            self._seen = raw
        else:
            gain = dt_s / (self.knob.value + dt_s)
            x, xd, phi, phid = (s + gain * (r - s) for s, r in zip(self._seen, raw, strict=True))
            self._seen = (x, xd, phi, phid)
        return PlanarState(*self._seen)

    def _torque(self, tau_nm: float, phi_rad: float) -> float:
        if self.knob.value is None:
            return tau_nm
        if self.knob.name == "torque":
            return clamp(tau_nm, -self.knob.value, self.knob.value)
        if self.knob.name == "lean" and abs(phi_rad) > self.knob.value:
            hold = self._hold_nm * math.sin(self.knob.value)
            return min(tau_nm, hold) if phi_rad > 0.0 else max(tau_nm, -hold)
        return tau_nm

    def step(self, state: PlanarState, reference: Reference,
             dt_s: float) -> tuple[float, Diagnostics]:
        tau, diag = self.inner.step(self._state(state, dt_s), self._reference(reference, dt_s),
                                    dt_s)
        return self._torque(tau, state.phi_rad), diag


def knob_settings() -> list[Knob]:
    """The plain desk, then every knob value of :data:`KNOBS`."""
    return [Knob()] + [Knob(name, v) for name, values in KNOBS for v in values]


def run_excursion(gains: Mapping[str, Any], experiments: Sequence[int] = (1, 2, 3),
                  ) -> list[dict[str, Any]]:
    """One row per (knob setting, controller): stage-1 indicators per experiment.
    ``gains``: label -> (controller name, :class:`~sim_bridge.desk.grid.Gains`)."""
    from onboard.control.registry import make_controller
    from sim_bridge.desk.experiment import DeskSetup, run_experiment

    rows = []
    for knob in knob_settings():
        for label, (controller, g) in gains.items():
            per_exp = {}
            for exp in experiments:
                inner = make_controller(controller, preset=g.preset, settings=dict(g.settings))
                run = run_experiment(ShapedController(inner, knob), DeskSetup(experiment=exp))
                stage1 = cast(dict[str, Any], run.report["stage1"])
                per_exp[exp] = {key: (None if run.lost else stage1[key])
                                for key, _, _ in INDICATORS}
            rows.append({"knob": knob.name, "value": knob.value, "label": knob.label(),
                         "controller": label, "experiments": per_exp})
    return rows


def misfit(row: Mapping[str, Any], paper: Mapping[int, Mapping[str, float]]) -> float | None:
    """Mean ``|ln(ours / paper)|`` over the four indicators and the experiments (None if a run
    did not converge or the paper has no value)."""
    terms = []
    for exp, ours in row["experiments"].items():
        for key, _, _ in INDICATORS:
            o, p = ours.get(key), paper.get(int(exp), {}).get(key)
            if o is None or p is None or o <= 0.0:
                return None
            terms.append(abs(math.log(o / p)))
    return sum(terms) / len(terms) if terms else None
