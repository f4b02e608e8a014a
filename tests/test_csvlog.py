"""SPEC 4.1 CSV flight logs: round trip, and refusal naming file, column and row."""

from __future__ import annotations

import numpy as np
import pytest

from zgtool.errors import ZgtoolError
from zgtool.io import FlightLog, read_log, write_log
from zgtool.io.csvlog import read_csv_log


def _log(n=50):
    t = np.arange(n) * 0.004
    ch = {"acc_x_mps2": np.sin(t), "acc_y_mps2": np.cos(t), "acc_z_mps2": -9.80665 + 0 * t,
          "servo_cmd_us_1": 1500.0 + np.round(10 * np.sin(3 * t))}
    return FlightLog(t, ch, np.array(["manual"] * 25 + ["ascent"] * (n - 25), dtype=object))


def test_round_trip(tmp_path):
    log = _log()
    write_log(log, tmp_path / "f.csv")
    back = read_log(tmp_path / "f.csv")
    np.testing.assert_allclose(back.t_s, log.t_s, rtol=1e-9)   # %.9g keeps 9 significant digits
    for name in log.names:
        np.testing.assert_allclose(back[name], log[name], rtol=1e-8, atol=1e-9)
    assert list(back.mode) == list(log.mode)
    df = back.to_pandas()
    assert list(df.columns[:2]) == ["t_s", "acc_x_mps2"] and df.columns[-1] == "mode"


@pytest.mark.parametrize("lines, field, row", [
    (["t_s,acc_x_mps2", "0,1", "0.1,x", "0.2,3"], "acc_x_mps2", 2),
    (["t_s,acc_x_mps2", "0,1", "0.1,2", "0.1,3"], "t_s", 3),
    (["t_s,acc_x_mps2", "0,1", "0.2,2", "0.1,3"], "t_s", 3),
    (["t_s,acc_x_mps2,acc_y_mps2,acc_z_mps2", "0,1,1,1", "0.1,,1,1"], "acc_x_mps2", 2),
    (["t_s,acc_x_mps2,acc_y_mps2,acc_z_mps2", "0,1,1,1", "0.1,nan,1,1"], "acc_x_mps2", 2),
    (["t_s,acc_x_mps2,mode", "0,1,manual", "0.1,1,flying"], "mode", 2),
])
def test_bad_rows_are_named(tmp_path, lines, field, row):
    p = tmp_path / "bad.csv"
    p.write_text("\n".join(lines) + "\n")
    required = ("acc_x_mps2", "acc_y_mps2", "acc_z_mps2") if "acc_y_mps2" in lines[0] else ()
    with pytest.raises(ZgtoolError) as exc:
        read_csv_log(p, required)
    msg = str(exc.value)
    assert str(p) in msg and f"'{field}'" in msg and f"row {row}" in msg


def test_missing_required_column(tmp_path):
    p = tmp_path / "f.csv"
    p.write_text("t_s,acc_x_mps2\n0,1\n0.1,2\n")
    with pytest.raises(ZgtoolError, match="field 'acc_y_mps2'.*acc_z_mps2"):
        read_csv_log(p, ("acc_x_mps2", "acc_y_mps2", "acc_z_mps2"))


def test_nan_allowed_in_optional_column(tmp_path):
    p = tmp_path / "f.csv"
    p.write_text("t_s,battery_v\n0,12.1\n0.1,\n0.2,12.0\n")
    log = read_csv_log(p)
    assert np.isnan(log["battery_v"][1]) and log["battery_v"][2] == 12.0


def test_input_is_not_modified(tmp_path):
    p = tmp_path / "f.csv"
    write_log(_log(), p)
    before = p.read_bytes()
    read_log(p)
    assert p.read_bytes() == before


def test_unknown_extension(tmp_path):
    with pytest.raises(ZgtoolError, match="unknown log format"):
        read_log(tmp_path / "f.txt")


@pytest.mark.parametrize("with_mode", [True, False])
def test_writer_writes_the_bytes_pandas_writes(tmp_path, with_mode):
    # The writer formats rows itself (no pandas import); its text must be pandas' to_csv with
    # the same float format, byte for byte: missing values empty, -0, extreme exponents,
    # integers-as-floats, an extra channel after the standard ones, and modes that need quoting.
    from zgtool.io.csvlog import FLOAT_FORMAT

    rng = np.random.default_rng(4)
    n = 400
    t = np.cumsum(rng.uniform(1e-4, 1e-2, n))
    acc = rng.standard_normal(n) * 10.0 ** rng.integers(-300, 300, n)
    acc[::7] = np.nan
    acc[3], acc[5] = -0.0, 1e-320                  # a signed zero, a subnormal
    ch = {"extra_channel": rng.standard_normal(n), "acc_x_mps2": acc,
          "servo_cmd_us_1": np.round(1500 + 100 * rng.standard_normal(n))}
    mode = np.array(rng.choice(["manual", "a,b", 'say "hi"', "", "line\nbreak"], n), dtype=object)
    log = FlightLog(t, ch, mode if with_mode else None)
    write_log(log, tmp_path / "f.csv")
    expected = log.to_pandas().to_csv(index=False, float_format=FLOAT_FORMAT)
    assert (tmp_path / "f.csv").read_bytes() == expected.encode("utf-8")
    assert (tmp_path / "f.csv").read_text().splitlines()[0].startswith("t_s,acc_x_mps2,servo_cmd_us_1,extra_channel")
