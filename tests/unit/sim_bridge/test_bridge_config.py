"""Bridge pieces that need no processes: atomic endpoints writing, configuration checks."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from onboard.support.fileio import write_atomically
from sim_bridge.service.bridge import BridgeConfig


def test_write_atomically_replaces_and_leaves_no_temp_file(tmp_path: Path) -> None:
    path = tmp_path / "ep.json"
    path.write_text("old")
    write_atomically(path, '{"new": 1}\n')
    assert path.read_text() == '{"new": 1}\n'
    assert os.listdir(tmp_path) == ["ep.json"]


def test_a_failed_write_keeps_the_old_file_and_cleans_up(tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "ep.json"
    path.write_text("old")

    def broken_replace(src: str, dst: str) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError):
        write_atomically(path, "new")
    assert path.read_text() == "old"
    assert os.listdir(tmp_path) == ["ep.json"]


@pytest.mark.parametrize("kwargs", [{"clock": "sundial"}, {"speedup": 0.0},
                                    {"duration_s": -1.0}])
def test_bad_bridge_configs_are_refused(kwargs: dict[str, object]) -> None:
    with pytest.raises(ValueError):
        BridgeConfig(**kwargs)  # type: ignore[arg-type]
