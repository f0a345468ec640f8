"""The second-layer analysis of issue 15 (sim_bridge/studies/fractional.py,
results_generator/band.py)."""

from __future__ import annotations

import numpy as np
import pytest

from paper.indicators import Trace
from results_generator.band import band_document, best_definitions
from sim_bridge.desk.experiment import DeskSetup
from sim_bridge.desk.grid import GridJob, GridResult
from sim_bridge.studies.fractional import K_PER_S, held_error_response, layer_response

W_LOW = np.array([1e-4])


@pytest.mark.parametrize("alpha", [0.5, 0.65, 0.8, 0.9])
def test_given_ideal_operators_then_only_d_alpha_keeps_k2_at_low_frequency(alpha: float) -> None:
    paper = abs(layer_response("derivative", alpha, "ideal", {}, W_LOW)[0])
    mine = abs(layer_response("d-alpha", alpha, "ideal", {}, W_LOW)[0])
    assert paper == pytest.approx(K_PER_S**2 * 1e-4 ** (1.0 - alpha), rel=0.05)
    assert mine == pytest.approx(K_PER_S**2, rel=0.05)


def test_given_alpha_1_then_both_forms_are_the_integer_layer() -> None:
    w = np.array([0.1, 1.0, 10.0])
    integer = (1j * w + K_PER_S) ** 2
    for form in ("derivative", "d-alpha"):
        assert np.allclose(layer_response(form, 1.0, "cfe", {}, w), integer)


def test_given_cfe_then_the_printed_layer_forgets_a_held_error() -> None:
    assert held_error_response("derivative", 0.65, "cfe", {}, times_s=(1.0,))[0] == (
        pytest.approx(0.0, abs=1e-3))
    assert held_error_response("d-alpha", 0.65, "cfe", {}, times_s=(1.0,))[0] == (
        pytest.approx(1.0, abs=1e-3))


def test_given_a_trace_then_band_table_and_best_definition_follow_it() -> None:
    t = np.arange(0.0, 10.0, 0.01)
    e_x = np.where(t < 0.05, 0.0, np.exp(-(t - 0.05)))  # leaves the reference, then decays
    trace = Trace(t, np.zeros_like(t), e_x, np.zeros_like(t), np.zeros_like(t), np.zeros_like(t))
    job = GridJob("fai-hsmc", DeskSetup(experiment=1))
    doc = band_document([GridResult(job, {}, False, trace)])
    raw = next(r for r in doc["rows"] if not r["smooth"])
    i = doc["bands_m"].index(0.05)
    assert raw["t_r_s"][i][0] == pytest.approx(0.05 + np.log(1 / 0.05), abs=0.02)
    best = next(b for b in best_definitions(doc) if not b["smooth"])
    assert best["band_m"] in doc["bands_m"] and best["worst_diff_s"] is not None
