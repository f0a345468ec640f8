"""The one exception tree of the onboard side.

Every error a user can cause (bad configuration, a missing device, a refused command) is a
:class:`SpherePilotError` whose message is ONE line saying what was wrong and what to do; the
command line prints it as ``error: <message>`` and exits 2 (usage/config) or 1 (operation failed),
never with a traceback. Bugs are not ``SpherePilotError`` and keep their traceback.
"""

from __future__ import annotations


class SpherePilotError(Exception):
    """Base class: a one-line, user-facing error."""

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(message.split()))  # guarantee one line

    @property
    def message(self) -> str:
        """The one-line message."""
        return str(self.args[0])


class ConfigError(SpherePilotError):
    """A configuration file or an endpoints file is missing, unreadable or invalid."""


class DeviceError(SpherePilotError):
    """A device (CAN bus, serial port) cannot be opened or used."""


class CommandError(SpherePilotError, ValueError):
    """A command was refused before reaching the wire (non-finite setpoint, unknown node)."""
