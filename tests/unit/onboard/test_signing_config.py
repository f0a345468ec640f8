"""Signing configuration: the [signing] table, ``run --signing-key`` errors, the policy the
service builds from them."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from onboard.cli import main
from onboard.mavlink.signing import read_key_file
from onboard.service import ServiceOptions, signing_setup
from onboard.setup.config import VehicleConfig
from onboard.setup.devices import DeviceConfig
from onboard.support.errors import ConfigError

KEY = hashlib.sha256(b"k").digest()


def config_file(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "onboard.toml"
    path.write_text(text)
    return path


def test_given_a_signing_table_then_paths_are_relative_to_the_file(tmp_path: Path) -> None:
    path = config_file(tmp_path, '[signing]\nkey = "k.key"\nallow_unsigned_read = true\n'
                                 'timestamp = "state/ts"\n')
    config = VehicleConfig.from_toml(path)
    assert config.signing_key_path == tmp_path / "k.key"
    assert config.signing_allow_unsigned_read is True
    assert config.signing_timestamp_path == tmp_path / "state" / "ts"


def test_given_no_signing_table_then_the_timestamp_lives_in_the_state_dir(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path))
    config = VehicleConfig.from_toml(config_file(tmp_path, ""))
    assert config.signing_key_path is None and not config.signing_allow_unsigned_read
    assert config.signing_timestamp_path == tmp_path / "spherepilot" / "signing-timestamp"


@pytest.mark.parametrize("text", ['[signing]\nkey = 1\n', '[signing]\nallow_unsigned_read = 1\n',
                                  '[signing]\nkey = ""\n', '[signing]\nbogus = true\n',
                                  'signing = 3\n'])
def test_bad_signing_tables_are_one_line_config_errors(tmp_path: Path, text: str) -> None:
    with pytest.raises(ConfigError) as info:
        VehicleConfig.from_toml(config_file(tmp_path, text))
    assert "\n" not in str(info.value) and "signing" in str(info.value)


def test_key_files_are_32_raw_bytes(tmp_path: Path) -> None:
    good = tmp_path / "good.key"
    good.write_bytes(KEY)
    assert read_key_file(good) == KEY
    for name, data in (("short.key", b"x" * 31), ("hex.key", KEY.hex().encode())):
        (tmp_path / name).write_bytes(data)
        with pytest.raises(ConfigError, match="exactly 32 raw bytes"):
            read_key_file(tmp_path / name)
    with pytest.raises(ConfigError, match="cannot be read"):
        read_key_file(tmp_path / "none.key")


def test_the_service_policy_comes_from_the_key_and_the_option(tmp_path: Path) -> None:
    key_path = tmp_path / "k.key"
    key_path.write_bytes(KEY)
    base = VehicleConfig(params_path=None, log_dir=None, signing_timestamp_path=tmp_path / "ts")
    devices = DeviceConfig(None, (), None, None)
    assert signing_setup(ServiceOptions(base, devices)) == (None, None)
    from_file = VehicleConfig(params_path=None, log_dir=None, signing_key_path=key_path,
                              signing_allow_unsigned_read=True,
                              signing_timestamp_path=tmp_path / "ts")
    policy, store = signing_setup(ServiceOptions(from_file, devices))
    assert policy is not None and policy.key == KEY and policy.allow_unsigned_readonly
    assert store is not None and store.path == tmp_path / "ts"
    other = hashlib.sha256(b"other").digest()
    policy, _ = signing_setup(ServiceOptions(base, devices, signing_key=other))
    assert policy is not None and policy.key == other and not policy.allow_unsigned_readonly


@pytest.mark.parametrize("data", [b"", b"x" * 33])
def test_run_with_a_bad_key_file_is_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], data: bytes
) -> None:
    key = tmp_path / "bad.key"
    key.write_bytes(data)
    endpoints = tmp_path / "sim.json"
    endpoints.write_text('{"can": {"interface": "virtual", "channel": "x"}, "drives": [0]}')
    code = main(["run", "--sim-endpoints", str(endpoints), "--signing-key", str(key),
                 "--params", str(tmp_path / "p.parm"), "--log-dir", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "32 raw bytes" in err
