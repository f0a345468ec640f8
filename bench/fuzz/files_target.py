"""Configuration and gains files: random TOML over the known tables and keys (any type, NaN,
infinities, 2^63, nested tables), random bytes, cut documents, random endpoint JSON, random
gains files over every controller's fields. Expected: a usable result or ONE one-line
refusal (ConfigError; ControllerConfigError or ValueError for gains); a controller built from
an accepted gains file steps with a finite torque within its limit, or refuses to build."""

from __future__ import annotations

import json
import math
import random
import tempfile
from collections.abc import Callable, Mapping
from dataclasses import fields
from pathlib import Path
from typing import Any

from bench.fuzz.gen import absurd_float
from bench.fuzz.harness import Tally
from onboard.control import faihsmc
from onboard.control.gains_file import load_gains_file
from onboard.control.registry import (
    CONTROLLER_NAMES,
    ControllerConfigError,
    make_controller,
    preset_names,
    setting_names,
)
from onboard.msgs import PlanarState, Reference
from onboard.setup.config import VehicleConfig
from onboard.setup.devices import DeviceConfig
from onboard.support.errors import ConfigError

TABLES = ("mavlink", "devices", "signing", "loop", "storage", "origin", "mounting", "extra")
KEYS = ("urls", "sysid", "key", "allow_unsigned_read", "timestamp", "realtime", "params",
        "log_dir", "lat_deg", "lon_deg", "alt_m", "heading_deg", "encoder_sign",
        "imu_pitch_sign", "rtk_delay_s", "can", "imu", "rtk", "drives", "interface", "channel",
        "bitrate", "port", "baud", "nodes", "bogus")
STRINGS = ("udpout:127.0.0.1:14550", "nonsense", "", "/dev/null", "socketcan", "vcan0", "k.key",
           "cfe", "oustaloup", "gl", "default", "paper", "lyapunov", "fai-hsmc", "pid", "\u00e9")
ENDPOINT_KEYS = ("can", "imu", "rtk", "drives", "interface", "channel", "port", "baud", "clock",
                 "rate_hz", "x")
STEPS = 5


def scalar(rng: random.Random) -> Any:
    kind = rng.randrange(6)
    if kind == 0:
        return rng.randint(-(2**63), 2**63 - 1)
    if kind == 1:
        return rng.choice((0, 1, -1, 255, 256, 500, 921600))
    if kind == 2:
        return absurd_float(rng) if rng.random() < 0.7 else rng.uniform(-100, 100)
    if kind == 3:
        return rng.random() < 0.5
    return rng.choice(STRINGS)


def value(rng: random.Random) -> Any:
    return [scalar(rng) for _ in range(rng.randint(0, 3))] if rng.random() < 0.2 else scalar(rng)


def toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a TOML basic string
    return "[" + ", ".join(toml_value(x) for x in v) + "]"


def toml_document(rng: random.Random, tables: Mapping[str, tuple[str, ...]]) -> str:
    """A valid TOML document: a few tables of ``tables`` (name -> keys), sub-tables too."""
    lines: list[str] = []
    for table in rng.sample(list(tables), rng.randint(0, min(4, len(tables)))):
        lines.append(f"[{table}]")
        keys = tables[table]
        for key in rng.sample(keys, rng.randint(0, min(5, len(keys)))):
            lines.append(f"{key} = {toml_value(value(rng))}")
        if rng.random() < 0.3:
            lines.append(f"[{table}.{rng.choice(keys)}]")
            lines.extend(f"{k} = {toml_value(value(rng))}" for k in rng.sample(KEYS, 2))
    return "\n".join(lines) + "\n"


def hostile_bytes(rng: random.Random, document: str) -> bytes:
    """The document, or it cut, or random bytes / text."""
    kind = rng.randrange(5)
    if kind == 0:
        return rng.randbytes(rng.randint(0, 300))
    if kind == 1:
        data = document.encode()
        return data[: rng.randint(0, len(data))]
    return document.encode()


def one_line(exc: BaseException) -> bool:
    return bool(str(exc)) and "\n" not in str(exc)


def check_config(config: VehicleConfig) -> str | None:
    """What an accepted configuration must satisfy (None: fine)."""
    o, m = config.origin, config.mounting
    if not (1 <= config.sysid <= 255 and config.mavlink_urls
            and all(isinstance(u, str) and u for u in config.mavlink_urls)):
        return f"accepted sysid {config.sysid!r} / urls {config.mavlink_urls!r}"
    if not all(math.isfinite(v) for v in (o.lat_deg, o.lon_deg, o.altitude_msl_m,
                                          o.heading_deg, m.rtk_delay_s)):
        return f"accepted a non-finite origin or mounting: {o}, {m}"
    if m.encoder_sign not in (-1.0, 1.0) or m.imu_pitch_sign not in (-1.0, 1.0):
        return f"accepted mounting signs {m}"
    return None


