"""``spherepilot-onboard probe`` against devices made by the test: a fake ODrive on an
in-process hub, and pseudo-terminals streaming Xbus and NMEA, named in a sim endpoints file."""

from __future__ import annotations

import json
import socket
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from onboard.cli import main
from onboard.protocols.nmea import Gga, encode
from onboard.protocols.xbus import EulerAngles, ImuSample, encode_mtdata2

Kinds = dict[str, type | tuple[type, ...]]
OPTIONAL_FLOAT = (float, type(None))
DRIVE_KEYS: Kinds = {"node_id": int, "found": bool, "encoder_hz": float, "heartbeat_hz": float,
                     "axis_state": (str, type(None)), "errors": int,
                     "bus_voltage_v": OPTIONAL_FLOAT}
IMU_KEYS: Kinds = {"found": bool, "rate_hz": float, "checksum_errors": int,
                   "pitch_rad": OPTIONAL_FLOAT}
RTK_KEYS: Kinds = {"found": bool, "rate_hz": float, "fix_quality": (int, type(None)),
                   "checksum_errors": int}


def imu_bytes(i: int) -> bytes:
    return encode_mtdata2(ImuSample(packet_counter=i % 65536, sample_time_us=2500 * i,
                                    euler=EulerAngles(0.0, 0.05, 0.0)))


def rtk_bytes(i: int) -> bytes:
    return encode(Gga(utc_time_s=100.0 + 0.05 * i, lat_deg=1.0, lon_deg=2.0, fix_quality=4,
                      satellites=14, hdop=0.7, altitude_msl_m=10.0))


def check_schema(doc: dict[str, Any]) -> None:
    for d in doc["drives"]:
        for key, kind in DRIVE_KEYS.items():
            assert isinstance(d[key], kind), (key, d[key])
    for key, kind in IMU_KEYS.items():
        assert isinstance(doc["imu"][key], kind), (key, doc["imu"][key])
    for key, kind in RTK_KEYS.items():
        assert isinstance(doc["rtk"][key], kind), (key, doc["rtk"][key])


def endpoints(path: Path, channel: str, imu_port: str, rtk_port: str,
              clock: str = "realtime") -> str:
    path.write_text(json.dumps({
        "can": {"interface": "spherepilot_vcan", "channel": channel},
        "imu": {"port": imu_port, "baud": 921600}, "rtk": {"port": rtk_port, "baud": 115200},
        "clock": clock, "rate_hz": 500, "drives": [0, 1]}))
    return str(path)


@pytest.fixture
def devices(tmp_path: Path, hub: Any, fake_drive: Callable[..., Any],
            make_pty: Callable[[], Any], stream: Callable[..., None]) -> str:
    """Drive 0 present (drive 1 absent), IMU at ~400 Hz, RTK at ~20 Hz."""
    fake_drive(node_id=0, encoder_period_s=0.002, bus_voltage_v=24.8)
    imu, rtk = make_pty(), make_pty()
    stream(imu, imu_bytes, 0.0025)
    stream(rtk, rtk_bytes, 0.05)
    return endpoints(tmp_path / "endpoints.json", hub.channel, imu.name, rtk.name)


def test_probe_json_reports_every_device(devices: str, capsys: pytest.CaptureFixture[str]
                                         ) -> None:
    code = main(["probe", "--sim-endpoints", devices, "--seconds", "0.6", "--json"])
    out = capsys.readouterr()
    assert code == 1  # drive 1 is missing
    doc = json.loads(out.out)  # exactly one JSON document on stdout
    check_schema(doc)
    d0, d1 = doc["drives"]
    assert (d0["node_id"], d0["found"], d1["node_id"], d1["found"]) == (0, True, 1, False)
    assert d0["axis_state"] == "IDLE" and d0["errors"] == 0
    assert d0["bus_voltage_v"] == pytest.approx(24.8, abs=1e-3)
    assert 100.0 < d0["encoder_hz"] < 600.0 and 3.0 < d0["heartbeat_hz"] < 20.0
    assert d1["bus_voltage_v"] is None and d1["encoder_hz"] == 0.0
    assert doc["imu"]["found"] and 100.0 < doc["imu"]["rate_hz"] < 500.0
    assert doc["imu"]["pitch_rad"] == pytest.approx(0.05, abs=1e-6)
    assert doc["rtk"]["found"] and doc["rtk"]["fix_quality"] == 4
    assert 5.0 < doc["rtk"]["rate_hz"] < 25.0
    assert "listening" in out.err and "note" not in doc
    assert doc["missing"] == ["drive 1"] and "not found: drive 1" in out.err


def test_probe_table_for_people(devices: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["probe", "--sim-endpoints", devices, "--seconds", "0.3"]) == 1
    table = capsys.readouterr().out
    assert "drive 0" in table and "drive 1" in table and "IDLE" in table
    assert "not found: drive 1" in table
    assert "pitch 2.86 deg" in table and "fix 4" in table


def test_missing_devices_are_reported_and_exit_1(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    with socket.socket() as s:  # a loopback port with no hub behind it
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    path = endpoints(tmp_path / "e.json", f"127.0.0.1:{port}", "/dev/nope_imu", "/dev/nope_rtk",
                     clock="lockstep")
    code = main(["probe", "--sim-endpoints", path, "--seconds", "0.1", "--json"])
    out = capsys.readouterr()
    assert code == 1
    assert json.loads(out.out)["missing"] == ["drive 0", "drive 1", "imu", "rtk"]
    doc = json.loads(out.out)
    check_schema(doc)
    assert [d["found"] for d in doc["drives"]] == [False, False]
    assert "cannot be opened" in doc["drives"][0]["error"]
    assert doc["imu"]["found"] is False
    assert doc["imu"]["error"].startswith("IMU serial port /dev/nope_imu cannot be opened")
    assert doc["rtk"]["error"].startswith("RTK serial port /dev/nope_rtk cannot be opened")
    assert "lockstep" in doc["note"]  # a lockstep simulator only streams when commanded
