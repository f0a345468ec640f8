"""The onboard configuration file: defaults, the deploy example, one-line errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from onboard.setup.config import VehicleConfig
from onboard.support.errors import ConfigError

DEPLOY = Path(__file__).resolve().parents[3] / "deploy" / "onboard.toml"


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "onboard.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_given_the_deploy_example_then_it_parses() -> None:
    config = VehicleConfig.from_toml(DEPLOY)
    assert config.realtime is True and config.sysid == 1
    assert config.origin.heading_deg == 90.0
    assert config.params_path == Path("/var/lib/spherepilot/params.parm")


def test_given_an_empty_file_then_defaults_and_paths_in_the_state_dir(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))
    config = VehicleConfig.from_toml(write(tmp_path, ""))
    assert config.mavlink_urls == ("udpout:127.0.0.1:14550",)
    assert config.mounting.imu_pitch_sign == -1.0
    assert config.params_path == tmp_path / "state" / "spherepilot" / "params.parm"


def test_given_relative_storage_paths_then_relative_to_the_file(tmp_path: Path) -> None:
    config = VehicleConfig.from_toml(write(tmp_path, '[storage]\nparams = "p.parm"\n'))
    assert config.params_path == tmp_path / "p.parm"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[mavlink]\nsysid = 300\n", "sysid must be 1..255"),
        ("[mavlink]\nport = 1\n", "unknown key mavlink.port"),
        ("[loop]\nrealtime = 1\n", "loop.realtime has the wrong type"),
        ("[origin]\nlat_deg = 95.0\n", "out of range"),
        ("[mounting]\nimu_pitch_sign = true\n", "wrong type"),
        ("mavlink = 3\n", "[mavlink] must be a table"),
        ("[mavlink\n", "not valid TOML"),
    ],
)
def test_given_a_broken_config_then_one_line_error(tmp_path: Path, text: str,
                                                    message: str) -> None:
    with pytest.raises(ConfigError) as caught:
        VehicleConfig.from_toml(write(tmp_path, text))
    assert message in str(caught.value) and "\n" not in str(caught.value)


def test_given_a_missing_file_then_the_error_names_it(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot be read"):
        VehicleConfig.from_toml(tmp_path / "absent.toml")
