"""The shipped DBC and the hot-path struct codec describe the same frames, bit for bit.

cantools packs and unpacks from the DBC's own start bits, lengths and types, so this checks the
hand-written ``struct`` layouts against an independent description of the protocol.
"""

from __future__ import annotations

from dataclasses import astuple, fields

import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from onboard.protocols import odrive_can as oc

# codec class -> (DBC message name without the AxisN_ prefix, DBC signal of each field in order)
DBC_NAMES: dict[type, tuple[str, tuple[str, ...]]] = {
    oc.GetVersion: ("Get_Version", (
        "Protocol_Version", "Hw_Version_Major", "Hw_Version_Minor", "Hw_Version_Variant",
        "Fw_Version_Major", "Fw_Version_Minor", "Fw_Version_Revision", "Fw_Version_Unreleased")),
    oc.Heartbeat: ("Heartbeat", (
        "Axis_Error", "Axis_State", "Procedure_Result", "Trajectory_Done_Flag")),
    oc.Estop: ("Estop", ()),
    oc.GetError: ("Get_Error", ("Active_Errors", "Disarm_Reason")),
    oc.SetAxisState: ("Set_Axis_State", ("Axis_Requested_State",)),
    oc.GetEncoderEstimates: ("Get_Encoder_Estimates", ("Pos_Estimate", "Vel_Estimate")),
    oc.SetControllerMode: ("Set_Controller_Mode", ("Control_Mode", "Input_Mode")),
    oc.SetInputTorque: ("Set_Input_Torque", ("Input_Torque",)),
    oc.SetLimits: ("Set_Limits", ("Velocity_Limit", "Current_Limit")),
    oc.GetIq: ("Get_Iq", ("Iq_Setpoint", "Iq_Measured")),
    oc.GetTemperature: ("Get_Temperature", ("FET_Temperature", "Motor_Temperature")),
    oc.Reboot: ("Reboot", ("Action",)),
    oc.GetBusVoltageCurrent: ("Get_Bus_Voltage_Current", ("Bus_Voltage", "Bus_Current")),
    oc.ClearErrors: ("Clear_Errors", ("Identify",)),
    oc.GetTorques: ("Get_Torques", ("Torque_Target", "Torque_Estimate")),
}

F32 = st.floats(width=32, allow_nan=False, allow_infinity=False)
U8 = st.integers(0, 0xFF)
U32 = st.integers(0, 0xFFFF_FFFF)
STRATEGIES: dict[type, st.SearchStrategy] = {
    oc.GetVersion: st.builds(oc.GetVersion, U8, U8, U8, U8, U8, U8, U8, U8),
    oc.Heartbeat: st.builds(oc.Heartbeat, U32, U8, U8, st.booleans()),
    oc.Estop: st.builds(oc.Estop),
    oc.GetError: st.builds(oc.GetError, U32, U32),
    oc.SetAxisState: st.builds(oc.SetAxisState, U32),
    oc.GetEncoderEstimates: st.builds(oc.GetEncoderEstimates, F32, F32),
    oc.SetControllerMode: st.builds(oc.SetControllerMode, U32, U32),
    oc.SetInputTorque: st.builds(oc.SetInputTorque, F32),
    oc.SetLimits: st.builds(oc.SetLimits, F32, F32),
    oc.GetIq: st.builds(oc.GetIq, F32, F32),
    oc.GetTemperature: st.builds(oc.GetTemperature, F32, F32),
    oc.Reboot: st.builds(oc.Reboot, U8),
    oc.GetBusVoltageCurrent: st.builds(oc.GetBusVoltageCurrent, F32, F32),
    oc.ClearErrors: st.builds(oc.ClearErrors, st.booleans()),
    oc.GetTorques: st.builds(oc.GetTorques, F32, F32),
}


@pytest.fixture(scope="module")
def db():  # noqa: ANN201 - cantools.database.Database
    with oc.dbc_file().open("r") as fh:
        return cantools.database.load_string(fh.read(), database_format="dbc")


def _signals(msg: oc.Message) -> dict[str, int | float]:
    names = DBC_NAMES[type(msg)][1]
    values = astuple(msg)
    return {n: (int(v) if isinstance(v, bool) else v) for n, v in zip(names, values, strict=True)}


def test_dbc_describes_exactly_the_codec_commands_for_nodes_0_and_1(db) -> None:  # noqa: ANN001
    # given the DBC, then it has one message per codec command per node, at the codec's id
    expected = {}
    for node in (0, 1):
        for cls, (name, sig_names) in DBC_NAMES.items():
            expected[f"Axis{node}_{name}"] = (oc.make_id(node, cls.CMD_ID), sig_names)
            assert len(sig_names) == len(fields(cls))
    actual = {m.name: (m.frame_id, tuple(s.name for s in m.signals)) for m in db.messages}
    assert {k: v[0] for k, v in actual.items()} == {k: v[0] for k, v in expected.items()}
    for name, (_, sig_names) in expected.items():
        assert set(actual[name][1]) == set(sig_names)
    assert all(not m.is_extended_frame for m in db.messages)
    assert {c.CMD_ID for c in DBC_NAMES} == set(oc.CmdId)


@settings(max_examples=40, deadline=None)
@given(data=st.data())
@pytest.mark.parametrize("cls", list(DBC_NAMES), ids=lambda c: c.__name__)
def test_struct_encoder_and_dbc_agree_bit_for_bit(db, cls: type, data: st.DataObject) -> None:  # noqa: ANN001
    # given random field values, when encoded by the codec and by cantools from the DBC,
    # then the bytes are identical and each side decodes the other's frame to the same values
    msg = data.draw(STRATEGIES[cls])
    node = data.draw(st.sampled_from((0, 1)))
    arb_id, payload = oc.encode(msg, node)
    dbc_msg = db.get_message_by_name(f"Axis{node}_{DBC_NAMES[cls][0]}")
    assert dbc_msg.frame_id == arb_id
    assert dbc_msg.length == len(payload)
    signals = _signals(msg)
    assert dbc_msg.encode(signals, scaling=False, strict=True) == payload
    assert dbc_msg.decode(payload, decode_choices=False, scaling=False) == signals
    assert oc.decode(arb_id, dbc_msg.encode(signals, scaling=False)) == msg
