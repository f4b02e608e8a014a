"""The one table reader: separators, column numbering from 1, refusals naming file/field/row,
no file content in messages, and a fuzz over generated malformed tables."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from zgtool.errors import ZgtoolError
from zgtool.io.table import WHITESPACE, open_table, read_columns

VALUES = [[0.0, 1.5, -2.25e-3], [0.01, 2.5, 7.0], [0.02, -3.5, 1e5]]


def _write(tmp_path, text: str, name: str = "t.txt"):
    path = tmp_path / name
    path.write_bytes(text.encode("utf-8"))
    return path


def _render(rows, sep: str, decimal: str = ".") -> list[str]:
    out = []
    for row in rows:
        cells = [repr(v).replace(".", decimal) for v in row]
        out.append((" " * 3 if sep == WHITESPACE else sep).join(cells))
    return out


# ------------------------------------------------------------------------------- separators

@pytest.mark.parametrize("sep, decimal", [(",", "."), (";", "."), (";", ","), ("\t", "."), ("\t", ","),
                                          (WHITESPACE, ".")])
@pytest.mark.parametrize("header", [True, False])
def test_every_separator_reads_the_numbers_exactly(tmp_path, sep, decimal, header):
    head = ["t_s" + (" " * 3 if sep == WHITESPACE else sep) + ("a" if sep == WHITESPACE else "a x")
            + (" " * 3 if sep == WHITESPACE else sep) + "b"] if header else []
    path = _write(tmp_path, "\n".join(head + _render(VALUES, sep, decimal)) + "\n")
    table = open_table(path)
    assert (table.format.separator, table.format.decimal, table.format.has_header) == (sep, decimal, header)
    data = table.read(range(3))
    # repr() round-trips a float, so the parse must give back the very same doubles.
    for j in range(3):
        assert np.array_equal(data[j], [row[j] for row in VALUES])


def test_given_separator_overrides_the_guess(tmp_path):
    path = _write(tmp_path, "a;b\n1;2\n3;4\n")
    with pytest.raises(ZgtoolError):
        open_table(path, separator=",", header=True).column("b")  # one column named 'a;b'
    assert open_table(path, separator=";").column("b") == 1


def test_bom_and_blank_lines_are_not_rows(tmp_path):
    path = _write(tmp_path, "\ufeffa,b\n\n1,2\n\n3,x\n")
    with pytest.raises(ZgtoolError, match=r"field 'b', row 2: not a number"):
        read_columns(path, {"v": "b"})


# ------------------------------------------------------------------------- column numbering

def test_columns_by_name_and_by_number_from_1(tmp_path):
    path = _write(tmp_path, "\n".join(["Time (s),Acc X,acc y"] + _render(VALUES, ",")) + "\n")
    _, by_number = read_columns(path, {"t": "1", "x": 2, "y": "3"})
    _, by_name = read_columns(path, {"t": "Time (s)", "x": "acc x", "y": "acc y"})   # case folded
    for key, j in (("t", 0), ("x", 1), ("y", 2)):
        assert np.array_equal(by_number[key], [row[j] for row in VALUES])
        assert np.array_equal(by_name[key], by_number[key])


def test_number_zero_and_past_the_end_are_refused_saying_from_1(tmp_path):
    path = _write(tmp_path, "\n".join(["a,b,c"] + _render(VALUES, ",")) + "\n")
    for spec in ("0", "4"):
        with pytest.raises(ZgtoolError, match=rf"field '{spec}': no such column .*count from 1 \(1 to 3\)"):
            read_columns(path, {"v": spec})


def test_headerless_columns_are_named_by_their_numbers(tmp_path):
    path = _write(tmp_path, "\n".join(_render(VALUES, "\t")) + "\n")
    table = open_table(path)
    assert table.names == ("1", "2", "3") and table.column("3") == 2
    with pytest.raises(ZgtoolError, match="field 'b'.*1 to 3, no header row"):
        table.column("b")


def test_an_exact_name_wins_over_a_number(tmp_path):
    path = _write(tmp_path, "x,1,y\n5,6,7\n")
    assert open_table(path).column("1") == 1           # the column called "1", not the first


# ------------------------------------------------------------------------------- refusals

def test_duplicate_header_names_are_refused(tmp_path):
    path = _write(tmp_path, "t_s,acc_x_mps2,acc_x_mps2\n0,1,2\n")
    with pytest.raises(ZgtoolError, match=r"field 'acc_x_mps2': duplicate column name \(columns 2 and 3\)"):
        open_table(path)


@pytest.mark.parametrize("cell", ["inf", "-inf", "+Infinity", "1e999", "-1e400"])
def test_infinite_values_are_refused_everywhere_with_the_row(tmp_path, cell):
    path = _write(tmp_path, f"a,b\n1,2\n3,4\n5,{cell}\n")
    for allow in ((), ("v",)):
        with pytest.raises(ZgtoolError) as exc:
            read_columns(path, {"v": "b"}, allow_missing=allow)
        assert str(exc.value) == f"{path}: field 'b', row 3: infinite value"


@pytest.mark.parametrize("cell", ["", "nan", "NaN", "nAn", " "])
def test_missing_values_refused_where_required_allowed_elsewhere(tmp_path, cell):
    path = _write(tmp_path, f"a,b\n1,2\n3,{cell}\n5,6\n")
    with pytest.raises(ZgtoolError, match=r"field 'b', row 2: missing value"):
        read_columns(path, {"v": "b"})
    _, got = read_columns(path, {"v": "b"}, allow_missing=["v"])
    assert got["v"][0] == 2 and math.isnan(got["v"][1]) and got["v"][2] == 6


@pytest.mark.parametrize("columns", [{"v": "b"}, {"u": "a", "v": "b"}])
def test_a_row_with_more_fields_is_refused_whether_or_not_every_column_is_read(tmp_path, columns):
    # "1,5" written with a decimal comma into a comma table: silently shifting it is a wrong answer.
    path = _write(tmp_path, "a,b\n0,1.5\n\n1,1,5\n")
    with pytest.raises(ZgtoolError, match=r"row 2: more fields than the header \(2\)"):
        read_columns(path, columns)


def test_fast_and_slow_paths_read_the_same_values(tmp_path):
    rng = np.random.default_rng(7)
    x = rng.normal(size=(300, 2)) * 10.0 ** rng.integers(-8, 8, size=(300, 2))
    lines = ["a,b"] + [f"{float(u)!r},{float(v)!r}" for u, v in x]
    fast = _write(tmp_path, "\n".join(lines) + "\n", "fast.csv")
    lines[150] = lines[150].split(",")[0] + ",nAN"          # a spelling only the slow path reads
    slow = _write(tmp_path, "\n".join(lines) + "\n", "slow.csv")
    _, a = read_columns(fast, {"u": "a", "v": "b"})
    _, b = read_columns(slow, {"u": "a", "v": "b"}, allow_missing=["v"])
    assert np.array_equal(a["u"], x[:, 0]) and np.array_equal(b["u"], x[:, 0])
    assert np.isnan(b["v"][149]) and np.array_equal(np.delete(b["v"], 149), np.delete(x[:, 1], 149))


def test_no_data_rows_and_empty_files(tmp_path):
    with pytest.raises(ZgtoolError, match="no data rows"):
        read_columns(_write(tmp_path, "a,b\n", "h.csv"), {"v": "a"})
    with pytest.raises(ZgtoolError, match="empty file"):
        read_columns(_write(tmp_path, "\n\n", "e.csv"), {"v": "a"})


# ------------------------------------------------------------------------ nothing echoed

SECRET = "hunter2"


@pytest.mark.parametrize("text, spec", [
    (f"SHELL=/bin/bash\x00TOKEN={SECRET}\x00", "command_us"),                   # /proc/self/environ
    (f"machine a.org login bob password {SECRET}\nmachine b.org login al password x\n", "command_us"),
    (f"user,password\nbob,{SECRET}\nal,x\n", "command_us"),
    (f"user,password\nbob,{SECRET}\nal,x\n", "password"),                    # the user named it
    (f"t,TOKEN={SECRET}\n1,x\n", "2"),
    (f"t,b\n1,2\n2,TOKEN={SECRET}\n", "b"),
    (f"t,b\n1,2\n2,{SECRET * 4}\n", "b"),                                    # too long to quote
    (f"t,b,b\n{SECRET},1,2\n", "t"),
    (f"[default]\naws_secret_access_key = {SECRET}\n", "1"),
])
def test_refusals_never_print_file_content(tmp_path, text, spec):
    path = _write(tmp_path, text)
    with pytest.raises(ZgtoolError) as exc:
        read_columns(path, {"v": spec})
    msg = str(exc.value)
    assert SECRET not in msg and "TOKEN" not in msg and "\n" not in msg and msg.startswith(str(path))


def test_names_and_cells_of_a_numeric_table_are_quoted(tmp_path):
    path = _write(tmp_path, "Time (s),Thrust (gf)\n0,1\n1,oops\n")
    with pytest.raises(ZgtoolError, match=r"field 'Thrust \(gf\)', row 2: not a number: 'oops'"):
        read_columns(path, {"v": "2"})
    with pytest.raises(ZgtoolError, match=r"columns: 1:'Time \(s\)', 2:'Thrust \(gf\)'"):
        read_columns(path, {"v": "rpm"})


# ------------------------------------------------------------------------------------ fuzz

NUMBERS = {"0": 0.0, "1": 1.0, "-2.5": -2.5, "3e2": 300.0, "+.5": 0.5, "7.": 7.0, " 4 ": 4.0, "1e-300": 1e-300}
MISSING = ["", "nan", "NaN", "NAN", "nAn"]
INFINITE = ["inf", "-inf", "1e999", "Infinity"]
BAD = ["abc", "0x1f", "1.2.3", "SECRET=zz", "--1", "1e", "12abc"]
TOKENS = list(NUMBERS) + MISSING + INFINITE + BAD
NAMES = ["t", "a", "b", "SECRET=q"]


def _expected(header, rows, picks, allow):
    """What a correct reader returns for a quote-free table: values, or "refuse"."""
    named = [n for n in header if n]
    rows = [r for r in rows if "".join(r).strip()]            # blank lines are not rows
    if len(set(named)) != len(named) or not rows or any(len(r) > len(header) for r in rows):
        return "refuse"
    out = {}
    for key, j in picks.items():
        col = []
        for r in rows:
            token = r[j] if j < len(r) else ""                 # a short row: missing values
            if token in NUMBERS:
                col.append(NUMBERS[token])
            elif token.strip().lower() in ("", "nan") and key in allow:
                col.append(np.nan)
            else:
                return "refuse"            # missing where required, infinite, or not a number
        out[key] = np.array(col)
    return out


@st.composite
def tables(draw):
    sep = draw(st.sampled_from([",", ";", "\t"]))
    width = draw(st.integers(1, 4))
    header = [draw(st.sampled_from(NAMES)) for _ in range(width)]
    n_rows = draw(st.integers(0, 6))
    rows = [[draw(st.sampled_from(TOKENS)) for _ in range(draw(st.integers(max(1, width - 1), width + 1)))]
            for _ in range(n_rows)]
    picks = draw(st.dictionaries(st.sampled_from("uvw"), st.integers(0, width - 1), min_size=1, max_size=3))
    allow = draw(st.sets(st.sampled_from("uvw")))
    return sep, header, rows, picks, allow, draw(st.booleans())


@settings(max_examples=300, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(case=tables())
def test_fuzz_read_correctly_or_refused_naming_the_file(tmp_path, case):
    sep, header, rows, picks, allow, sniff = case
    path = tmp_path / "fuzz.csv"
    path.write_text("\n".join(sep.join(r) for r in [header, *rows]) + "\n")
    expect = _expected(header, rows, picks, allow)
    given_format = {} if sniff else {"separator": sep, "header": True}
    try:
        _, got = read_columns(path, {k: str(j + 1) for k, j in picks.items()}, allow_missing=allow,
                              **given_format)
    except ZgtoolError as exc:
        msg = str(exc)
        assert msg.startswith(f"{path}: ") and "\n" not in msg and "SECRET=" not in msg
        # a table the reference reads must be read, unless its ragged lines hide the separator
        assert expect == "refuse" or (sniff and "separator" in msg), (msg, rows)
        return
    assert expect != "refuse", (rows, got)
    for key in picks:
        assert np.array_equal(got[key], expect[key], equal_nan=True), (key, rows)


# ----------------------------------------------------- every reader on mutated files (fuzz)

SEEDS = {
    "flight.csv": "t_s,acc_x_mps2,acc_y_mps2,acc_z_mps2,mode\n" + "".join(
        f"{0.004 * i:.3f},0.1,-0.2,-9.8,hold\n" for i in range(8)),
    "stand.csv": "command_us,thrust_n,torque_nm\n" + "".join(
        f"{1100 + 100 * i},{2.0 * i - 1.0:.2f},{0.01 * i:.3f}\n" for i in range(9)),
    "accel.txt": "".join(f"{0.01 * i:.2f}\t0.0\t0.1\t9.8\n" for i in range(8)),
    "sweep.csv": "t_s,command_us,position_us\n" + "".join(
        f"{0.005 * i:.3f},{1500 + (i % 7)},{1500 + (i % 5)}\n" for i in range(60)),
}
MUTATIONS = ["\x00", "\ufeff", '"', ",", ";", "\t", " ", "\n", "\n\n", "nan", "inf", "-1e999", "x",
             "SECRET=1", "1,5", "é", "\r\n", "e", "."]


def _read_any(name, path):
    from zgtool.io.csvlog import read_csv_log
    from zgtool.io.foreign_accel import read_foreign_accel
    from zgtool.sysid.servo import load_servo_data
    from zgtool.sysid.stand_io import read_stand

    if name == "flight.csv":
        return read_csv_log(path, ("acc_x_mps2", "acc_y_mps2", "acc_z_mps2"))
    if name == "stand.csv":
        return read_stand(path)
    if name == "accel.txt":
        return read_foreign_accel(path)
    return load_servo_data(path, time_col="1", command_col="command_us", position_col="3")


@settings(max_examples=200, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(name=st.sampled_from(sorted(SEEDS)), edits=st.lists(
    st.tuples(st.floats(0, 1), st.sampled_from(MUTATIONS), st.integers(0, 3)), min_size=1, max_size=4))
def test_fuzz_every_reader_reads_or_refuses_in_one_line(tmp_path, name, edits):
    text = SEEDS[name]
    for where, insert, cut in edits:
        at = int(where * len(text))
        text = text[:at] + insert + text[at + cut:]
    path = tmp_path / name
    path.write_bytes(text.encode("utf-8"))
    before = path.read_bytes()
    try:
        _read_any(name, path)
    except ZgtoolError as exc:
        msg = str(exc)
        assert msg.startswith(f"{path}") and "\n" not in msg and "SECRET=" not in msg, msg
    assert path.read_bytes() == before                   # inputs are never modified
