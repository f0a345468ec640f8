"""Vehicle modes, one file each (Rover mode numbers): HOLD (``hold``), GUIDED (``guided``) and
AUTO (``auto``, a mission of speed segments) behind one :class:`Mode` (``base``); each turns the
estimate into the controller's reference (``reference``: step or ramp)."""

from onboard.modes.auto import AutoMode, Mission, SpeedSegment
from onboard.modes.base import Mode
from onboard.modes.guided import GuidedMode
from onboard.modes.hold import HoldMode
from onboard.params import Param

MODE_NUMBERS = {HoldMode.number: "HOLD", AutoMode.number: "AUTO", GuidedMode.number: "GUIDED"}

MODE_PARAMS = (
    Param("GUID_REF", 1.0, 0.0, 1.0, "", "GUIDED reference: 0 step x_d = x0 + v t (the paper's), "
          "1 acceleration-limited ramp", integer=True),
    Param("AUTO_REF", 0.0, 0.0, 1.0, "", "AUTO reference: 0 step (the paper's experiments), "
          "1 acceleration-limited ramp", integer=True),
    Param("REF_ACC_MAX", 3.0, 0.1, 10.0, "m/s/s", "Acceleration limit of ramp references"),
    Param("GUID_TIMEOUT", 3.0, 0.1, 60.0, "s", "A streamed GUIDED velocity setpoint expires "
          "after this"),
    Param("HOLD_DECEL", 2.0, 0.1, 10.0, "m/s/s", "Deceleration of the HOLD reference"),
)

__all__ = [
    "MODE_NUMBERS", "MODE_PARAMS", "AutoMode", "GuidedMode", "HoldMode", "Mission", "Mode",
    "SpeedSegment",
]
