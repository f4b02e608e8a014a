"""Field counts per line for ``zgtool.io.table``: finds a row with more fields than the header
without parsing the file again (separators counted on the raw bytes, 16 MiB at a time)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

WHITESPACE = r"\s+"
_COUNT_BYTES = 1 << 24


def wide_row(path: Path, fmt, n_fields: int) -> int | None:
    """0-based data row of the first line with more fields than ``n_fields``, else None.

    Separators are counted on the raw bytes, 16 MiB at a time, for a single-character separator
    and no quotes; line by line (``csv`` module, or whitespace splitting) otherwise.
    """
    if fmt.separator == WHITESPACE:
        return _wide_row_by_lines(path, fmt, n_fields)
    carry, header_done = b"", not fmt.has_header
    with open(path, "rb") as fh:
        while True:
            block = fh.read(_COUNT_BYTES)
            data = carry + block
            cut = data.rfind(b"\n") + 1 if block else len(data)
            body, carry = data[:cut], data[cut:]
            start = 0
            if not header_done:
                start = _header_end(body, final=not block)
                if start is None:
                    carry, body, start = body + carry, b"", 0
                else:
                    header_done = True
            if b'"' in body:
                return _wide_row_by_lines(path, fmt, n_fields)
            wide = _first_wide_line(np.frombuffer(body, dtype=np.uint8)[start:], ord(fmt.separator), n_fields)
            if wide is not None:
                return _wide_row_by_lines(path, fmt, n_fields)   # rare: count the rows exactly
            if not block:
                return None


def separators_match(path: Path, fmt, n_fields: int) -> bool:
    """True when the data lines (no blank ones, no quotes) hold exactly n_fields - 1 separators
    each on average; False when the per-line check must decide."""
    if fmt.separator == WHITESPACE:
        return False
    seps = lines = 0
    header_done, carry, last = not fmt.has_header, b"", b"\n"
    with open(path, "rb") as fh:
        while block := fh.read(_COUNT_BYTES):
            if not header_done:
                carry += block
                end = _header_end(carry, final=False)
                if end is None:
                    continue
                block, header_done = carry[end:], True
            if b'"' in block:
                return False
            buf = np.frombuffer(block, dtype=np.uint8)
            seps += int(np.count_nonzero(buf == ord(fmt.separator)))
            lines += int(np.count_nonzero(buf == ord("\n")))
            last = block[-1:] or last
    lines += last != b"\n"
    return header_done and seps == (n_fields - 1) * lines


def _header_end(body: bytes, final: bool) -> int | None:
    """Byte offset just after the first non-blank line, or None if it is not complete yet."""
    pos = 0
    while True:
        nl = body.find(b"\n", pos)
        if nl < 0:
            return len(body) if final else None
        if body[pos:nl].strip():
            return nl + 1
        pos = nl + 1


def _first_wide_line(buf: np.ndarray, sep: int, n_fields: int) -> int | None:
    """Index (in ``buf``) of the first line holding more than ``n_fields - 1`` separators."""
    if buf.size == 0:
        return None
    ends = np.flatnonzero(buf == ord("\n"))
    if ends.size == 0 or ends[-1] != buf.size - 1:
        ends = np.r_[ends, buf.size]
    at = np.flatnonzero(buf == sep)
    per_line = np.diff(np.r_[0, np.searchsorted(at, ends)])
    wide = np.flatnonzero(per_line > n_fields - 1)
    return int(wide[0]) if wide.size else None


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
