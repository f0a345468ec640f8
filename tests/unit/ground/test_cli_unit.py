"""``spherepilot-gcs`` in-process: exit codes, one JSON document, one-line errors."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from ground.cli import main

Factory = Callable[..., Any]


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def master(vehicle: Any) -> list[str]:
    return ["--master", f"udpin:127.0.0.1:{vehicle.gcs[1]}", "--timeout", "2"]


@pytest.mark.parametrize("argv", [
    ["mode", "FLY"], ["speed", "abc"], ["speed", "-1"], ["params", "set", "FAI_K1", "x"],
    ["params", "get", "NAME_LONGER_THAN_16"], ["--sysid", "300", "status"],
    ["--timeout", "-1", "status"], ["status", "--watch", "--json"], ["frobnicate"],
])
def test_given_bad_usage_then_exit_2_with_one_line(capsys: pytest.CaptureFixture[str],
                                                   argv: list[str]) -> None:
    code, out, err = run(capsys, "--master", "udpin:127.0.0.1:9", *argv)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1, err


def test_given_a_missing_file_or_key_then_exit_2(capsys: pytest.CaptureFixture[str],
                                                 tmp_path: Path) -> None:
    code, _out, err = run(capsys, "params", "load", str(tmp_path / "none.parm"))
    assert code == 2 and "not found" in err
    code, _out, err = run(capsys, "--signing-key", str(tmp_path / "none.key"), "status")
    assert code == 2 and "signing key" in err


def test_given_a_fake_vehicle_then_status_json_is_one_document(
    capsys: pytest.CaptureFixture[str], fake_vehicle: Factory,
) -> None:
    vehicle = fake_vehicle().start()
    code, out, err = run(capsys, *master(vehicle), "status", "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["vehicle"]["sysid"] == 1 and doc["mode"] == "HOLD" and doc["armed"] is False
    assert doc["position"] is None and doc["sensors"] is None  # the fake streams none


def test_given_a_refused_arm_then_exit_1_and_one_line(capsys: pytest.CaptureFixture[str],
                                                      fake_vehicle: Factory) -> None:
    vehicle = fake_vehicle()
    vehicle.arm_refusal = "PreArm: estimator not ready"
    vehicle.start()
    code, out, err = run(capsys, *master(vehicle), "arm")
    assert (code, out) == (1, "")
    assert err == "spherepilot-gcs: arm refused: PreArm: estimator not ready\n"


def test_given_params_then_list_get_set_print_json(capsys: pytest.CaptureFixture[str],
                                                   fake_vehicle: Factory) -> None:
    vehicle = fake_vehicle().start()
    code, out, _err = run(capsys, *master(vehicle), "params", "list", "--pattern", "fai_*",
                          "--json")
    assert code == 0
    assert json.loads(out) == {"total": 5, "count": 2,
                               "params": {"FAI_K1": 0.697, "FAI_K2": 2.187}}
    code, out, _err = run(capsys, *master(vehicle), "params", "list", "FAI_*", "--json")
    assert code == 0 and json.loads(out)["count"] == 2  # positional, as MAVProxy's param show
    code, _out, err = run(capsys, *master(vehicle), "params", "list", "FAI_*", "--pattern", "X*")
    assert code == 2 and "give one" in err
    code, out, _err = run(capsys, *master(vehicle), "--json", "params", "set", "fai_k1", "0.8")
    assert code == 0
    assert json.loads(out) == {"name": "FAI_K1", "value": 0.8, "type": "REAL32", "index": 1,
                               "count": 5, "previous": 0.697, "changed": True}
    code, out, err = run(capsys, *master(vehicle), "params", "set", "FAI_K1", "-5")
    assert code == 1 and out == "" and "outside [0, 10]" in err


def test_given_a_file_then_save_diff_load_round_trip(capsys: pytest.CaptureFixture[str],
                                                     fake_vehicle: Factory,
                                                     tmp_path: Path) -> None:
    vehicle = fake_vehicle().start()
    path = tmp_path / "v.parm"
    assert run(capsys, *master(vehicle), "params", "save", str(path))[0] == 0
    assert path.read_text().splitlines()[0] == "CTL_LONGNAME_16C 1.500000"
    path.write_text(path.read_text().replace("8.000000", "6.000000") + "NOPE 1\nFAI_K2 -3\n")
    code, out, _err = run(capsys, *master(vehicle), "params", "diff", str(path), "--json")
    diff = json.loads(out)
    assert code == 0 and diff["missing_on_vehicle"] == ["NOPE"]
    assert {d["name"] for d in diff["differ"]} == {"SPD_MAX", "FAI_K2"}
    code, out, err = run(capsys, *master(vehicle), "params", "load", str(path), "--json")
    report = json.loads(out)
    assert code == 1 and len(err.splitlines()) == 1
    assert [c["name"] for c in report["changed"]] == ["SPD_MAX"]
    assert [r["name"] for r in report["refused"]] == ["FAI_K2"] and report["unknown"] == ["NOPE"]
    assert vehicle.params["SPD_MAX"] == 6.0


@pytest.mark.parametrize("argv", [
    ["demo", "--gains", "/nonexistent/pid.toml"],
    ["fullstack-mc", "--seeds", "0"],
    ["fullstack-mc", "--jobs", "0"],
])
def test_given_bad_demo_input_then_exit_2_with_one_line(capsys: pytest.CaptureFixture[str],
                                                        argv: list[str]) -> None:
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1, err


def test_given_a_gains_file_for_another_controller_then_exit_2(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    parm = tmp_path / "pid.parm"
    parm.write_text("CTL_TYPE 3\nPID_KX 1.1\n")
    code, out, err = run(capsys, "demo", "--controller", "hsmc", "--gains", str(parm))
    assert code == 2 and out == "" and "is for pid, not hsmc" in err
