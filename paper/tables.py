"""The paper's published results (Tables 2-4), shipped as ``data/paper-tables.csv``.

The CSV has one value per row (``experiment,speed_mps,stage,indicator,disturbance,controller,
value``); lines starting with ``#`` are comments and an empty value means "did not converge".
``paper_results()`` reshapes it like the indicator JSON so reports and paper line up.
"""

from __future__ import annotations

import copy
import csv
import io
from functools import lru_cache
from importlib import resources
from typing import Any

CONTROLLER_KEYS: dict[str, str] = {"F-AIHSMC": "fai-hsmc", "AHSMC": "ahsmc", "HSMC": "hsmc"}
STAT_KEYS: tuple[str, ...] = ("ex_max_m", "ex_rmse_m", "ephi_max_rad", "ephi_rmse_rad")
_DATA = "data/paper-tables.csv"

PaperResults = dict[tuple[int, str], dict[str, Any]]


def _empty() -> dict[str, Any]:
    return {"stage1": {"t_r_s": None, **dict.fromkeys(STAT_KEYS)},
            "stage2": {"t_r_s": {}, **dict.fromkeys(STAT_KEYS)}}


def parse_paper_tables(text: str) -> PaperResults:
    """Results keyed ``(experiment, controller_key)`` from the CSV ``text``.

    Raises ``ValueError`` for an unknown controller, stage or indicator.
    """
    lines = [line for line in text.splitlines() if line.strip() and not line.startswith("#")]
    out: PaperResults = {}
    for row in csv.DictReader(io.StringIO("\n".join(lines))):
        controller = CONTROLLER_KEYS.get(row["controller"].strip())
        stage, indicator = f"stage{row['stage'].strip()}", row["indicator"].strip()
        if controller is None or stage not in ("stage1", "stage2") or (
            indicator != "t_r_s" and indicator not in STAT_KEYS
        ):
            raise ValueError(f"paper-tables.csv: unexpected row {row}")
        raw = row["value"].strip()
        value = float(raw) if raw else None
        entry = out.setdefault((int(row["experiment"]), controller), _empty())
        if stage == "stage2" and indicator == "t_r_s":
            entry["stage2"]["t_r_s"][row["disturbance"].strip()] = value
        else:
            entry[stage][indicator] = value
    return out


@lru_cache(maxsize=1)
def _cached() -> PaperResults:
    text = resources.files("paper").joinpath(_DATA).read_text(encoding="utf-8")
    return parse_paper_tables(text)


def paper_results() -> PaperResults:
    """The published results, e.g. ``paper_results()[(1, "fai-hsmc")]["stage1"]["t_r_s"]``
    (7.21). A fresh copy every call, so a caller may modify it."""
    return copy.deepcopy(_cached())
