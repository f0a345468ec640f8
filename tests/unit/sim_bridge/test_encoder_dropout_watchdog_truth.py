"""Fault injections added for tests/faults: encoder dropouts, the watchdog fed by any frame, the
ground-truth row."""

from __future__ import annotations

from pathlib import Path

import pytest

from onboard.protocols import odrive_can as oc
from sim_bridge.emulators.drive import DriveConfig, DriveEmulator, Frame
from sim_bridge.service.faults import (
    EncoderDropout,
    FaultConfig,
    FaultConfigError,
    faults_from_flags,
    load_faults,
)
from sim_bridge.service.simulation import TRUTH_COLUMNS, SimConfig, Simulation

DT_S = 0.002


def encoder_nodes(frames: list[Frame]) -> list[int]:
    return [oc.split_id(f.arbitration_id)[0] for f in frames
            if oc.split_id(f.arbitration_id)[1] == oc.CmdId.GET_ENCODER_ESTIMATES]


def test_given_an_encoder_dropout_then_only_that_node_in_that_window_is_silent() -> None:
    faults = FaultConfig(encoder_dropouts=(EncoderDropout(0, 0.01, 0.02),))
    sim = Simulation(SimConfig(course="flat", faults=faults))
    seen: dict[float, list[int]] = {}
    for _ in range(15):
        out = sim.step()
        seen[round(sim.time_s, 3)] = encoder_nodes(out.frames)
    assert seen[0.008] == [0, 1] and seen[0.01] == [1] and seen[0.018] == [1]
    assert seen[0.02] == [0, 1]
    assert sim.stats.encoder_silenced == 5
    assert len(sim.truth_row()) == len(TRUTH_COLUMNS)


def test_encoder_dropout_flags_and_file(tmp_path: Path) -> None:
    flags = faults_from_flags([], [], [], [], [], [], ["1@2:3.5"])
    assert flags.encoder_dropouts == (EncoderDropout(1, 2.0, 3.5),)
    path = tmp_path / "f.toml"
    path.write_text("[[drive.encoder_dropout]]\nnode = 0\nstart_s = 1\nend_s = 2\n")
    assert load_faults(path).encoder_dropouts == (EncoderDropout(0, 1.0, 2.0),)
    for bad in (["0@2"], ["x@1:2"], ["0@3:2"]):
        with pytest.raises(FaultConfigError):
            faults_from_flags([], [], [], [], [], [], bad)


def test_given_any_frame_to_the_axis_then_the_watchdog_is_fed() -> None:
    """CANSimple calls ``axis.watchdog_feed()`` for every message to the axis."""
    d = DriveEmulator(DriveConfig(node_id=0))
    d.handle(Frame(*oc.encode(oc.SetAxisState(oc.AxisState.CLOSED_LOOP_CONTROL), 0)), 0.0)
    request = Frame(oc.encode_request(oc.CmdId.GET_BUS_VOLTAGE_CURRENT, 0)[0], b"", True)
    t = 0.0
    while t < 0.5:  # RTR requests only, every 50 ms: fed, stays armed
        t += DT_S
        if round(t / DT_S) % 25 == 0:
            d.handle(request, t)
        d.tick(t)
    assert d.axis_state == oc.AxisState.CLOSED_LOOP_CONTROL and d.last_feed_s == pytest.approx(0.5)
    while t < 0.7:  # nothing: trips 100 ms after the last frame
        t += DT_S
        d.tick(t)
    assert d.axis_state == oc.AxisState.IDLE and d.stats.watchdog_trips == 1
