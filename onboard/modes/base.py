"""What every mode implements (ArduPilot Rover style: one file per mode, enter/update/exit).

Mode numbers are Rover's, so MAVProxy and QGroundControl show the right names in
``custom_mode``: HOLD 4, AUTO 10, GUIDED 15.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

from onboard.msgs import PlanarState, Reference


class Mode(ABC):
    """A source of references for the controller."""

    name: str
    number: int
    #: True when the mode wants the vehicle to switch to HOLD (e.g. a finished mission).
    finished: bool = False

    @abstractmethod
    def enter(self, now_s: float, state: PlanarState) -> None:
        """Take over from the previous mode with the robot at ``state``."""

    @abstractmethod
    def update(self, now_s: float, state: PlanarState) -> Reference:
        """The reference for this tick."""

    @abstractmethod
    def shift(self, dx_m: float) -> None:
        """The position estimate jumped by ``dx_m`` (an RTK reset): move the reference, and
        anything measured from it, by the same, so the jump is not a tracking error."""

    def exit(self) -> None:  # noqa: B027  (an optional hook, empty on purpose)
        """Leave the mode (nothing to release by default)."""