def _load(tally: Tally, path: Path, loader: Callable[[Path], Any],
          refusals: tuple[type[BaseException], ...]) -> Any:
    try:
        return loader(path)
    except refusals as exc:
        tally.refusals += 1
        if not one_line(exc):
            tally.violation(f"refusal not one line: {exc!r}")
    except Exception as exc:  # noqa: BLE001
        tally.crash(exc)
    return None


def run_config(tally: Tally, budget: int, rng: random.Random) -> None:
    """Half TOML to both TOML loaders, half endpoint JSON (one input = one file)."""
    tables = {t: KEYS for t in TABLES}
    with tempfile.TemporaryDirectory() as tmp:
        toml_path, json_path = Path(tmp) / "onboard.toml", Path(tmp) / "endpoints.json"
        for i in range(budget):
            tally.inputs += 1
            if i % 2 == 0:
                toml_path.write_bytes(hostile_bytes(rng, toml_document(rng, tables)))
                for loader in (VehicleConfig.from_toml, DeviceConfig.from_toml):
                    result = _load(tally, toml_path, loader, (ConfigError,))
                    if isinstance(result, VehicleConfig) and (why := check_config(result)):
                        tally.violation(why)
            else:
                doc = {k: value(rng) for k in rng.sample(ENDPOINT_KEYS, rng.randint(0, 6))}
                for key in ("can", "imu", "rtk"):
                    if key in doc and rng.random() < 0.6:
                        doc[key] = {k: value(rng) for k in rng.sample(ENDPOINT_KEYS, 2)}
                text = json.dumps(doc)
                json_path.write_text(text[:-1] if rng.random() < 0.1 else text)
                _load(tally, json_path, DeviceConfig.from_sim_endpoints, (ConfigError,))


def _gains_tables(name: str) -> dict[str, tuple[str, ...]]:
    if name == "fai-hsmc":
        return {"gains": tuple(f.name for f in fields(faihsmc.FaiHsmcGains)),
                "variant": tuple(f.name for f in fields(faihsmc.FaiHsmcVariant)), "meta": KEYS}
    return {"gains": setting_names(name), "meta": KEYS}


def gains_document(rng: random.Random) -> str:
    name = rng.choice((*CONTROLLER_NAMES, "nope", ""))
    head = f"controller = {json.dumps(name)}\n" if rng.random() < 0.9 else ""
    if name in CONTROLLER_NAMES and rng.random() < 0.7:
        head += f"preset = {json.dumps(rng.choice((*preset_names(name), 'nope')))}\n"
    tables = _gains_tables(name) if name in CONTROLLER_NAMES else {"gains": KEYS}
    numbers = [f"{key} = {toml_value(_gain(rng))}" for key in
               rng.sample(tables["gains"], rng.randint(0, min(6, len(tables["gains"]))))]
    body = "[gains]\n" + "\n".join(numbers) + "\n" if rng.random() < 0.6 else ""
    return head + (body or toml_document(rng, tables))


def _gain(rng: random.Random) -> float | int:
    """A plausible gain, zero, negative, huge or absurd (the loaders must refuse or bound)."""
    kind = rng.randrange(4)
    if kind == 0:
        return absurd_float(rng)
    if kind == 1:
        return rng.choice((0, 0.0, -1.0, 1e-12, 1e12, 2**63 - 1))
    return rng.uniform(-5.0, 100.0) if kind == 2 else rng.uniform(0.0, 10.0)


def run_gains(tally: Tally, budget: int, rng: random.Random) -> None:
    """A gains file: loaded, the controller built from it and stepped a few periods."""
    refusals = (ControllerConfigError, ValueError)
    state, reference = PlanarState(0.0, 0.0, 0.0, 0.0), Reference(0.5, 1.0, 0.0)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "gains.toml"
        for _ in range(budget):
            tally.inputs += 1
            path.write_bytes(hostile_bytes(rng, gains_document(rng)))
            loaded = _load(tally, path, load_gains_file, (ControllerConfigError,))
            if loaded is None:
                continue
            try:
                controller = make_controller(loaded.controller, preset=loaded.preset,
                                             settings=loaded.settings)
            except refusals as exc:
                tally.refusals += 1
                if not one_line(exc):
                    tally.violation(f"refusal not one line: {exc!r}")
                continue
            except Exception as exc:  # noqa: BLE001
                tally.crash(exc)
                continue
            try:
                torques = [controller.step(state, reference, 0.002)[0] for _ in range(STEPS)]
            except Exception as exc:  # noqa: BLE001
                tally.crash(exc)
                continue
            tally.torques(torques)
