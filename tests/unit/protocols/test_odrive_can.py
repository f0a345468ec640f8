"""ODrive CANSimple codec: round trips, RTR requests and malformed frames."""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from onboard.protocols import odrive_can as oc
from onboard.protocols.errors import EncodeError

F32 = st.floats(width=32, allow_nan=False, allow_infinity=False)
U8 = st.integers(0, 0xFF)
U32 = st.integers(0, 0xFFFF_FFFF)

MESSAGES: st.SearchStrategy[oc.Message] = st.one_of(
    st.builds(oc.GetVersion, U8, U8, U8, U8, U8, U8, U8, U8),
    st.builds(oc.Heartbeat, U32, U8, U8, st.booleans()),
    st.builds(oc.Estop),
    st.builds(oc.GetError, U32, U32),
    st.builds(oc.SetAxisState, U32),
    st.builds(oc.GetEncoderEstimates, F32, F32),
    st.builds(oc.SetControllerMode, U32, U32),
    st.builds(oc.SetInputTorque, F32),
    st.builds(oc.SetLimits, F32, F32),
    st.builds(oc.GetIq, F32, F32),
    st.builds(oc.GetTemperature, F32, F32),
    st.builds(oc.Reboot, U8),
    st.builds(oc.GetBusVoltageCurrent, F32, F32),
    st.builds(oc.ClearErrors, st.booleans()),
    st.builds(oc.GetTorques, F32, F32),
)
NODES = st.integers(0, oc.MAX_NODE_ID)


@settings(max_examples=300)
@given(msg=MESSAGES, node=NODES)
def test_every_message_round_trips_through_its_frame(msg: oc.Message, node: int) -> None:
    # given a message and a node, when encoded and decoded, then it is the same message
    arb_id, data = oc.encode(msg, node)
    assert oc.split_id(arb_id) == (node, msg.CMD_ID)
    assert len(data) == oc.dbc_length(msg.CMD_ID)
    assert oc.decode(arb_id, data) == msg


def test_the_hot_path_frames_have_the_documented_bytes() -> None:
    # torque 1.5 N m to node 1: id 0x2E, little-endian f32, zero padded to 8 bytes
    assert oc.encode(oc.SetInputTorque(1.5), 1) == (0x2E, b"\x00\x00\xc0\x3f" + bytes(4))
    frame = struct.pack("<ff", 2.25, -0.5)
    assert oc.decode(0x009, frame) == oc.GetEncoderEstimates(pos_turns=2.25, vel_turns_s=-0.5)
    hb = oc.decode(0x021, bytes.fromhex("0000000208000100"))
    assert hb == oc.Heartbeat(0x0200_0000, oc.AxisState.CLOSED_LOOP_CONTROL, 0, True)
    assert isinstance(hb, oc.Heartbeat) and hb.axis_state is oc.AxisState.CLOSED_LOOP_CONTROL
    assert oc.AxisError(hb.axis_error) is oc.AxisError.ESTOP_REQUESTED


def test_enums_decode_to_members_and_unknown_values_to_ints() -> None:
    mode = oc.decode(*oc.encode(oc.SetControllerMode(1, 1), 0))
    assert mode == oc.SetControllerMode(oc.ControlMode.TORQUE_CONTROL, oc.InputMode.PASSTHROUGH)
    assert isinstance(mode, oc.SetControllerMode)
    assert mode.control_mode is oc.ControlMode.TORQUE_CONTROL
    odd = oc.decode(0x001, bytes([0, 0, 0, 0, 200, 99, 0, 0]))
    assert isinstance(odd, oc.Heartbeat)
    assert odd.axis_state == 200 and not isinstance(odd.axis_state, oc.AxisState)


def test_short_frames_from_older_hosts_are_accepted_and_padding_ignored() -> None:
    # Set_Axis_State with DLC 4 and Clear_Errors with DLC 0 are still understood
    closed_loop = oc.SetAxisState(oc.AxisState.CLOSED_LOOP_CONTROL)
    assert oc.decode(0x007, struct.pack("<I", 8)) == closed_loop
    assert oc.decode(0x018, b"") == oc.ClearErrors(identify=False)
    assert oc.decode(0x00E, struct.pack("<f", 0.25)) == oc.SetInputTorque(0.25)


