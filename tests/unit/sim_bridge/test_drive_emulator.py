"""The emulated ODrive axis as pure logic: frames in, frames out, simulated time."""

from __future__ import annotations

import math
import struct

from hypothesis import given, settings
from hypothesis import strategies as st

from onboard.protocols import odrive_can as oc
from sim_bridge.emulators.battery import Battery
from sim_bridge.emulators.drive import DriveConfig, DriveEmulator, Frame

DT = 0.002


def cmd(msg: oc.Message, node: int = 0) -> Frame:
    return Frame(*oc.encode(msg, node))


def rtr(cmd_id: oc.CmdId, node: int = 0) -> Frame:
    return Frame(oc.encode_request(cmd_id, node)[0], b"", is_remote=True)


def decoded(frames: list[Frame]) -> list[object]:
    return [oc.decode(f.arbitration_id, f.data) for f in frames]


def of_type(frames: list[Frame], cls: type) -> list[object]:
    return [m for m in decoded(frames) if isinstance(m, cls)]


def armed_drive(node: int = 0, **kw: object) -> DriveEmulator:
    d = DriveEmulator(DriveConfig(node_id=node, **kw))  # type: ignore[arg-type]
    d.handle(cmd(oc.SetAxisState(oc.AxisState.CLOSED_LOOP_CONTROL), node), 0.0)
    return d


def run(d: DriveEmulator, t0: float, t1: float, torque: float | None = None) -> list[Frame]:
    """Tick every DT from t0 (exclusive) to t1, commanding ``torque`` each period if given."""
    out: list[Frame] = []
    k0, k1 = round(t0 / DT), round(t1 / DT)
    for k in range(k0 + 1, k1 + 1):
        if torque is not None:
            d.handle(cmd(oc.SetInputTorque(torque), d.node_id), (k - 1) * DT)
        out += d.tick(k * DT)
    return out


def test_given_a_fresh_drive_when_it_boots_then_it_is_idle_and_applies_no_torque() -> None:
    d = DriveEmulator(DriveConfig(node_id=0))
    d.handle(cmd(oc.SetInputTorque(3.0)), 0.0)
    assert d.axis_state == oc.AxisState.IDLE
    assert d.torque_nm == 0.0
    hb = of_type(d.tick(0.0), oc.Heartbeat)
    assert hb and hb[0].axis_state == oc.AxisState.IDLE and hb[0].axis_error == 0


def test_given_closed_loop_when_torque_is_commanded_then_it_is_applied_and_limited() -> None:
    d = armed_drive()
    d.handle(cmd(oc.SetInputTorque(2.5)), 0.0)
    assert d.torque_nm == 2.5 and d.output_torque_nm == 2.5
    d.handle(cmd(oc.SetInputTorque(-50.0)), 0.0)
    assert d.torque_nm == -8.0
    d.handle(cmd(oc.SetLimits(20.0, 10.0)), 0.0)  # 10 A * 0.2 N m/A = 2 N m
    assert d.torque_nm == -2.0
    d.handle(cmd(oc.SetAxisState(oc.AxisState.IDLE)), 0.0)
    assert d.torque_nm == 0.0


def test_given_a_mirrored_mount_then_encoder_and_output_torque_flip_sign() -> None:
    d = armed_drive(mount_sign=-1, mount_offset_turns=0.25)
    d.set_output_motion(math.pi, 2.0 * math.pi)
    d.handle(cmd(oc.SetInputTorque(1.0)), 0.0)
    assert math.isclose(d.pos_turns, -0.25) and math.isclose(d.vel_turns_s, -1.0)
    assert d.output_torque_nm == -1.0


def test_given_other_control_modes_then_torque_is_not_applied() -> None:
    d = armed_drive()
    d.handle(cmd(oc.SetInputTorque(1.0)), 0.0)
    d.handle(cmd(oc.SetControllerMode(oc.ControlMode.VELOCITY_CONTROL, oc.InputMode.VEL_RAMP)),
             0.0)
    assert d.torque_nm == 0.0
    d.handle(cmd(oc.SetControllerMode(oc.ControlMode.TORQUE_CONTROL, oc.InputMode.PASSTHROUGH)),
             0.0)
    assert d.torque_nm == 1.0


