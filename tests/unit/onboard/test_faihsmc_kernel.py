"""F-AIHSMC's compiled step (FAI_IMPL 1) against its Python form (FAI_IMPL 0): fed the same
states, the same torque and the same internals (the diagnostics: S, S_i, S_i', mu_i, eta_i,
the raw torque...), bit for bit, over desk runs through D1-D3
(saturation, the adaptive laws, a restart) and on states far from the reference; for the
integer chain (alpha = 1) and the fractional ones (both second layers, CFE, Oustaloup, GL)."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from onboard import model_kernel
from onboard.control.faihsmc import PRESETS, FaiHsmc, config_with
from onboard.control.faihsmc_kernel import supported
from onboard.model_kernel import use_writable_cache_dir
from onboard.msgs import PlanarState, Reference
from sim_bridge.desk.experiment import DeskSetup, run_experiment


class TwinController:
    """The compiled and the Python F-AIHSMC stepped alike; the compiled one's torque drives."""

    name = "fai-hsmc"

    def __init__(self, preset: str = "default", **settings: Any) -> None:
        config = PRESETS[preset]
        self.compiled = FaiHsmc(config_with(config, implementation="compiled", **settings))
        self.python = FaiHsmc(config_with(config, implementation="python", **settings))
        assert self.compiled._kernel is not None and self.python._kernel is None
        self.steps = 0
        self.saturated = 0

    def reset(self) -> None:
        self.compiled.reset()
        self.python.reset()

    def step(self, state: PlanarState, reference: Reference, dt_s: float) -> tuple[float, Any]:
        got, want = self.compiled.step(state, reference, dt_s), self.python.step(state,
                                                                                 reference, dt_s)
        assert got == want, (self.steps, state, reference)  # torque and every diagnostic
        self.steps += 1
        self.saturated += got[1].get("sat", 0.0) == 1.0
        return got


@pytest.mark.parametrize(("preset", "experiment", "settings"), [
    ("default", 3, {}), ("paper-alpha1", 1, {}), ("default", 2, {"feedforward": "off"}),
    ("fractional", 3, {}), ("fractional", 1, {"fractional": "gl"}),
    ("fractional", 2, {"fractional": "oustaloup", "fractional_options": (("w_low_rad_s", 0.05),)}),
    ("paper", 1, {}), ("paper", 2, {"second_layer": "d-alpha", "feedforward": "off"}),
    ("paper-printed", 3, {}), ("paper-printed", 1, {"alpha": 1.0}),
    ("default", 3, {"adaptation": "printed"}), ("default", 2, {"adaptation": "off"}),
])
def test_desk_runs_are_bit_identical(preset: str, experiment: int,
                                     settings: dict[str, Any]) -> None:
    twin = TwinController(preset, **settings)
    run = run_experiment(twin, DeskSetup(experiment=experiment))  # type: ignore[arg-type]
    assert twin.steps == run.trace.t_s.size > 9000


def test_the_printed_reading_is_bit_identical_until_the_robot_falls() -> None:
    twin = TwinController("fractional", torque_solve="previous", feedforward="printed")
    run = run_experiment(twin, DeskSetup(experiment=1))  # type: ignore[arg-type]
    assert twin.steps == run.trace.t_s.size > 200 and twin.saturated > 200


@pytest.mark.parametrize(("preset", "settings"), [
    ("default", {}), ("fractional", {}), ("paper", {"fractional": "gl",
                                                    "fractional_options": (("memory_s", 0.5),)}),
    ("paper-printed", {}), ("paper-printed", {"alpha": 1.0, "adaptation": "off"}),
])
def test_far_states_restarts_and_bad_input_are_bit_identical(preset: str,
                                                              settings: dict[str, Any]) -> None:
    twin = TwinController(preset, **settings)
    rng = np.random.default_rng(3)
    for k in range(3000):
        if k % 700 == 0:
            twin.reset()
        x, xd, phi, phid = rng.normal(0.0, (2.0, 3.0, 0.8, 4.0))
        dt_s = 0.002 if k < 2000 else 0.001  # a new period restarts the chains
        twin.step(PlanarState(x, xd, phi, phid), Reference(0.01 * k, 3.0, 0.0), dt_s)
    assert twin.saturated > 100
    for bad in (math.nan, math.inf):
        twin.step(PlanarState(bad, 0.0, 0.0, 0.0), Reference(0.0, 3.0, 0.0), 0.002)
    twin.step(PlanarState(0.0, 0.0, 0.0, 0.0), Reference(0.0, 3.0, 0.0), 0.0)
    for controller in (twin.compiled, twin.python):  # phid**2 overflows: both raise alike
        with pytest.raises(OverflowError):
            controller.step(PlanarState(0.0, 0.0, 0.0, 1e200), Reference(0.0, 3.0, 0.0), 0.002)
    twin.step(PlanarState(0.1, 3.0, 0.2, 0.0), Reference(0.1, 3.0, 0.0), 0.002)  # unchanged


def test_every_preset_is_compiled_and_sign_switching_is_not() -> None:
    for preset in PRESETS:
        assert supported(PRESETS[preset]) and FaiHsmc(PRESETS[preset])._kernel is not None
    for preset in ("default", "fractional"):
        assert not supported(config_with(PRESETS[preset], switching="sign"))
        assert FaiHsmc(config_with(PRESETS[preset], implementation="python"))._kernel is None


def test_an_operator_the_python_form_refuses_is_refused_alike() -> None:
    no_memory = config_with(PRESETS["fractional"], fractional="gl", fractional_options=(
        ("memory_s", 0.0),))  # accepted by name, refused by the operator at the first step
    for implementation in ("compiled", "python"):
        controller = FaiHsmc(config_with(no_memory, implementation=implementation))
        with pytest.raises(ValueError, match="GL memory"):
            controller.step(PlanarState(0.0, 0.0, 0.0, 0.0), Reference(0.0, 1.0, 0.0), 0.002)


def test_the_kernel_cache_goes_where_it_can_be_written(monkeypatch: pytest.MonkeyPatch) -> None:
    env = {"HOME": "/home/spherepilot"}
    use_writable_cache_dir(env)  # the package's own directory is writable here: numba's
    assert "NUMBA_CACHE_DIR" not in env
    monkeypatch.setattr(model_kernel.os, "access", lambda path, mode: False)
    use_writable_cache_dir(env)  # an installed wheel, no home: the temp dir
    assert Path(env["NUMBA_CACHE_DIR"]).parent == Path(tempfile.gettempdir())
    explicit = {"NUMBA_CACHE_DIR": "/somewhere"}
    use_writable_cache_dir(explicit)
    assert explicit == {"NUMBA_CACHE_DIR": "/somewhere"}