@pytest.mark.parametrize("cmd", sorted(oc.REQUESTABLE))
def test_get_messages_are_requested_with_remote_frames(cmd: oc.CmdId) -> None:
    # given a request for node 1, then the emulator side decodes it as a RemoteRequest
    arb_id, dlc = oc.encode_request(cmd, 1)
    assert arb_id == 1 << 5 | cmd and dlc == oc.dbc_length(cmd) == 8
    assert oc.decode(arb_id, b"", is_remote=True) == oc.RemoteRequest(node_id=1, cmd_id=cmd)


def test_remote_frames_for_commands_are_rejected() -> None:
    with pytest.raises(EncodeError):
        oc.encode_request(oc.CmdId.SET_INPUT_TORQUE, 0)
    err = oc.decode(0x00E, b"", is_remote=True)
    assert isinstance(err, oc.DecodeError) and err.reason is oc.DecodeReason.NOT_REQUESTABLE


@pytest.mark.parametrize(
    ("arb_id", "data", "reason"),
    [
        (0x009, bytes(7), oc.DecodeReason.BAD_LENGTH),  # truncated estimates
        (0x009, bytes(9), oc.DecodeReason.BAD_LENGTH),  # longer than classic CAN
        (0x001, bytes(6), oc.DecodeReason.BAD_LENGTH),
        (0x016, b"", oc.DecodeReason.BAD_LENGTH),
        (0x004, bytes(8), oc.DecodeReason.UNKNOWN_COMMAND),  # RxSdo: not implemented here
        (0x01F, b"", oc.DecodeReason.UNKNOWN_COMMAND),
        (0x800, bytes(8), oc.DecodeReason.BAD_ID),  # 29-bit / out of range
        (-1, bytes(8), oc.DecodeReason.BAD_ID),
        (0x009, struct.pack("<ff", math.nan, 0.0), oc.DecodeReason.NON_FINITE),
        (0x00E, struct.pack("<f", math.inf) + bytes(4), oc.DecodeReason.NON_FINITE),
        (0x017, struct.pack("<ff", 24.0, -math.inf), oc.DecodeReason.NON_FINITE),
    ],
)
def test_bad_frames_give_a_decode_error_value(
    arb_id: int, data: bytes, reason: oc.DecodeReason
) -> None:
    result = oc.decode(arb_id, data)
    assert result == oc.DecodeError(arb_id, reason, len(data))


def test_non_finite_floats_pass_when_asked_for() -> None:
    arb_id, data = oc.encode(oc.GetEncoderEstimates(math.nan, math.inf), 0)
    result = oc.decode(arb_id, data, allow_non_finite=True)
    assert isinstance(result, oc.GetEncoderEstimates)
    assert math.isnan(result.pos_turns) and result.vel_turns_s == math.inf


@settings(max_examples=400)
@given(arb_id=st.integers(-10, 0x900), data=st.binary(max_size=12), remote=st.booleans())
def test_decode_never_raises_on_any_frame(arb_id: int, data: bytes, remote: bool) -> None:
    result = oc.decode(arb_id, data, remote)
    assert isinstance(result, (oc.DecodeError, oc.RemoteRequest)) or hasattr(result, "CMD_ID")


@pytest.mark.parametrize(
    ("msg", "node"),
    [
        (oc.SetInputTorque(1.0), 64),
        (oc.SetInputTorque(1.0), -1),
        (oc.SetInputTorque(1e39), 0),  # beyond float32
        (oc.SetAxisState(1 << 32), 0),
        (oc.Heartbeat(0, 256, 0, False), 0),
        (oc.Reboot(-1), 0),
    ],
)
def test_unrepresentable_messages_raise_encode_error(msg: oc.Message, node: int) -> None:
    with pytest.raises(EncodeError):
        oc.encode(msg, node)


def test_ids_follow_node_shift_five_or_command() -> None:
    assert oc.make_id(1, 0x0C) == 0x2C  # the ODrive documentation's example
    assert oc.split_id(0x7FF) == (63, 31)
    with pytest.raises(EncodeError):
        oc.make_id(0, 32)
