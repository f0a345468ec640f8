"""The ground station's exception tree (it never imports ``onboard``, so it has its own).

Every error a user can cause is a :class:`GcsError` whose message is ONE line saying what was
wrong and what to do; ``spherepilot-gcs`` prints it on stderr and exits with ``exit_code``
(2 bad usage or input, 1 the operation failed), never with a traceback.
"""

from __future__ import annotations

EXIT_FAILED, EXIT_USAGE = 1, 2


class GcsError(Exception):
    """Base class: a one-line, user-facing error; the operation failed (exit 1)."""

    exit_code = EXIT_FAILED

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(message.split()))  # guarantee one line

    @property
    def message(self) -> str:
        """The one-line message."""
        return str(self.args[0])


class InputError(GcsError):
    """Bad input: a missing or malformed file, a bad value, a mode this vehicle lacks (exit 2)."""

    exit_code = EXIT_USAGE


class LinkError(GcsError):
    """The MAVLink connection cannot be opened or used."""


class NoVehicleError(LinkError):
    """No vehicle heartbeat within the time-out."""


class NoReplyError(GcsError):
    """The vehicle did not answer (no ACK, no PARAM_VALUE, no mission message) in time."""


class RefusedError(GcsError):
    """The vehicle answered no (a COMMAND_ACK, PARAM_VALUE echo or MISSION_ACK refusal);
    ``reply`` is the refused command's :class:`~ground.mavlink.mavtypes.CommandReply` when there
    is one."""

    def __init__(self, message: str, reply: object | None = None) -> None:
        super().__init__(message)
        self.reply = reply
