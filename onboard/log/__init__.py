"""The onboard log: one float64 row per control tick in CRC-checked columnar blocks (``.splog``).

    with LogWriter("run.splog", [("t_s", "s"), ("x_m", "m"), ("tau_nm", "N.m")]) as log:
        log.append((t, x, tau))                       # every tick, ~1 us
    data = LogReader("run.splog").read()              # {"t_s": array, ...}
    python -m onboard.log run.splog --out run.csv     # CSV export

Byte layout in :mod:`onboard.log.format`.
"""

from onboard.log.convert import CsvReport, to_csv
from onboard.log.format import Column, LogFormatError
from onboard.log.reader import LogReader
from onboard.log.writer import LogWriter

__all__ = ["Column", "CsvReport", "LogFormatError", "LogReader", "LogWriter", "to_csv"]
