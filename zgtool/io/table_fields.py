"""Field counts per line for ``zgtool.io.table``: finds a row with more fields than the header
without parsing the file again (the parser, reading only some columns, does not see them).

Rows are the ``csv`` module's: small files (and whitespace-separated ones) are read line by line
with it; files of ``COMPILED_MIN_BYTES`` or more go through the compiled scanners of
``zgtool.io.fieldscan`` (the same rules on the raw bytes, 16 MiB at a time: a quick pass that
clears a plain file, the exact one when it finds a quote or a wide line), which are not worth
loading numba for a small file.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

WHITESPACE = r"\s+"
_COUNT_BYTES = 1 << 24
#: From this size on the compiled scanner pays for loading numba (about 0.4 s, against about
#: 0.1 s per MB for the csv module).
COMPILED_MIN_BYTES = 1 << 22


@dataclass(frozen=True)
class RowScan:
    """``wide``: 0-based data row of the first line with too many fields, or None; ``quoted``:
    the file may hold a quote character, so a quoted field may span lines (the compiled scan
    knows; the line-by-line count does not look and says True)."""

    wide: int | None
    quoted: bool


def scan_rows(path: Path, fmt, n_fields: int) -> RowScan:
    """Count every line's fields against ``n_fields`` (the rules of the module docstring)."""
    if fmt.separator == WHITESPACE or Path(path).stat().st_size < COMPILED_MIN_BYTES:
        return RowScan(_wide_row_by_lines(path, fmt, n_fields), True)
    return _scan_compiled(path, ord(fmt.separator), n_fields, fmt.has_header)


def wide_row(path: Path, fmt, n_fields: int) -> int | None:
    """0-based data row of the first line with more than ``n_fields`` fields, else None."""
    return scan_rows(path, fmt, n_fields).wide


def _scan_compiled(path: Path, sep: int, n_fields: int, has_header: bool) -> RowScan:
    """A quick pass that clears a plain file (no quote, no line too wide), else the exact one."""
    from zgtool.io.fieldscan import widest_line

    state = np.zeros(3, dtype=np.int64)
    for block in _blocks(path):
        widest_line(block, sep, state)
    if state[1] <= n_fields - 1 and not state[2]:
        return RowScan(None, False)
    return _scan_exact(path, sep, n_fields, has_header)


def _scan_exact(path: Path, sep: int, n_fields: int, has_header: bool) -> RowScan:
    from zgtool.io.fieldscan import first_wide_row, new_state

    state = new_state(has_header)
    for block in _blocks(path):
        row = first_wide_row(block, sep, n_fields - 1, state)
        if row >= 0:
            return RowScan(int(row), bool(state[5]))
    _, seps, nonblank, header, row, quoted = state      # the last line, unended (even inside a quote)
    return RowScan(int(row) if nonblank and not header and seps > n_fields - 1 else None, bool(quoted))


def _blocks(path: Path):
    """The file's bytes, ``_COUNT_BYTES`` at a time, in one reused buffer."""
    buf = np.empty(_COUNT_BYTES, dtype=np.uint8)
    with open(path, "rb", buffering=0) as fh:
        while got := fh.readinto(buf):
            yield buf[:got]


def _wide_row_by_lines(path: Path, fmt, n_fields: int) -> int | None:
    with open(path, encoding="utf-8-sig", newline="") as fh:
        lines = (ln for ln in fh if ln.strip())
        if fmt.separator == WHITESPACE:
            counts = (len(ln.split()) for ln in lines)
        else:
            counts = (len(fields) for fields in csv.reader(lines, delimiter=fmt.separator))
        if fmt.has_header:
            next(counts, None)
        for row, count in enumerate(counts):
            if count > n_fields:
                return row
    return None
