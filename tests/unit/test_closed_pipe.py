"""A closed pipe (``... | head``) ends every program quietly: no traceback, exit status 1."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

PROGRAMS = {"spherepilot-gcs": "ground.cli", "spherepilot-onboard": "onboard",
            "spherepilot-sim": "sim_bridge.cli"}


def run_into_closed_pipe(module: str, *args: str, tmp: Path) -> subprocess.CompletedProcess[str]:
    """Run ``python -m module args`` with stdout a pipe whose reader has already gone."""
    read_fd, write_fd = os.pipe()
    os.close(read_fd)
    try:
        return subprocess.run([sys.executable, "-m", module, *args], stdout=write_fd,
                              stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True,
                              timeout=120, env=dict(os.environ, XDG_DATA_HOME=str(tmp)))
    finally:
        os.close(write_fd)


@pytest.mark.parametrize("program", sorted(PROGRAMS))
def test_given_a_closed_stdout_then_help_ends_without_a_traceback(
    program: str, tmp_path: Path
) -> None:
    done = run_into_closed_pipe(PROGRAMS[program], "--help", tmp=tmp_path)
    assert "Traceback" not in done.stderr and "BrokenPipe" not in done.stderr, done.stderr
    assert done.returncode in (0, 1)  # argparse itself ignores a failed write of its help


@pytest.mark.parametrize("args", [
    ("ground.cli", "logs", "list", "--json"),
    ("ground.cli", "logs", "list"),
    ("sim_bridge.cli", "experiment", "--exp", "1", "--controller", "pid", "--course", "flat"),
])
def test_given_a_closed_stdout_then_a_subcommand_ends_without_a_traceback(
    args: tuple[str, ...], tmp_path: Path
) -> None:
    done = run_into_closed_pipe(*args, tmp=tmp_path)
    assert "Traceback" not in done.stderr and "BrokenPipe" not in done.stderr, done.stderr
    assert done.returncode == 1, done.stderr
