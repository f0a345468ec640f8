"""Device configuration: the [devices] table of the TOML file and the sim endpoints JSON."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from onboard.setup.devices import CanConfig, DeviceConfig, SerialDeviceConfig
from onboard.support.errors import ConfigError, SpherePilotError

GOOD = """
[loop]              # another part's table: ignored here
rate_hz = 500

[devices]
drives = [0, 1]
[devices.can]
interface = "socketcan"
channel = "can0"
bitrate = 1000000
[devices.imu]
port = "/dev/ttyUSB0"
baud = 921600
[devices.rtk]
port = "/dev/ttyUSB1"
baud = 115200
"""


def write(tmp_path: Path, text: str, name: str = "onboard.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_full_devices_table(tmp_path: Path) -> None:
    cfg = DeviceConfig.from_toml(write(tmp_path, GOOD))
    assert cfg == DeviceConfig(CanConfig("socketcan", "can0", 1_000_000), (0, 1),
                               SerialDeviceConfig("/dev/ttyUSB0", 921600),
                               SerialDeviceConfig("/dev/ttyUSB1", 115200))


def test_defaults_and_optional_devices(tmp_path: Path) -> None:
    cfg = DeviceConfig.from_toml(write(tmp_path, '[devices]\n[devices.imu]\nport = "/dev/x"\n'))
    assert cfg == DeviceConfig(None, (), SerialDeviceConfig("/dev/x", 921600), None)
    cfg = DeviceConfig.from_toml(write(tmp_path, "[devices]\ndrives = [1]\n[devices.can]\n"))
    assert cfg.can == CanConfig(None, None, 1_000_000)  # python-can's CAN_INTERFACE/CHANNEL
    text = "[devices]\ndrives = [0]\n[devices.can]\ninterface = 'kvaser'\nchannel = 0\n"
    assert DeviceConfig.from_toml(write(tmp_path, text)).can == CanConfig("kvaser", 0)


@pytest.mark.parametrize(("text", "message"), [
    ("[loop]\nrate_hz = 500\n", "has no [devices] table"),
    ("[devices]\ncan = 3\n", "devices.can must be a table, not an integer"),
    ("[devices]\ndrives = [0]\n[devices.can]\nbitrate = '1M'\n",
     "devices.can.bitrate must be an integer, not a string ('1M')"),
    ("[devices]\n[devices.imu]\nport = '/dev/x'\nbaud = 'fast'\n",
     "devices.imu.baud must be an integer, not a string ('fast')"),
    ("[devices]\n[devices.imu]\nport = '/dev/x'\nbaud = true\n", "devices.imu.baud must be"),
    ("[devices]\n[devices.rtk]\nbaud = 115200\n", "missing key devices.rtk.port"),
    ("[devices]\n[devices.can]\nchannel = 'can0'\n", "missing key devices.drives"),
    ("[devices]\ndrives = [0, 0]\n[devices.can]\n", "lists a node id twice"),
    ("[devices]\ndrives = [64]\n[devices.can]\n", "node id 64 out of range 0..63"),
    ("[devices]\ndrives = 'both'\n[devices.can]\n", "devices.drives must be a list"),
    ("[devices]\ndrives = [0]\n", "needs a [devices.can] table"),
    ("[devices]\nimus = 1\n", "unknown key devices.imus (allowed: can, drives, imu, rtk)"),
    ("[devices]\n[devices.imu]\nport = '/dev/x'\nrate = 400\n", "unknown key devices.imu.rate"),
    ("[devices]\ndrives = [0]\n[devices.can]\nbusrate = 1\n", "unknown key devices.can.busrate"),
    ("[devices]\n", "configures no device"),
    ("[devices\n", "is not valid TOML"),
    ("[devices]\n[devices.imu]\nport = '/dev/x'\nbaud = -1\n", "must be a positive integer"),
])
def test_bad_devices_table_is_one_line_config_error(tmp_path: Path, text: str,
                                                    message: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        DeviceConfig.from_toml(path)
    error = str(info.value)
    assert message in error
    assert error.startswith(f"config {path}") and "\n" not in error
    assert isinstance(info.value, SpherePilotError)


def test_missing_config_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot be read: No such file or directory"):
        DeviceConfig.from_toml(tmp_path / "nope.toml")


def test_sim_endpoints(tmp_path: Path) -> None:
    path = tmp_path / "endpoints.json"
    path.write_text(json.dumps({
        "can": {"interface": "spherepilot_vcan", "channel": "127.0.0.1:29536"},
        "imu": {"port": "/dev/pts/3", "baud": 921600},
        "rtk": {"port": "/dev/pts/4", "baud": 115200},
        "clock": "lockstep", "rate_hz": 500, "drives": [0, 1], "future_key": {}}))
    assert DeviceConfig.from_sim_endpoints(path) == DeviceConfig(
        CanConfig("spherepilot_vcan", "127.0.0.1:29536"), (0, 1),
        SerialDeviceConfig("/dev/pts/3", 921600), SerialDeviceConfig("/dev/pts/4", 115200),
        sim_clock="lockstep", sim_rate_hz=500.0)


def test_sim_endpoints_on_a_bus_with_a_bit_rate(tmp_path: Path) -> None:
    path = tmp_path / "endpoints.json"
    path.write_text(json.dumps({"can": {"interface": "pcan", "channel": "PCAN_USBBUS1",
                                        "bitrate": 500000}, "drives": [0, 1]}))
    assert DeviceConfig.from_sim_endpoints(path).can == CanConfig("pcan", "PCAN_USBBUS1", 500000)


@pytest.mark.parametrize(("doc", "message"), [
    ("{", "is not valid JSON"),
    ("[]", "the document must be a table"),
    ('{"can": {"channel": "x"}, "drives": [0]}', "missing key can.interface"),
    ('{"imu": {"port": 3}}', "imu.port must be a string, not an integer (3)"),
    ('{"can": {"interface": "v", "channel": "x"}, "drives": [true]}', "drives must be a list"),
    ('{"rate_hz": "fast"}', "rate_hz must be a number, not a string ('fast')"),
    ('{"rate_hz": -5}', "rate_hz must be a positive number"),
])
def test_bad_sim_endpoints(tmp_path: Path, doc: str, message: str) -> None:
    path = tmp_path / "e.json"
    path.write_text(doc)
    with pytest.raises(ConfigError) as info:
        DeviceConfig.from_sim_endpoints(path)
    assert message in str(info.value) and "\n" not in str(info.value)
