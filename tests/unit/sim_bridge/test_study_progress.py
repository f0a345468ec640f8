"""The long studies (compare, ablate, robustness) show their progress on stderr as runs done."""

from __future__ import annotations

import pytest

from sim_bridge.desk.grid import stderr_progress


def test_given_no_terminal_then_a_line_every_tenth_and_a_last_line(
    capsys: pytest.CaptureFixture[str]
) -> None:
    now = [0.0]
    report = stderr_progress("compare", tty=False, clock=lambda: now[0])
    for done in range(1, 21):
        now[0] = 2.0 * done
        report(done, 20)
    out = capsys.readouterr()
    assert out.out == ""  # --json keeps stdout to its one document
    lines = out.err.splitlines()
    assert lines[0] == "compare: 2/20 runs, 4 s, ~36 s left"
    assert len(lines) == 10 and lines[-1] == "compare: 20 runs in 40.0 s"


def test_given_a_terminal_then_one_updating_line(capsys: pytest.CaptureFixture[str]) -> None:
    report = stderr_progress("robustness", tty=True, clock=lambda: 1.0)
    report(3, 48)
    assert capsys.readouterr().err.startswith("\rrobustness: 3/48 runs")