def test_given_overspeed_then_torque_pushing_further_is_cut() -> None:
    d = armed_drive(velocity_limit_turns_s=1.0)
    d.set_output_motion(0.0, 2.0 * math.pi * 1.5)
    d.handle(cmd(oc.SetInputTorque(1.0)), 0.0)
    assert d.torque_nm == 0.0
    d.handle(cmd(oc.SetInputTorque(-1.0)), 0.0)
    assert d.torque_nm == -1.0  # braking is allowed


def test_given_torque_commands_stop_when_100ms_pass_then_watchdog_disarms() -> None:
    d = armed_drive()
    run(d, 0.0, 1.0, torque=1.0)
    assert d.axis_state == oc.AxisState.CLOSED_LOOP_CONTROL
    last_cmd_s = 1.0 - DT
    run(d, 1.0, last_cmd_s + 0.1)  # exactly 100 ms after the last command: still armed
    assert d.axis_state == oc.AxisState.CLOSED_LOOP_CONTROL
    run(d, last_cmd_s + 0.1, last_cmd_s + 0.1 + DT)
    assert d.axis_state == oc.AxisState.IDLE and d.torque_nm == 0.0
    assert d.active_errors & oc.AxisError.WATCHDOG_TIMER_EXPIRED
    assert d.stats.watchdog_trips == 1
    hb = of_type(run(d, last_cmd_s + 0.1 + DT, last_cmd_s + 0.3), oc.Heartbeat)
    assert hb[-1].axis_error & oc.AxisError.WATCHDOG_TIMER_EXPIRED
    err = of_type(d.handle(rtr(oc.CmdId.GET_ERROR), 1.5), oc.GetError)[0]
    assert err.active_errors == err.disarm_reason == oc.AxisError.WATCHDOG_TIMER_EXPIRED


def test_given_an_error_then_arming_is_refused_until_clear_errors() -> None:
    d = armed_drive()
    run(d, 0.0, 0.2)  # no torque: watchdog trips
    d.handle(cmd(oc.SetAxisState(oc.AxisState.CLOSED_LOOP_CONTROL)), 0.2)
    assert d.axis_state == oc.AxisState.IDLE and d.procedure_result == oc.ProcedureResult.DISARMED
    d.handle(cmd(oc.ClearErrors()), 0.2)
    assert d.active_errors == 0
    d.handle(cmd(oc.SetAxisState(oc.AxisState.CLOSED_LOOP_CONTROL)), 0.2)
    assert d.axis_state == oc.AxisState.CLOSED_LOOP_CONTROL


def test_given_estop_then_idle_with_estop_error() -> None:
    d = armed_drive()
    d.handle(cmd(oc.SetInputTorque(2.0)), 0.0)
    d.handle(cmd(oc.Estop()), 0.01)
    assert d.axis_state == oc.AxisState.IDLE and d.torque_nm == 0.0
    assert d.active_errors == oc.AxisError.ESTOP_REQUESTED


def test_given_watchdog_disabled_then_no_trip() -> None:
    d = armed_drive(watchdog_timeout_s=0.0)
    run(d, 0.0, 1.0)
    assert d.axis_state == oc.AxisState.CLOSED_LOOP_CONTROL


def test_cyclic_rates_in_simulated_time() -> None:
    d = DriveEmulator(DriveConfig(node_id=1, encoder_period_s=DT))
    hb_times, enc = [], []
    for k in range(1, 1001):  # 2 s
        frames = d.tick(k * DT)
        if of_type(frames, oc.Heartbeat):
            hb_times.append(k * DT)
        enc += of_type(frames, oc.GetEncoderEstimates)
    gaps = {round(b - a, 9) for a, b in zip(hb_times[1:], hb_times[2:], strict=False)}
    assert gaps == {0.1}  # 10 Hz of simulated time
    assert len(hb_times) == 21  # due at 0 (sent at the first tick), 0.1, ..., 2.0
    assert len(enc) == 1000  # one per control period
    assert all(e.pos_turns == 0.0 and e.vel_turns_s == 0.0 for e in enc)  # no plant: at rest


