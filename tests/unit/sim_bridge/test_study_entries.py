"""``--controllers controller/preset`` entries of the desk studies."""

from __future__ import annotations

import pytest

from sim_bridge.studies.common import StudyUsageError, check_controllers, controller_gains


def test_study_entries_name_a_preset_beside_the_controller() -> None:
    assert check_controllers(["fai-hsmc", "fai-hsmc/fractional"]) == [
        "fai-hsmc", "fai-hsmc/fractional"]
    gains = controller_gains(["fai-hsmc/fractional"], None)["fai-hsmc/fractional"]
    assert (gains.preset, gains.settings) == ("fractional", ())
    with pytest.raises(StudyUsageError, match="preset"):
        check_controllers(["fai-hsmc/nope"])
    with pytest.raises(StudyUsageError, match="controller"):
        check_controllers(["lqr/fractional"])
