"""The I/O-free simulation core: what one torque command / one period produces."""

from __future__ import annotations

import math

from onboard.protocols import odrive_can as oc
from onboard.protocols import xbus
from sim_bridge.emulators.drive import Frame
from sim_bridge.service.faults import DriveReset, FaultConfig
from sim_bridge.service.simulation import SimConfig, Simulation

ARM = Frame(*oc.encode(oc.SetAxisState(oc.AxisState.CLOSED_LOOP_CONTROL), 0))


def torque(value: float, node: int = 0) -> Frame:
    return Frame(*oc.encode(oc.SetInputTorque(value), node))


def run(sim: Simulation, torques: list[float]) -> tuple[list[Frame], bytes, bytes]:
    """Lockstep by hand: each command, then one step. Returns frames, IMU and RTK bytes."""
    frames: list[Frame] = []
    imu, rtk = bytearray(), bytearray()
    sim.receive(ARM)
    for tau in torques:
        answers, advances = sim.receive(torque(tau))
        assert answers == [] and advances
        out = sim.step()
        frames += out.frames
        imu += b"".join(out.imu)
        rtk += b"".join(out.rtk)
    return frames, bytes(imu), bytes(rtk)


def encoders(frames: list[Frame], node: int) -> list[oc.GetEncoderEstimates]:
    out = []
    for f in frames:
        m = oc.decode(f.arbitration_id, f.data)
        if isinstance(m, oc.GetEncoderEstimates) and oc.split_id(f.arbitration_id)[0] == node:
            out.append(m)
    return out


TORQUES = [1.5 * math.sin(0.01 * k) for k in range(1000)]


def test_same_seed_and_commands_give_identical_streams() -> None:
    a = run(Simulation(SimConfig(course="flat", seed=11)), TORQUES)
    b = run(Simulation(SimConfig(course="flat", seed=11)), TORQUES)
    assert a == b
    c = run(Simulation(SimConfig(course="flat", seed=12)), TORQUES)
    assert c[0] == a[0] and c[1] != a[1]  # same physics, other sensor noise


def test_each_period_emits_both_encoders_and_sensors_at_their_rates() -> None:
    sim = Simulation(SimConfig(course="flat"))
    frames, imu, rtk = run(sim, [0.5] * 500)  # 1 s
    assert len(encoders(frames, 0)) == len(encoders(frames, 1)) == 500
    assert len(xbus.XbusDeframer().feed(imu)) == 401
    assert rtk.count(b"GGA") == 20
    assert sim.time_s == 1.0


def test_node0_torque_moves_the_plant_and_its_encoder_measures_theta_plus_phi() -> None:
    sim = Simulation(SimConfig(course="flat"))
    frames, _, _ = run(sim, [2.0] * 250)
    s = sim.state
    enc = encoders(frames, 0)[-1]
    assert abs(s.x_m) > 1e-3 and abs(s.phi_rad) > 1e-3
    assert math.isclose(enc.pos_turns, (s.theta_rad + s.phi_rad) / (2 * math.pi), rel_tol=1e-6)
    assert encoders(frames, 1)[-1].pos_turns == 0.0


def test_commands_to_node1_do_not_advance_time() -> None:
    sim = Simulation(SimConfig())
    answers, advances = sim.receive(torque(1.0, node=1))
    assert not advances
    rtr = Frame(oc.encode_request(oc.CmdId.GET_BUS_VOLTAGE_CURRENT, 1)[0], b"", True)
    answers, advances = sim.receive(rtr)
    assert len(answers) == 1 and not advances
    assert sim.time_s == 0.0


def test_rx_drops_still_tick_but_the_drive_never_sees_the_command() -> None:
    sim = Simulation(SimConfig(faults=FaultConfig(can_rx_drop_rate=1.0)))
    sim.receive(ARM)
    _, advances = sim.receive(torque(3.0))
    assert advances and sim.drives[0].input_torque_nm == 0.0
    assert sim.stats.rx_dropped == 2


def test_tx_drops_are_seeded() -> None:
    def kept(seed: int) -> list[Frame]:
        sim = Simulation(SimConfig(seed=seed, faults=FaultConfig(can_tx_drop_rate=0.5)))
        return run(sim, [0.0] * 200)[0]

    a = kept(1)
    assert a == kept(1) and 150 < len(a) < 270  # 404 sent, about half kept


def test_drive_reset_silences_the_drive_for_0_3s_then_idle() -> None:
    sim = Simulation(SimConfig(course="flat", faults=FaultConfig(
        drive_resets=(DriveReset(0, 0.5),))))
    sim.receive(ARM)
    silent = []
    for k in range(1, 501):
        sim.receive(torque(0.2))
        out = sim.step()
        if not [f for f in out.frames if oc.split_id(f.arbitration_id)[0] == 0]:
            silent.append(k * sim.dt_s)
    assert math.isclose(silent[0], 0.5) and math.isclose(silent[-1], 0.798)
    assert len(silent) == 150
    assert sim.drives[0].axis_state == oc.AxisState.IDLE
    assert sim.stats.resets_done == 1
