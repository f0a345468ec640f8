"""The simulator's multi-process virtual CAN bus, as a python-can interface.

Any number of processes on this machine share one CAN bus through a small hub on loopback TCP
(127.0.0.1 only, never another address)::

    python -m sim_bridge.vcan --port 29536          # or VirtualCanHub(port).start() in-process
    bus = can.Bus(interface="spherepilot_vcan", channel="127.0.0.1:29536")
    CAN_INTERFACE=spherepilot_vcan CAN_CHANNEL=127.0.0.1:29536 spherepilot-onboard run

CAN semantics: every bus sees every frame sent by the others, in the single order the hub
serialises them; its own only with ``receive_own_messages=True``. Channel syntax: see
:func:`sim_bridge.vcan.wire.parse_channel`; framing: :mod:`sim_bridge.vcan.wire`; slow clients
and drops: :mod:`sim_bridge.vcan.hub`.
"""

from sim_bridge.vcan.bus import VirtualCanBus
from sim_bridge.vcan.hub import VirtualCanHub
from sim_bridge.vcan.wire import DEFAULT_PORT, INTERFACE_NAME, InvalidFrameError, parse_channel

__all__ = ["DEFAULT_PORT", "INTERFACE_NAME", "InvalidFrameError", "VirtualCanBus",
           "VirtualCanHub", "parse_channel"]
