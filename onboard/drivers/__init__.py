"""Device drivers: CAN drive client, IMU reader, RTK reader (open / read / write / close,
health). They speak the wire through the codecs of :mod:`onboard.protocols` and take their
bus, port and clock from the caller (composition roots build them).

- :mod:`onboard.drivers.can_drive`: :class:`CanDriveClient` over any python-can bus.
- :mod:`onboard.drivers.imu`: :class:`ImuReader` (Xsens MTData2 over pyserial).
- :mod:`onboard.drivers.rtk`: :class:`RtkReader` (NMEA GGA/VTG/GST over pyserial).
"""

from onboard.drivers.can_drive import CanDriveClient, open_can_bus
from onboard.drivers.drive_types import DriveBusStats, DriveClientConfig, DriveFault, DriveSnapshot
from onboard.drivers.imu import ImuReader, ImuReading, ImuSnapshot
from onboard.drivers.rtk import RtkFix, RtkReader, RtkSnapshot
from onboard.drivers.serial_reader import open_serial

__all__ = [
    "CanDriveClient", "DriveBusStats", "DriveClientConfig", "DriveFault", "DriveSnapshot",
    "ImuReader", "ImuReading", "ImuSnapshot", "RtkFix", "RtkReader", "RtkSnapshot",
    "open_can_bus", "open_serial",
]
