"""Vehicle modes: HOLD, GUIDED, AUTO (Rover mode numbers)."""

from onboard.modes.auto import AutoMode, Mission, SpeedSegment
from onboard.modes.base import Mode
from onboard.modes.guided import GuidedMode
from onboard.modes.hold import HoldMode

MODE_NUMBERS = {HoldMode.number: "HOLD", AutoMode.number: "AUTO", GuidedMode.number: "GUIDED"}

__all__ = ["MODE_NUMBERS", "AutoMode", "GuidedMode", "HoldMode", "Mission", "Mode", "SpeedSegment"]
