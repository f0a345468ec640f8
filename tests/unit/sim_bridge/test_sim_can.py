"""The emulated drives on a python-can bus of the user's choice: the options, the
configuration file, the endpoints, and lockstep on python-can's in-process ``virtual`` bus
(no hub, no echo of the simulator's own frames)."""

from __future__ import annotations

import itertools
import json
import threading
from collections.abc import Iterator
from pathlib import Path

import can
import pytest

from onboard.protocols import odrive_can as oc
from sim_bridge.cli import build_parser
from sim_bridge.service.bridge import Bridge, BridgeConfig
from sim_bridge.service.serve import serve
from sim_bridge.service.sim_can import (
    DriveBus,
    SimCanBus,
    SimCanConfigError,
    bus_from_options,
    node_filters,
)
from sim_bridge.service.simulation import SimConfig

_CHANNELS = itertools.count()


def channel() -> str:
    return f"sim-can-{next(_CHANNELS)}"


def torque(node: int, torque_nm: float) -> can.Message:
    arb, data = oc.encode(oc.SetInputTorque(torque_nm), node)
    return can.Message(arbitration_id=arb, data=data, is_extended_id=False)


def test_the_serve_options_parse() -> None:
    args = build_parser().parse_args(["serve", "--can-interface", "socketcan",
                                      "--can-channel", "vcan0", "--can-bitrate", "500000"])
    assert (args.can_interface, args.can_channel, args.can_bitrate) == ("socketcan", "vcan0",
                                                                        500000)
    default = build_parser().parse_args(["serve"])
    assert bus_from_options(default.can_interface, default.can_channel, default.can_bitrate,
                            default.config) is None  # the built-in hub


def test_the_command_line_wins_over_the_configuration_file(tmp_path: Path) -> None:
    config = tmp_path / "sim.toml"
    config.write_text('[can]\ninterface = "socketcan"\nchannel = "can1"\nbitrate = 1000000\n')
    assert bus_from_options(None, None, None, config) == SimCanBus("socketcan", "can1", 1000000)
    assert bus_from_options(None, "vcan0", None, config) == SimCanBus("socketcan", "vcan0",
                                                                      1000000)
    assert SimCanBus("virtual", "x").endpoint() == {"interface": "virtual", "channel": "x"}


@pytest.mark.parametrize("text, needle", [
    ('[can]\nchannel = "vcan0"\n', "needs an interface"),
    ('[can]\ninterface = "socketcan"\n', "needs a channel"),
    ('[can]\ninterface = "socketcan"\nchannel = "vcan0"\nspeed = 1\n', "unknown key"),
    ('[bus]\ninterface = "socketcan"\n', "unknown table"),
    ('[can]\ninterface = "socketcan"\nchannel = "vcan0"\nbitrate = "fast"\n', "integer"),
    ('[can\n', "not valid TOML"),
])
def test_a_bad_configuration_is_one_clear_error(tmp_path: Path, text: str, needle: str) -> None:
    config = tmp_path / "sim.toml"
    config.write_text(text)
    with pytest.raises(SimCanConfigError, match=needle):
        bus_from_options(None, None, None, config)


def test_bad_usage_exits_2_before_anything_starts(capsys: pytest.CaptureFixture[str]) -> None:
    args = build_parser().parse_args(["serve", "--can-channel", "vcan0"])
    assert serve(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs an interface" in err[0]


def test_node_filters_pass_the_drives_frames_only() -> None:
    name = channel()
    with can.Bus(interface="virtual", channel=name) as host, \
            can.Bus(interface="virtual", channel=name, can_filters=node_filters([0, 1])) as drives:
        for node in (0, 5, 1):
            host.send(torque(node, 0.5))
        host.send(can.Message(arbitration_id=0x00E, is_extended_id=True, data=bytes(4)))
        heard = [drives.recv(0.5) for _ in range(2)]
        assert [oc.split_id(m.arbitration_id)[0] for m in heard if m] == [0, 1]
        assert drives.recv(0.05) is None


def test_the_drive_bus_skips_error_frames_and_counts_them() -> None:
    name = channel()
    drives = DriveBus(SimCanBus("virtual", name), [0, 1])
    try:
        with can.Bus(interface="virtual", channel=name) as host:
            host.send(can.Message(arbitration_id=0x00E, is_error_frame=True, data=bytes(8),
                                  is_extended_id=False))
            host.send(torque(0, 1.0))
            assert drives.recv(0.5) is None  # the error frame: not data
            msg = drives.recv(0.5)
            assert msg is not None and msg.arbitration_id == 0x00E
            assert drives.error_frames == 1
    finally:
        drives.shutdown()


@pytest.fixture
def bridge_on_virtual(tmp_path: Path) -> Iterator[tuple[Bridge, str, Path]]:
    """A lockstep bridge serving on a python-can virtual bus from a thread of this process."""
    name, endpoints = channel(), tmp_path / "endpoints.json"
    bridge = Bridge(BridgeConfig(sim=SimConfig(course="flat"), endpoints_path=endpoints,
                                 can=SimCanBus("virtual", name)))
    bridge.start()
    thread = threading.Thread(target=bridge.run, daemon=True)
    thread.start()
    yield bridge, name, endpoints
    bridge.request_stop()
    thread.join(5.0)
    bridge.close()
    assert not thread.is_alive()


def test_given_a_virtual_bus_then_endpoints_name_it_and_no_hub_runs(
        bridge_on_virtual: tuple[Bridge, str, Path]) -> None:
    bridge, name, path = bridge_on_virtual
    endpoints = json.loads(path.read_text())
    assert endpoints == bridge.endpoints
    assert endpoints["can"] == {"interface": "virtual", "channel": name}
    assert endpoints["hub_pid"] is None and endpoints["drives"] == [0, 1]


def test_given_a_virtual_bus_then_lockstep_steps_on_each_torque_frame_it_reads(
        bridge_on_virtual: tuple[Bridge, str, Path]) -> None:
    bridge, name, _ = bridge_on_virtual
    encoder_ids = {oc.encode(oc.GetEncoderEstimates(0.0, 0.0), n)[0] for n in (0, 1)}
    with can.Bus(interface="virtual", channel=name) as host:
        host.send(torque(7, 1.0))  # another node on the bus: not the simulator's
        for period in range(1, 6):
            host.send(torque(0, 0.0))
            seen: set[int] = set()
            while seen != encoder_ids:
                msg = host.recv(5.0)
                assert msg is not None, f"no encoder frames for period {period}"
                if msg.arbitration_id in encoder_ids:
                    seen.add(msg.arbitration_id)
            assert bridge.sim.step_index == period
    assert bridge.sim.stats.unrouted == 0  # node 7's frame never reached the drives
