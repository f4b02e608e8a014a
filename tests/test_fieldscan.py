"""The fast read of a flight log: the compiled wide-row scanner agrees with the csv module, a
command reads only its columns (CSV) or topics (ULog) with the same numbers as a full read, and
the reader hands its arrays to the FlightLog without copying them."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from zgtool.errors import ZgtoolError
from zgtool.io import FlightLog, read_log, write_log
from zgtool.io.flightlog import ACC, GYRO, PAYLOAD_ACC
from zgtool.io.table import TableFormat
from zgtool.io.table_fields import _scan_compiled, _scan_exact, _wide_row_by_lines

# Lines built from the characters that change a field count: separators, quotes (opening,
# doubled, stray), line ends of every kind, blanks and ordinary text.
_PIECES = st.sampled_from([",", ",", "a", "1.5", '"', '""', '"x,y"', " ", "\t", "\r\n", "\n", "\r", "\n\n"])


@settings(max_examples=300, deadline=None)
@given(text=st.lists(_PIECES, min_size=1, max_size=40).map("".join), n_fields=st.integers(1, 4),
       header=st.booleans())
def test_compiled_scanner_finds_the_row_the_csv_module_finds(text, n_fields, header):
    fmt = TableFormat(",", ".", header)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "t.csv"
        path.write_bytes(text.encode("utf-8"))
        expected = _wide_row_by_lines(path, fmt, n_fields)
        for scan in (_scan_compiled(path, ord(","), n_fields, header), _scan_exact(path, ord(","), n_fields, header)):
            assert scan.wide == expected
            if scan.wide is None:       # a scan that ran to the end saw every quote
                assert scan.quoted == ('"' in text)


@pytest.mark.parametrize("block", [7, 8, 16])
def test_compiled_scanner_carries_a_line_across_blocks(tmp_path, monkeypatch, block):
    # Small blocks cut every line, and the quoted field's separator, in two; 8 and 16 bytes take
    # the quick pass's word-at-a-time path, 7 its byte-at-a-time tail.
    import zgtool.io.table_fields as tf

    monkeypatch.setattr(tf, "_COUNT_BYTES", block)
    path = tmp_path / "t.csv"
    path.write_text('t,a\n1,"x,y"\n2,3\n\n3,4,5\n', encoding="utf-8")
    assert tf._scan_compiled(path, ord(","), 2, True) == tf.RowScan(2, True)   # third data row: blank line skipped
    path.write_text("t,a\n1,2\n22,3\n\n3,4\n", encoding="utf-8")     # plain: cleared by the quick pass
    assert tf._scan_compiled(path, ord(","), 2, True) == tf.RowScan(None, False)
    path.write_text("t,a\n1,2\n22,3\n\n3,4,5", encoding="utf-8")      # the wide line is the unended last one
    assert tf._scan_compiled(path, ord(","), 2, True) == tf.RowScan(2, False)


def _flight(n: int = 6000, fs_hz: float = 1000.0) -> FlightLog:
    rng = np.random.default_rng(3)
    t = np.arange(n) / fs_hz
    chans = {name: rng.normal(0.0, 0.05, n) for name in (*ACC, *GYRO, *PAYLOAD_ACC)}
    chans["acc_z_mps2"] = chans["acc_z_mps2"] - 9.80665
    chans["q_w"], chans["q_x"], chans["q_y"], chans["q_z"] = np.ones(n), np.zeros(n), np.zeros(n), np.zeros(n)
    mode = np.where(t < 2.0, "countdown", np.where(t < 4.0, "microgravity", "hold")).astype(object)
    return FlightLog(t, chans, mode, source="test")


@pytest.mark.parametrize("suffix", [".csv", ".ulg"])
def test_reading_some_columns_gives_the_full_reads_numbers(tmp_path, suffix):
    path = tmp_path / f"f{suffix}"
    write_log(_flight(), path)
    full, part = read_log(path), read_log(path, columns=ACC + PAYLOAD_ACC)
    assert set(part.names) == set(ACC + PAYLOAD_ACC)          # gyro and attitude not read
    assert set(full.names) > set(part.names)
    for name in part.names:
        np.testing.assert_array_equal(part[name], full[name])  # the same parse: bit for bit
    np.testing.assert_array_equal(part.t_s, full.t_s)
    assert list(part.mode) == list(full.mode)


def test_a_wide_row_is_refused_when_only_some_columns_are_read(tmp_path):
    # A file over the compiled scanner's threshold, with one row a field too wide far down.
    path = tmp_path / "f.csv"
    write_log(_flight(60000), path)
    lines = path.read_text(encoding="utf-8").splitlines()
    assert path.stat().st_size > (1 << 22)
    lines[50001] += ",7"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    with pytest.raises(ZgtoolError, match=r"row 50001: more fields than the header"):
        read_log(path, columns=ACC)


def test_mode_spellings_are_checked_once_with_the_row(tmp_path):
    path = tmp_path / "f.csv"
    write_log(_flight(), path)
    text = path.read_text(encoding="utf-8").splitlines()
    text[4000] = text[4000].rsplit(",", 1)[0] + ", hold "       # blanks around a known mode: read
    text[4500] = text[4500].rsplit(",", 1)[0] + ",hovering"     # an unknown one: refused at its row
    path.write_text("\n".join(text[:4200]) + "\n", encoding="utf-8")
    assert read_log(path).mode[3999] == "hold"
    path.write_text("\n".join(text) + "\n", encoding="utf-8")
    with pytest.raises(ZgtoolError, match=r"field 'mode', row 4500: unknown mode 'hovering'"):
        read_log(path)


def test_the_reader_hands_its_arrays_over_without_copying(tmp_path):
    path = tmp_path / "f.csv"
    write_log(_flight(), path)
    log = read_log(path, columns=ACC)
    # Each channel is a read-only view of the parsed block, not a copy of it.
    assert all(log[n].base is not None and not log[n].flags.writeable for n in ACC)
    # A FlightLog built from a caller's array copies it: the caller's stays writable and its own.
    mine = np.zeros(3)
    built = FlightLog(np.arange(3.0), {"acc_x_mps2": mine})
    mine[0] = 1.0
    assert built["acc_x_mps2"][0] == 0.0 and mine.flags.writeable
