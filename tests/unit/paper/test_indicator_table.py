"""The indicator table shows only the course's features, keeps stage-1 convergence apart
from disturbance recovery, and names preset, variant and course."""

from __future__ import annotations

from typing import Any

from paper.indicator_table import format_table
from paper.tables import paper_results


def report(t_r2: dict[str, float | None], **extra: Any) -> dict[str, Any]:
    stats = {"ex_max_m": 0.1, "ex_rmse_m": 0.05, "ephi_max_rad": 0.1, "ephi_rmse_rad": 0.01}
    return {"experiment": 2, "controller": "hsmc", "source": "desk",
            "band": {"eps_x_m": 0.05, "hold_s": 1.0}, "stage1": {"t_r_s": 4.0, **stats},
            "stage2": {"t_r_s": t_r2, **stats}, "converged": True, "tau_max_nm": 8.0,
            "tau_tv_nm_per_s": 6.0, "sim_s": 20.0, **extra}


def test_given_a_flat_course_then_no_feature_rows_even_beside_the_paper() -> None:
    text = format_table([report({}, course="flat", preset="default")], paper_results())
    assert "D1" not in text and "recovered" not in text
    assert "stage 1 converged" in text
    assert "hsmc exp 2 (desk): preset default, course flat" in text


def test_given_no_recovery_then_the_table_says_so_apart_from_stage_1() -> None:
    text = format_table([report({"D1": None, "D2": None, "D3": None}, course="paper",
                                preset="paper", variant={"fractional": "gl"})])
    lines = text.splitlines()
    assert any(line.split() == ["recovered", "D1-D3", "0/3"] for line in lines), text
    assert any(line.split() == ["stage", "1", "converged", "yes"] for line in lines), text
    assert "preset paper, variant fractional=gl, course paper" in text
