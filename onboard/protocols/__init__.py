"""Pure byte codecs for the robot-side wire protocols, shared by the onboard drivers and the
simulator's device emulators (one copy of every frame layout in the project; no I/O here).

- :mod:`onboard.protocols.odrive_can`: ODrive CANSimple (firmware 0.6 layout) drive frames,
  described for nodes 0 and 1 by the shipped ``odrive_cansimple.dbc``.
- :mod:`onboard.protocols.xbus`: Xsens Xbus framing and MTData2 IMU samples.
- :mod:`onboard.protocols.nmea`: NMEA 0183 GGA/VTG/GST generation and a streaming reader.

Decoders and stream readers never raise on bad input: they return a structured error or count
and skip it. Encoders raise :class:`EncodeError` (a ``ValueError``) when a message cannot be
represented on the wire, which is always the caller's bug.
"""

from onboard.protocols.errors import EncodeError

__all__ = ["EncodeError"]
