"""Foreign accelerometer exports (phone apps, data loggers) read into a FlightLog.

Formats seen in the wild: phyphox "Acceleration with g" exports (quoted header, comma, decimal
point; or semicolon/tab with a decimal comma), and header-less whitespace-separated text. The
delimiter is sniffed from the first lines; columns are chosen by name or by number counted
from 1 (``zgtool.io.table``, the reader every command uses).
Accelerations are converted to m/s^2 and stored under the SPEC section 4.1 names
(``acc_x_mps2`` ...). Only the magnitude and per-axis magnitudes are scored, so the app's axis
convention (phones: z out of the screen, +g at rest face up) does not need converting to FRD.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from zgtool.constants import G0
from zgtool.errors import ZgtoolError, input_error
from zgtool.io.flightlog import ACC, FlightLog
from zgtool.io.table import open_table
from zgtool.io.table import sniff_format as table_format

#: Factors from the unit named by ``--acc-unit`` to m/s^2.
UNIT_TO_MPS2 = {"mps2": 1.0, "g": G0, "mg": G0 / 1000.0}


def sniff_format(path: Path, text_head: str) -> tuple[str, str, bool]:
    """``(separator, decimal, has_header)`` of a table's first lines (``zgtool.io.table``)."""
    fmt = table_format(path, text_head)
    return fmt.separator, fmt.decimal, fmt.has_header


def read_foreign_accel(path: str | Path, time_col: str | None = None,
                       acc_cols: Sequence[str] | str | None = None, acc_unit: str = "mps2",
                       time_unit_s: float = 1.0) -> FlightLog:
    """Read a foreign accelerometer table into a FlightLog with ``acc_*_mps2`` channels.

    ``time_col`` and ``acc_cols`` name columns (case-insensitive) or give 1-based numbers; when
    absent, column 1 is time and columns 2-4 are x, y, z. Rows are refused with the file's line
    number when a value is not a number, missing, or time does not increase.
    """
    path = Path(path)
    if acc_unit not in UNIT_TO_MPS2:
        raise ZgtoolError(f"{path}: field 'acc_unit': unknown unit '{acc_unit}' (use mps2, g or mg)")
    table = open_table(path)
    if isinstance(acc_cols, str):
        acc_cols = [c for c in acc_cols.split(",")]
    t_index = table.column(time_col or "1", "time")
    a_index = [table.column(c, "acceleration") for c in (acc_cols or ("2", "3", "4"))]
    if len(a_index) != 3:
        raise ZgtoolError(f"{path}: field 'acc_cols': need three columns X,Y,Z, got {len(a_index)}")
    # Rows are counted as the file's lines (the header is line 1), as this reader always did.
    first_line = 1 if table.format.has_header else 0
    data = table.read([t_index, *a_index], row_offset=first_line)
    t = data[t_index] * time_unit_s
    bad = np.flatnonzero(~(np.diff(t) > 0))
    if bad.size:
        raise input_error(path, "time is not strictly increasing", field=table.label(t_index),
                          row=int(bad[0]) + 2 + first_line)
    scale = UNIT_TO_MPS2[acc_unit]
    channels = {name: data[i] * scale for name, i in zip(ACC, a_index)}
    fmt = table.format
    meta = {"format": "foreign-accel", "separator": fmt.separator, "decimal": fmt.decimal,
            "header": fmt.has_header, "time_col": table.names[t_index],
            "acc_cols": [table.names[i] for i in a_index], "acc_unit": acc_unit}
    return FlightLog(t, channels, None, source=str(path), meta=meta, copy=False)
