"""F-AIHSMC's adaptive laws: dead zone and leakage (sigma-modification), and refusals of
settings a gains file may hold (found by ``make fuzz``)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from onboard.control.faihsmc import PRESETS, FaiHsmc, FaiHsmcGains, FaiHsmcVariant, config_with
from onboard.control.gains_file import load_gains_file
from onboard.control.registry import ControllerConfigError, make_controller

DT_S = 0.002


def adapted(**gains: float) -> FaiHsmc:
    c = FaiHsmc(config_with(PRESETS["default"], **{"adapt_deadzone": 0.0, "leak_per_s": 0.0,
                                                   **gains}))
    c._mu, c._eta = [1.0, 1.0], [1.0, 1.0]
    return c


def test_given_s_inside_the_dead_zone_then_the_estimates_do_not_move() -> None:
    c = adapted(adapt_deadzone=1.0)
    c._adapt_lyapunov_smooth(0.9, 0.5, -0.5, 0.02, -0.02, DT_S)
    assert c._mu == [1.0, 1.0] and c._eta == [1.0, 1.0]
    c._adapt_lyapunov_smooth(1.5, 0.5, -0.5, 0.1, 0.1, DT_S)  # S_D = 0.5 outside
    ref = adapted()
    ref._adapt_lyapunov_smooth(0.5, 0.5, -0.5, 0.1, 0.1, DT_S)
    assert c._mu == ref._mu and c._eta == ref._eta


def test_given_leakage_and_no_surface_error_then_the_estimates_relax_to_their_start() -> None:
    c = adapted(leak_per_s=0.5)
    for _ in range(round(2.0 / DT_S)):  # 2 s = one time constant
        c._adapt_lyapunov_smooth(0.0, 0.0, 0.0, 0.0, 0.0, DT_S)
    assert c._mu[0] == pytest.approx(math.exp(-1.0), rel=1e-3)
    generic = adapted(leak_per_s=0.5)
    for _ in range(round(2.0 / DT_S)):  # the general path does the same
        generic._adapt(0.0, [0.0, 0.0], [0.0, 0.0], DT_S)
    assert generic._mu == pytest.approx(c._mu) and generic._eta == pytest.approx(c._eta)


@pytest.mark.parametrize("bad", [
    {"sat_boundary": 0.0}, {"sat_boundary": math.nan}, {"mu_max": -1.0},
    {"adapt_deadzone": -1.0}, {"leak_per_s": math.nan},
])
def test_given_gains_the_law_cannot_use_then_they_are_refused(bad: dict[str, float]) -> None:
    with pytest.raises(ValueError, match=next(iter(bad))):
        FaiHsmcGains(**bad)


@pytest.mark.parametrize(("bad", "match"), [
    ({"fractional": "fai-hsmc"}, "fractional"), ({"torque_solve": "k.key"}, "torque_solve"),
    ({"gravity_factor": 0.0}, "gravity_factor"),
    ({"fractional_options": (("allow_unsigned_read", 1),)}, "allow_unsigned_read"),
])
def test_given_a_variant_that_does_not_exist_then_it_is_refused(bad: dict[str, object],
                                                                 match: str) -> None:
    with pytest.raises(ValueError, match=match):
        FaiHsmcVariant(**bad)  # type: ignore[arg-type]


@pytest.mark.parametrize(("settings", "match"), [
    ({"k1": "abc"}, r"k1 = 'abc': must be a number in \[0.01, 20\] 1/s"),
    ({"k1": math.inf}, "k1 = inf: must be a number"), ({"k1": True}, "k1 = True: must be a number"),
    ({"fractional": 3}, "must be one of cfe, oustaloup, gl"),
    ({"fractional_options": 2.0}, "must be a table"),
])
def test_given_settings_of_the_wrong_kind_then_make_controller_refuses_them(
    settings: dict[str, object], match: str
) -> None:
    with pytest.raises(ControllerConfigError, match=match):
        make_controller("fai-hsmc", settings=settings)
    with pytest.raises(ControllerConfigError, match=r"kp_rad_s_m = \[1.0\]: must be a number"):
        make_controller("pid", settings={"kp_rad_s_m": [1.0]})  # the baselines too


def test_given_a_gains_file_that_is_not_utf8_then_one_line_refusal(tmp_path: Path) -> None:
    path = tmp_path / "g.toml"
    path.write_bytes(b"controller = \"pid\"\n# \xff\xfe\n")
    with pytest.raises(ControllerConfigError, match="not UTF-8") as info:
        load_gains_file(path)
    assert "\n" not in str(info.value)
