"""``CanDriveClient.wait_for_any_encoder``: the lockstep clock's wait for a period's first
frame, from whichever drive it comes."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import can
import pytest

from onboard.drivers.can_drive import CanDriveClient
from onboard.drivers.drive_types import DriveClientConfig
from onboard.protocols import odrive_can as oc


@pytest.fixture
def pair(open_bus: Callable[[], can.BusABC],
         clock: Any) -> Iterator[tuple[CanDriveClient, can.BusABC]]:
    c = CanDriveClient(open_bus(), DriveClientConfig(nodes=(0, 1)), time_fn=clock).start()
    yield c, open_bus()
    c.close()


def estimate(node: int) -> can.Message:
    arb, data = oc.encode(oc.GetEncoderEstimates(0.0, 0.0), node)
    return can.Message(arbitration_id=arb, data=data, is_extended_id=False)


def test_given_a_frame_from_either_drive_then_the_wait_returns(
    pair: tuple[CanDriveClient, can.BusABC]
) -> None:
    client, drives = pair
    t0 = time.monotonic()
    assert not client.wait_for_any_encoder({0: 0, 1: 0}, 0.05)
    assert time.monotonic() - t0 >= 0.045
    threading.Timer(0.05, lambda: drives.send(estimate(1))).start()
    assert client.wait_for_any_encoder({0: 0, 1: 0}, 2.0)
    assert client.encoder_frames(1) == 1
    # counts passed in: a frame that already arrived is not missed, an old one not re-counted
    assert client.wait_for_any_encoder({0: 0, 1: 0}, 0.0)
    assert not client.wait_for_any_encoder({0: 0, 1: 1}, 0.05)
