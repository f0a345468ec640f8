"""``spherepilot-gcs params {list,get,set,save,load,diff}`` handlers.

MAVLink carries no units and no ranges, so none are shown; a refused value prints the range
the vehicle states in its refusal text. Names are upper-cased, as MAVProxy does.
"""

from __future__ import annotations

import argparse
import fnmatch
import sys
from typing import Any

from ground.commands.common import PROG, emit, progress, vehicle_link
from ground.errors import EXIT_FAILED, GcsError, InputError
from ground.mavlink import paramfile
from ground.mavlink.params_client import ParamClient, ParamValue, check_name, same_value, shortest
from paper.text_table import table

EXIT_OK = 0


def name_arg(text: str) -> str:
    try:
        return check_name(text.upper())
    except InputError as exc:
        raise argparse.ArgumentTypeError(exc.message) from None


def value_arg(text: str) -> float:
    try:
        value = float(int(text, 16)) if text.lower().startswith(("0x", "-0x")) else float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if value != value or value in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"must be finite, not {text}")
    return value


def _fetch(args: argparse.Namespace, client: ParamClient) -> dict[str, ParamValue]:
    def report(done: int, total: int) -> None:
        if done == total or done % 50 == 0:
            progress(args, f"parameters {done}/{total}")

    return client.fetch_all(report)


def _show(value: float) -> str:
    """The shortest form of a REAL32 value (0.697, 8, 1e-07)."""
    text = repr(shortest(value))
    return text[:-2] if text.endswith(".0") else text


def list_params(args: argparse.Namespace) -> int:
    positional, option = args.pattern, getattr(args, "pattern_option", None)
    if positional and option and positional != option:
        raise InputError(f"two patterns ({positional!r}, --pattern {option!r}): give one")
    pattern = (positional or option or "*").upper()
    with vehicle_link(args) as link:
        values = _fetch(args, ParamClient(link))
    shown = {n: p for n, p in sorted(values.items()) if fnmatch.fnmatchcase(n, pattern)}
    doc = {"total": len(values), "count": len(shown),
           "params": {n: shortest(p.value) for n, p in shown.items()}}
    rows = [(n, _show(p.value), p.type_name) for n, p in shown.items()]
    human = table(("NAME", "VALUE", "TYPE"), rows) + f"\n{len(shown)} of {len(values)} parameters"
    emit(args, doc, human)
    return EXIT_OK


def _value_doc(p: ParamValue) -> dict[str, Any]:
    return {"name": p.name, "value": shortest(p.value), "type": p.type_name, "index": p.index,
            "count": p.count}


def get_param(args: argparse.Namespace) -> int:
    with vehicle_link(args) as link:
        p = ParamClient(link).lookup(args.name)
    emit(args, _value_doc(p), f"{p.name}  {_show(p.value)}")
    return EXIT_OK


def set_param(args: argparse.Namespace) -> int:
    with vehicle_link(args) as link:
        client = ParamClient(link)
        old = client.lookup(args.name)
        new = client.set(args.name, args.value, old.type)
    doc = {**_value_doc(new), "previous": shortest(old.value),
           "changed": not same_value(old.value, new.value)}
    emit(args, doc, f"{new.name}  {_show(old.value)} -> {_show(new.value)}")
    return EXIT_OK


def save_params(args: argparse.Namespace) -> int:
    with vehicle_link(args) as link:
        values = _fetch(args, ParamClient(link))
    paramfile.write_params(args.file, {n: p.value for n, p in values.items()})
    emit(args, {"path": args.file, "count": len(values)},
         f"saved {len(values)} parameters to {args.file}")
    return EXIT_OK


def load_params(args: argparse.Namespace) -> int:
    wanted = paramfile.read_params(args.file)  # bad file: exit 2 before connecting
    changed: list[dict[str, Any]] = []
    refused: list[dict[str, Any]] = []
    unknown: list[str] = []
    unchanged: list[str] = []
    with vehicle_link(args) as link:
        client = ParamClient(link)
        current = _fetch(args, client)
        for name, value in wanted.items():
            if name not in current:
                unknown.append(name)
            elif same_value(current[name].value, value):
                unchanged.append(name)
            else:
                try:
                    echo = client.set(name, value, current[name].type)
                except GcsError as exc:  # refused, or no echo: report it, go on
                    refused.append({"name": name, "value": value, "reason": exc.message})
                    continue
                changed.append({"name": name, "previous": shortest(current[name].value),
                                "value": shortest(echo.value)})
    doc = {"path": args.file, "changed": changed, "unchanged": unchanged, "refused": refused,
           "unknown": unknown}
    rows = [(c["name"], _show(c["value"]), f"changed from {_show(c['previous'])}")
            for c in changed]
    rows += [(r["name"], _show(r["value"]), f"REFUSED: {r['reason']}") for r in refused]
    rows += [(n, _show(wanted[n]), "UNKNOWN on this vehicle") for n in unknown]
    summary = (f"{args.file}: {len(changed)} changed, {len(unchanged)} unchanged, "
               f"{len(refused)} refused, {len(unknown)} unknown")
    emit(args, doc, (table(("NAME", "VALUE", "RESULT"), rows) + "\n" if rows else "") + summary)
    if refused or unknown:
        print(f"{PROG}: params load: {len(refused)} refused, {len(unknown)} unknown of "
              f"{len(wanted)} in {args.file}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def diff_params(args: argparse.Namespace) -> int:
    wanted = paramfile.read_params(args.file)
    with vehicle_link(args) as link:
        current = _fetch(args, ParamClient(link))
    result = paramfile.diff(wanted, {n: shortest(p.value) for n, p in current.items()})
    doc = {"path": args.file, **result.as_dict()}
    lines = []
    if result.differ:
        lines.append(table(("NAME", "FILE", "VEHICLE"),
                           [(n, _show(f), _show(v)) for n, f, v in result.differ]))
    if result.missing_on_vehicle:
        lines.append("not on the vehicle: " + " ".join(result.missing_on_vehicle))
    if result.not_in_file:
        lines.append("not in the file: " + " ".join(result.not_in_file))
    lines.append(f"{len(result.differ)} differ, {len(result.missing_on_vehicle)} not on the "
                 f"vehicle, {len(result.not_in_file)} not in the file")
    emit(args, doc, "\n".join(lines))
    return EXIT_OK