def test_encoder_reports_the_relative_angle_in_turns() -> None:
    d = DriveEmulator(DriveConfig(node_id=0))
    d.set_output_motion(3.0 * math.pi, -math.pi)
    enc = of_type(d.tick(0.0), oc.GetEncoderEstimates)[0]
    assert math.isclose(enc.pos_turns, 1.5, rel_tol=1e-6)
    assert math.isclose(enc.vel_turns_s, -0.5, rel_tol=1e-6)


def test_rtr_requests_are_answered() -> None:
    bat = Battery()
    d = DriveEmulator(DriveConfig(node_id=0), bat)
    d.tick(0.0)
    for cmd_id in oc.REQUESTABLE:
        answers = d.handle(rtr(cmd_id), 0.0)
        assert len(answers) == 1
        assert answers[0].arbitration_id == oc.make_id(0, cmd_id)
        assert not isinstance(decoded(answers)[0], oc.DecodeError)
    vi = of_type(d.handle(rtr(oc.CmdId.GET_BUS_VOLTAGE_CURRENT), 0.0), oc.GetBusVoltageCurrent)[0]
    assert 24.0 < vi.bus_voltage_v <= 25.2 and 0.0 < vi.bus_current_a < 0.5
    ver = of_type(d.handle(rtr(oc.CmdId.GET_VERSION), 0.0), oc.GetVersion)[0]
    assert (ver.fw_version_major, ver.fw_version_minor) == (0, 6)


def test_bus_current_rises_with_mechanical_power_and_voltage_sags() -> None:
    bat = Battery()
    d = armed_drive()
    d.battery = bat
    run(d, 0.0, 0.01, torque=0.0)
    v0, i0 = bat.voltage_v, bat.current_of(0)
    d.set_output_motion(0.0, 20.0)
    run(d, 0.01, 0.02, torque=8.0)  # 160 W mechanical
    assert bat.current_of(0) > i0 + 5.0
    assert bat.voltage_v < v0 - 0.3


def test_malformed_unknown_and_foreign_frames_are_ignored_and_counted() -> None:
    d = armed_drive()
    d.handle(cmd(oc.SetInputTorque(1.0)), 0.0)
    bad = [
        Frame(oc.make_id(0, oc.CmdId.SET_INPUT_TORQUE), b"\x00"),  # too short
        Frame(oc.make_id(0, oc.CmdId.SET_INPUT_TORQUE), struct.pack("<f4x", math.nan)),
        Frame(oc.make_id(0, 0x1F), b"\x00" * 8),  # unknown command
        Frame(oc.make_id(0, oc.CmdId.SET_INPUT_TORQUE), b"", is_remote=True),  # RTR of a Set_*
        Frame(oc.make_id(1, oc.CmdId.SET_INPUT_TORQUE), struct.pack("<f4x", 5.0)),  # node 1
        Frame(oc.make_id(0, oc.CmdId.SET_INPUT_TORQUE), struct.pack("<f4x", 5.0),
              is_extended=True),
        Frame(oc.make_id(0, oc.CmdId.HEARTBEAT), b"\x00" * 8),  # drive -> host message
    ]
    for f in bad:
        assert d.handle(f, 0.0) == []
    assert d.torque_nm == 1.0
    assert d.stats.malformed == 3 and d.stats.unknown == 1 and d.stats.ignored == 3


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 0x7FF), st.binary(max_size=8), st.booleans(), st.booleans())
def test_any_frame_never_raises(can_id: int, data: bytes, remote: bool, ext: bool) -> None:
    d = armed_drive()
    d.handle(Frame(can_id, data, remote, ext), 0.0)
    d.tick(0.002)


def test_reboot_is_silent_then_idle_with_errors_cleared() -> None:
    d = armed_drive()
    run(d, 0.0, 0.2)  # watchdog error
    assert d.active_errors
    d.handle(cmd(oc.Reboot()), 0.2)
    assert d.rebooting
    quiet = run(d, 0.2, 0.498)
    assert quiet == [] and d.handle(rtr(oc.CmdId.GET_ERROR), 0.3) == []
    back = run(d, 0.498, 0.6)
    hb = of_type(back, oc.Heartbeat)
    assert hb and hb[0].axis_state == oc.AxisState.IDLE and hb[0].axis_error == 0
    assert of_type(back, oc.GetEncoderEstimates)
    assert d.stats.reboots == 1
