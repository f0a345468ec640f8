"""The paper's published tables, loaded from the package data."""

from __future__ import annotations

from importlib import resources

import pytest

from paper.tables import paper_results, parse_paper_tables

STAGE_KEYS = {"t_r_s", "ex_max_m", "ex_rmse_m", "ephi_max_rad", "ephi_rmse_rad"}


def test_every_experiment_and_controller_is_there_in_the_indicator_shape():
    results = paper_results()
    assert set(results) == {(e, c) for e in (1, 2, 3) for c in ("fai-hsmc", "ahsmc", "hsmc")}
    for entry in results.values():
        assert set(entry) == {"stage1", "stage2"}
        assert set(entry["stage1"]) == STAGE_KEYS and set(entry["stage2"]) == STAGE_KEYS
        assert list(entry["stage2"]["t_r_s"]) == ["D1", "D2", "D3"]
        assert all(v is not None for k, v in entry["stage1"].items() if k != "t_r_s")


def test_spot_values_match_the_csv():
    results = paper_results()
    assert results[(1, "fai-hsmc")]["stage1"]["t_r_s"] == 7.21
    assert results[(1, "fai-hsmc")]["stage2"]["ephi_rmse_rad"] == 0.003124
    assert results[(1, "hsmc")]["stage2"]["t_r_s"] == {"D1": 2.02, "D2": None, "D3": 0.71}
    assert results[(3, "hsmc")]["stage1"]["t_r_s"] is None
    assert results[(2, "ahsmc")]["stage1"]["ex_max_m"] == 3.954


def test_every_csv_value_is_used():
    text = resources.files("paper").joinpath("data/paper-tables.csv").read_text()
    rows = [r for r in text.splitlines() if r and not r.startswith("#")][1:]  # no header
    filled = sum(1 for r in rows if not r.endswith(","))
    results = paper_results()
    count = 0
    for entry in results.values():
        for stage in ("stage1", "stage2"):
            for value in entry[stage].values():
                values = value.values() if isinstance(value, dict) else [value]
                count += sum(v is not None for v in values)
    assert count == filled == len(rows) - 9  # nine "did not converge" cells


def test_callers_get_their_own_copy():
    paper_results()[(1, "ahsmc")]["stage1"]["t_r_s"] = -1.0
    assert paper_results()[(1, "ahsmc")]["stage1"]["t_r_s"] == 8.07


def test_unknown_controller_is_refused():
    text = "experiment,speed_mps,stage,indicator,disturbance,controller,value\n"
    text += "1,3.0,1,t_r_s,,PID,1\n"
    with pytest.raises(ValueError):
        parse_paper_tables(text)
