"""``make fuzz``'s runner (bench/fuzz) on a tiny budget: every target runs and finds nothing."""

from __future__ import annotations

import json

import pytest

from bench.fuzz.run import TARGETS, main, run


def test_given_a_small_budget_then_every_target_runs_without_a_crash_or_violation() -> None:
    tallies = run(budget=800, seed=1, only=[])
    assert [t.target for t in tallies] == list(TARGETS)
    for t in tallies:
        assert t.inputs >= 1 and t.crashes == 0 and t.violations == 0, t.first_failures
        assert t.torque_max_nm <= 8.0


def test_given_json_then_one_document_and_status_0(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--budget", "50", "--only", "can", "nmea", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [t["target"] for t in doc["targets"]] == ["can", "nmea"]


def test_given_a_bad_budget_then_usage_error() -> None:
    with pytest.raises(SystemExit) as info:
        main(["--budget", "0"])
    assert info.value.code == 2
