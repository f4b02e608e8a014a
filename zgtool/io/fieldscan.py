"""Compiled field counters for ``zgtool.io.table_fields``, over the raw bytes of a delimited file.

``widest_line``: the most separators on one line and whether any quote occurs, eight bytes at a
time (about 0.35 s per GB): enough to clear a plain file. ``first_wide_row``: the exact rules,
byte by byte (about 2 s per GB), for a file the first finds a quote or a wide line in.

Rows are the ``csv`` module's (default dialect, which ``table_fields`` uses for small files): a
quote opens a quoted field only as a field's first character; inside one, separators and line
ends are text and a doubled quote is a quote; ``\\r``, ``\\n`` and ``\\r\\n`` end a line; a line of
blanks only is not a row. Imported only for large files (numba loads in about 0.4 s); compiled
once and cached on disk (``cache=True``); ``nogil`` so it runs beside the CSV parser's thread.
"""

from __future__ import annotations

import numpy as np
from numba import njit, uint64

_START, _FIELD, _QUOTED, _QUOTE_IN_QUOTED = 0, 1, 2, 3
_QUOTE = ord('"')


@njit(nogil=True, inline="always")
def _zero_bytes(m):  # pragma: no cover - compiled
    """The high bit of each byte of ``m`` that is zero, and no other bit (the exact form of the
    test of Mycroft 1987, in Warren, "Hacker's Delight", 2nd ed., sec. 6-1)."""
    low7 = uint64(0x7F7F7F7F7F7F7F7F)
    return ~(((m & low7) + low7) | m | low7)


@njit(nogil=True, inline="always")
def _count(marks):  # pragma: no cover - compiled
    """How many bytes of ``marks`` have their high bit set (a sum of the bytes by multiplication)."""
    return ((marks >> uint64(7)) * uint64(0x0101010101010101)) >> uint64(56)


@njit(cache=True, nogil=True)
def widest_line(buf, sep, st):  # pragma: no cover - compiled (tested against the csv module)
    """Most separators on one line of ``buf`` (lines end at line feeds), carried from block to
    block in ``st`` = [separators on the unended line, most so far, a quote was seen]."""
    ones = uint64(0x0101010101010101)
    sep_w, lf_w, quote_w = ones * uint64(sep), ones * uint64(10), ones * uint64(_QUOTE)
    seps, worst, quotes = uint64(st[0]), uint64(st[1]), uint64(st[2])
    n8 = buf.size // 8 * 8
    for w in buf[:n8].view(np.uint64):
        quotes |= _zero_bytes(w ^ quote_w)
        at_sep = _zero_bytes(w ^ sep_w)
        lf = _zero_bytes(w ^ lf_w)
        while lf:                       # each line feed in the word: close its line
            below = (lf & (~lf + uint64(1))) - uint64(1)
            seps += _count(at_sep & below)
            worst = max(worst, seps)
            seps = uint64(0)
            at_sep &= ~below
            lf &= lf - uint64(1)
        seps += _count(at_sep)
    for c in buf[n8:]:                  # the last block's tail, byte by byte
        quotes |= uint64(c == _QUOTE)
        if c == 10:
            worst = max(worst, seps)
            seps = uint64(0)
        elif c == sep:
            seps += uint64(1)
    st[0], st[1], st[2] = seps, max(worst, seps), quotes != 0


def new_state(has_header: bool) -> np.ndarray:
    """Scanner state carried from block to block: [field state, separators on this line, line
    holds a non-blank byte, header still to skip, data rows seen, a quote was seen]."""
    return np.array([_START, 0, 0, int(has_header), 0, 0], dtype=np.int64)


@njit(cache=True, nogil=True)
def first_wide_row(buf, sep, max_seps, st):  # pragma: no cover - compiled (tested against the csv module)
    """0-based data row of the first line in ``buf`` with more than ``max_seps`` separators, or
    -1; ``st`` (``new_state``) is updated so the next block continues where this one ended."""
    state, seps, nonblank, header, row, quoted = st[0], st[1], st[2], st[3], st[4], st[5]
    for i in range(buf.size):
        c = buf[i]
        if c == _QUOTE:
            quoted = 1
        if state == _QUOTED:
            if c == _QUOTE:
                state = _QUOTE_IN_QUOTED
            continue
        if c == 10 or c == 13:
            if nonblank:
                if header:
                    header = 0
                elif seps > max_seps:
                    st[5] = quoted
                    return row
                else:
                    row += 1
            state, seps, nonblank = _START, 0, 0
            continue
        if c != 32 and c != 9 and c != 11 and c != 12:
            nonblank = 1
        if c == sep:
            seps += 1
            state = _START
        elif state == _START or state == _QUOTE_IN_QUOTED:
            state = _QUOTED if c == _QUOTE else _FIELD
    st[0], st[1], st[2], st[3], st[4], st[5] = state, seps, nonblank, header, row, quoted
    return -1
