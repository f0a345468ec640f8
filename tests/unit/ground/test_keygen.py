"""``spherepilot-gcs keygen``: a 32-byte key, mode 0600, never an accidental overwrite."""

from __future__ import annotations

import hashlib
import io
import json
import os
import stat
from pathlib import Path
from typing import Any

import pytest

from ground.cli import main
from ground.commands.keygen import passphrase_key, write_key
from ground.mavlink.mavtypes import read_signing_key


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_keygen_writes_32_random_bytes_with_mode_0600(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    old_umask = os.umask(0)  # even a permissive umask gives 0600
    try:
        code, out, _ = run(capsys, "keygen", str(tmp_path / "a.key"), "--json")
    finally:
        os.umask(old_umask)
    assert code == 0
    doc = json.loads(out)
    assert doc == {"path": str(tmp_path / "a.key"), "bytes": 32, "mode": "0600",
                   "source": "random", "replaced": False}
    assert mode(tmp_path / "a.key") == 0o600
    run(capsys, "keygen", str(tmp_path / "b.key"))
    a, b = read_signing_key(tmp_path / "a.key"), read_signing_key(tmp_path / "b.key")
    assert len(a) == len(b) == 32 and a != b


def test_keygen_refuses_to_overwrite_without_force(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "k"
    path.write_bytes(b"precious")
    path.chmod(0o644)
    code, out, err = run(capsys, "keygen", str(path))
    assert code == 2 and out == "" and err.count("\n") == 1 and "--force" in err
    assert path.read_bytes() == b"precious"
    code, _, _ = run(capsys, "keygen", str(path), "--force")
    assert code == 0 and len(path.read_bytes()) == 32 and mode(path) == 0o600
    assert [p.name for p in tmp_path.iterdir()] == ["k"]  # no temporary file left


def test_keygen_never_writes_through_a_symlink(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    victim = tmp_path / "victim"
    victim.write_bytes(b"keep")
    (tmp_path / "link").symlink_to(victim)
    code, _, _ = run(capsys, "keygen", str(tmp_path / "link"))
    assert code == 2 and victim.read_bytes() == b"keep"


def test_keygen_creates_a_missing_key_directory_with_mode_0700(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``keygen ~/.config/spherepilot/robot.key`` on a fresh home."""
    key = tmp_path / "home" / ".config" / "spherepilot" / "robot.key"
    old_umask = os.umask(0)
    try:
        code, _, err = run(capsys, "keygen", str(key))
    finally:
        os.umask(old_umask)
    assert code == 0, err
    assert len(key.read_bytes()) == 32 and mode(key) == 0o600
    assert mode(key.parent) == 0o700
    (tmp_path / "mine").mkdir(mode=0o755)
    run(capsys, "keygen", str(tmp_path / "mine" / "k"))
    assert mode(tmp_path / "mine") == 0o755  # an existing directory is left as it is


@pytest.mark.parametrize("where", ["a-file/k", "."])
def test_keygen_errors_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], where: str, monkeypatch: Any
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a-file").write_text("not a directory")
    code, _, err = run(capsys, "keygen", where)
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err


def test_keygen_from_a_passphrase_matches_mavproxy(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: Any
) -> None:
    monkeypatch.setattr("sys.stdin", io.StringIO("correct horse\n"))
    code, _, _ = run(capsys, "keygen", str(tmp_path / "p.key"), "--from-passphrase")
    assert code == 0
    expected = hashlib.sha256(b"correct horse").digest()  # MAVProxy's passphrase_to_key
    assert (tmp_path / "p.key").read_bytes() == expected == passphrase_key("correct horse")
    monkeypatch.setattr("sys.stdin", io.StringIO("\n"))
    code, _, err = run(capsys, "keygen", str(tmp_path / "q.key"), "--from-passphrase")
    assert code == 2 and "empty passphrase" in err and not (tmp_path / "q.key").exists()


def test_write_key_rejects_a_wrong_length(tmp_path: Path) -> None:
    from ground.errors import InputError

    with pytest.raises(InputError):
        write_key(tmp_path / "k", b"short")
