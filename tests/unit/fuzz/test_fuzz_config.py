"""Hostile configuration files: random TOML documents over the known tables and keys (any type,
NaN, infinities, huge integers, nested tables where values belong), random text and random
bytes, given to every loader of the onboard service (``VehicleConfig.from_toml``,
``DeviceConfig.from_toml``, ``DeviceConfig.from_sim_endpoints``). Expected: a configuration
whose values are usable, or ONE-line :class:`ConfigError`; never another exception."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from onboard.setup.config import VehicleConfig
from onboard.setup.devices import DeviceConfig
from onboard.support.errors import ConfigError

FUZZ = settings(max_examples=250, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])
TABLES = ["mavlink", "devices", "signing", "loop", "storage", "origin", "mounting"]
KEYS = ["urls", "sysid", "key", "allow_unsigned_read", "timestamp", "realtime", "params",
        "log_dir", "lat_deg", "lon_deg", "alt_m", "heading_deg", "encoder_sign",
        "imu_pitch_sign", "rtk_delay_s", "can", "imu", "rtk", "drives", "interface", "channel",
        "bitrate", "port", "baud", "nodes", "bogus"]
LOADERS: list[Callable[[Path], Any]] = [VehicleConfig.from_toml, DeviceConfig.from_toml]

scalars = st.one_of(
    st.integers(-(2**63), 2**63 - 1), st.sampled_from([0, 1, -1, 255, 256, 500, 921600]),
    st.floats(allow_nan=True, allow_infinity=True), st.booleans(),
    st.text(max_size=20), st.sampled_from(["udpout:127.0.0.1:14550", "nonsense", "", "/dev/null",
                                           "socketcan", "vcan0", "k.key"]))
values = st.one_of(scalars, st.lists(scalars, max_size=3))


def toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a TOML basic string (escapes included)
    return "[" + ", ".join(toml_value(x) for x in v) + "]"


@st.composite
def toml_documents(draw: st.DrawFn) -> str:
    """A syntactically valid TOML document over the known tables (and some unknown)."""
    lines: list[str] = []
    tables = draw(st.dictionaries(st.sampled_from([*TABLES, "extra"]), st.dictionaries(
        st.sampled_from(KEYS), st.one_of(values, st.dictionaries(st.sampled_from(KEYS), values,
                                                                 max_size=3)), max_size=5),
        max_size=4))
    if draw(st.booleans()):
        lines.append(f"{draw(st.sampled_from(TABLES))} = {toml_value(draw(values))}")
    for table, body in tables.items():
        if any(line.startswith(f"{table} =") for line in lines):
            continue
        lines.append(f"[{table}]")
        subtables = []
        for key, value in body.items():
            if isinstance(value, dict):
                subtables.append((key, value))
            else:
                lines.append(f"{key} = {toml_value(value)}")
        for key, sub in subtables:
            lines.append(f"[{table}.{key}]")
            lines.extend(f"{k} = {toml_value(v)}" for k, v in sub.items())
    return "\n".join(lines) + "\n"


def load_all(path: Path, loaders: list[Callable[[Path], Any]]) -> None:
    for loader in loaders:
        try:
            result = loader(path)
        except ConfigError as exc:
            assert "\n" not in str(exc) and str(exc)
            continue
        if isinstance(result, VehicleConfig):
            assert_usable(result)


def assert_usable(config: VehicleConfig) -> None:
    """What a loader accepts is within what the service can run with."""
    assert 1 <= config.sysid <= 255 and config.mavlink_urls
    assert all(isinstance(u, str) and u for u in config.mavlink_urls)
    o, m = config.origin, config.mounting
    for value in (o.lat_deg, o.lon_deg, o.altitude_msl_m, o.heading_deg, m.rtk_delay_s):
        assert math.isfinite(value)
    assert m.encoder_sign in (-1.0, 1.0) and m.imu_pitch_sign in (-1.0, 1.0)
    assert isinstance(config.signing_allow_unsigned_read, bool)


@pytest.fixture
def config_path(tmp_path: Path) -> Path:
    return tmp_path / "onboard.toml"


@FUZZ
@given(text=toml_documents())
def test_random_toml_documents_load_or_give_one_config_error(config_path: Path,
                                                             text: str) -> None:
    config_path.write_text(text, encoding="utf-8")
    load_all(config_path, LOADERS)


@FUZZ
@given(data=st.one_of(st.binary(max_size=300), st.text(max_size=200).map(str.encode),
                      toml_documents().map(lambda t: t.encode()[: len(t) // 2])))
def test_random_bytes_and_cut_documents_give_one_config_error(config_path: Path,
                                                              data: bytes) -> None:
    config_path.write_bytes(data)
    load_all(config_path, LOADERS)


json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-(2**70), 2**70),
              st.floats(), st.text(max_size=10)),  # NaN and Infinity: Python json reads them
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.sampled_from(
        ["can", "imu", "rtk", "drives", "interface", "channel", "port", "baud", "clock",
         "rate_hz", "x"]), inner, max_size=4), max_leaves=12)


absurd_json = st.one_of(st.floats(), st.integers(-(2**70), 2**70), st.text(max_size=8),
                        st.none(), st.booleans(), st.lists(st.integers(-5, 70), max_size=4))
endpoint_docs = st.fixed_dictionaries({}, optional={
    "can": st.fixed_dictionaries({}, optional={"interface": absurd_json,
                                               "channel": absurd_json}),
    "drives": absurd_json, "clock": absurd_json, "rate_hz": absurd_json,
    "imu": st.fixed_dictionaries({}, optional={"port": absurd_json, "baud": absurd_json}),
    "rtk": st.fixed_dictionaries({}, optional={"port": absurd_json, "baud": absurd_json}),
})


@FUZZ
@given(doc=st.one_of(json_values, endpoint_docs), raw=st.booleans())
def test_random_sim_endpoints_files_give_one_config_error(config_path: Path, doc: Any,
                                                          raw: bool) -> None:
    path = config_path.with_suffix(".json")
    path.write_text(json.dumps(doc)[:-1] if raw else json.dumps(doc), encoding="utf-8")
    load_all(path, [DeviceConfig.from_sim_endpoints])


def test_a_config_that_is_not_utf8_is_a_config_error(config_path: Path) -> None:
    config_path.write_bytes(b"[mavlink]\nsysid = 1\n# \xff\xfe\n")
    with pytest.raises(ConfigError, match="not UTF-8"):
        VehicleConfig.from_toml(config_path)


@pytest.mark.parametrize(("text", "reason"), [
    ("[mounting]\nencoder_sign = nan\n", "encoder_sign"),
    ("[mounting]\nimu_pitch_sign = 0.5\n", "imu_pitch_sign"),
    ("[mounting]\nrtk_delay_s = inf\n", "rtk_delay_s"),
    ("[mounting]\nrtk_delay_s = -0.1\n", "rtk_delay_s"),
    ("[origin]\nheading_deg = inf\n", "heading_deg"),
    ("[origin]\nalt_m = 1e300\n", "alt_m"),
    ("[origin]\nlon_deg = nan\n", "lon_deg"),
])
def test_absurd_values_found_by_fuzzing_are_refused(config_path: Path, text: str,
                                                    reason: str) -> None:
    config_path.write_text(text)
    with pytest.raises(ConfigError, match=reason) as info:
        VehicleConfig.from_toml(config_path)
    assert "\n" not in str(info.value)
