"""Unit sanity and sensor checks before scoring (issue 12): a wrong unit is refused in one line
that names the unit the data look like (or warned where the data cannot tell); a dead, stuck or
clipped accelerometer is NOT VERIFIABLE, never PASS; a flight sitting at 1 g FAILS."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import stats
from typer.testing import CliRunner

from zgtool.cli.main import app
from zgtool.constants import G0
from zgtool.io import FlightLog, write_log
from zgtool.io.flightlog import ACC
from zgtool.report.assess import assess_log
from zgtool.report.verdict import noise_allowance_g, requirement_verdict

runner = CliRunner()
FS_HZ = 200.0


def _run(*args):
    return runner.invoke(app, [str(a) for a in args])


def _one_line_error(r, *expect: str):
    assert r.exit_code == 1, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and all(e in lines[0] for e in expect) and "Traceback" not in r.output, r.stderr


def _drop_g(rng, rest_s: float = 3.0) -> tuple[np.ndarray, np.ndarray]:
    """A phone-like drop in g: at rest (1 g on z), a 0.6-s free fall, at rest again."""
    t = np.arange(0, 2 * rest_s + 0.6, 1 / FS_HZ)
    acc = 0.002 * rng.standard_normal((t.size, 3))
    acc[:, 2] += np.where((t >= rest_s) & (t < rest_s + 0.6), 0.0, 1.0)
    return t, acc


def _table(path, t, acc, header: str | None = None) -> None:
    rows = "\n".join(",".join(f"{v:.6g}" for v in row) for row in np.column_stack([t, acc]))
    path.write_text((header + "\n" if header else "") + rows + "\n")


# --------------------------------------------------------------------------- acceleration units

def test_mps2_read_as_g_is_refused_naming_mps2(tmp_path, rng):
    t, acc = _drop_g(rng)
    p = tmp_path / "drop.txt"
    _table(p, t, acc * G0)                               # m/s^2, header-less
    _one_line_error(_run("report", p, "--acc-unit", "g"), "9.8", "look like m/s^2", "--acc-unit mps2")
    _one_line_error(_run("report", p, "--acc-unit", "mg"), "look like m/s^2")
    assert _run("report", p, "--acc-unit", "mps2", "--lowpass-hz", "0").exit_code == 0
    # ... and the other way round: a log in g read as m/s^2 (issue 12: it passed 4 s and 5 s).
    q = tmp_path / "drop_g.txt"
    _table(q, t, acc)
    _one_line_error(_run("report", q, "--acc-unit", "mps2"), "0.102 g at rest", "look like g", "--acc-unit g")


def test_unit_named_in_the_columns_contradicting_the_option_is_refused(tmp_path, rng):
    t, acc = _drop_g(rng)
    p = tmp_path / "named.csv"
    _table(p, t, acc * G0, "time_s,ax_mps2,ay_mps2,az_mps2")
    _one_line_error(_run("report", p, "--acc-cols", "2,3,4", "--acc-unit", "mg"),
                    "field 'ax_mps2'", "column name says mps2", "--acc-unit is mg")


def test_g_data_without_a_unit_are_read_as_g_and_said(tmp_path, rng):
    t, acc = _drop_g(rng)
    p = tmp_path / "g.txt"
    _table(p, t, acc)                                    # g, header-less, no --acc-unit
    out_auto, out_g = tmp_path / "a.json", tmp_path / "g.json"
    r = _run("report", p, "--acc-cols", "2,3,4", "--threshold-g", "0.05", "--lowpass-hz", "0",
             "--required-s", "0.5", "--json", out_auto)
    assert r.exit_code == 0, r.output
    assert "read as g" in " ".join(r.output.split())
    assert _run("report", p, "--acc-unit", "g", "--threshold-g", "0.05", "--lowpass-hz", "0",
                "--required-s", "0.5", "--json", out_g).exit_code == 0
    a, g = json.loads(out_auto.read_text()), json.loads(out_g.read_text())
    assert a["longest_window_s"] == g["longest_window_s"] == pytest.approx(0.6, abs=2 / FS_HZ)
    assert any("read as g" in w for w in a["warnings"]) and g["warnings"] == []


def test_spec_csv_holding_g_under_mps2_names_is_refused(tmp_path, rng):
    t, acc = _drop_g(rng)
    p = tmp_path / "f.csv"
    write_log(FlightLog(t, dict(zip(ACC, acc.T)), source=str(p)), p)      # values in g, names say m/s^2
    _one_line_error(_run("report", p), "field 'acc_x_mps2'", "0.102 g at rest", "look like g")


def test_mostly_free_fall_without_rest_is_warned_not_refused(tmp_path, rng):
    # A capsule log of the drop alone (0.1 g of drag and offset, no rest): as g it would read
    # 0.98 g, but nothing says the log holds a rest: the unit is questioned, not refused.
    t = np.arange(0, 4, 1 / FS_HZ)
    acc = np.column_stack([0.98 + 0.3 * np.sin(2 * np.pi * 0.7 * t), 0.02 * rng.standard_normal(t.size),
                           0.3 * np.cos(2 * np.pi * 0.7 * t)])
    p = tmp_path / "capsule.txt"
    _table(p, t, acc)
    r = _run("report", p, "--acc-unit", "mps2", "--threshold-g", "0.2", "--lowpass-hz", "0", "--required-s", "1")
    assert r.exit_code == 0, r.stderr
    assert "far from 1 g" in " ".join(r.output.split())


# --------------------------------------------------------------------------- time units

def test_time_unit_checked_on_the_sample_interval(tmp_path, rng):
    t, acc = _drop_g(rng)
    p = tmp_path / "ms.txt"
    _table(p, t * 1000.0, acc * G0)                      # milliseconds, header-less
    out = tmp_path / "r.json"
    r = _run("report", p, "--acc-unit", "mps2", "--threshold-g", "0.05", "--lowpass-hz", "0", "--json", out)
    assert r.exit_code == 0, r.output                    # unstated: the interval says ms, and it is said
    assert "in ms" in " ".join(r.output.split())
    assert json.loads(out.read_text())["longest_window_s"] == pytest.approx(0.6, abs=2 / FS_HZ)
    _one_line_error(_run("report", p, "--acc-unit", "mps2", "--time-unit", "s"),
                    "median sample interval 5 s", "look like ms", "--time-unit ms")
    q = tmp_path / "s.csv"
    _table(q, t, acc * G0, "t (s),x,y,z")
    _one_line_error(_run("report", q, "--time-unit", "us"), "column name says s but --time-unit is us")


def test_spec_csv_with_a_millisecond_t_s_is_refused(tmp_path, rng):
    t, acc = _drop_g(rng)
    p = tmp_path / "f.csv"
    write_log(FlightLog(t * 1000.0, dict(zip(ACC, acc.T * G0)), source=str(p)), p)
    _one_line_error(_run("report", p), "field 't_s'", "look like ms")


# --------------------------------------------------------------------------- the sensor

def _coast_flight(rng, n_s: float = 14.0) -> tuple[np.ndarray, np.ndarray]:
    """Rest, 2 g boost, 6 s coast at 0 g, 3 g braking, rest; payload-grade noise."""
    t = np.arange(0, n_s, 1 / FS_HZ)
    lev = np.select([t < 2, t < 4, t < 10, t < 12], [1.0, 2.0, 0.0, 3.0], 1.0)
    acc = 25e-6 * G0 * np.sqrt(FS_HZ / 2) * rng.standard_normal((t.size, 3))
    acc[:, 2] -= G0 * lev
    return t, acc


def _verdicts(t, acc, **kw):
    a = assess_log(FlightLog(t, dict(zip(ACC, acc.T)), source="s"), threshold_g=1e-2, **kw)
    return a, [r["passed"] for r in a.score.requirements]


def test_working_sensor_passes_the_coast(rng):
    t, acc = _coast_flight(rng)
    a, passed = _verdicts(t, acc)
    assert passed == [True, True] and a.notes == ()


@pytest.mark.parametrize("fault, expect", [("zero", "reads exactly 0"), ("constant", "constant at"),
                                           ("clipped", "clipped at"), ("still_at_0.3g", "reading 0.3 g")])
def test_dead_stuck_or_clipped_sensor_is_not_verifiable(rng, fault, expect):
    t, acc = _coast_flight(rng)
    if fault == "zero":
        acc[:, 0] = 0.0
    elif fault == "constant":
        acc[:, 1] = 0.25
    elif fault == "clipped":                             # a +-1.8 g range: the 2 g and 3 g steps flatten
        acc[:, 2] = np.clip(acc[:, 2], -1.8 * G0, 1.8 * G0)
    else:                                                # the whole log 0.3 x: at rest it reads 0.3 g
        acc *= 0.3
    a, passed = _verdicts(t, acc)
    assert passed == [None, None]
    assert all("NOT VERIFIABLE" in r["verdict"] and expect in r["verdict"] for r in a.score.requirements)
    assert any(expect in n for n in a.notes)


def test_raw_ulog_sitting_at_1g_fails_with_the_numbers(tmp_path, rng):
    # Issue 12, found 3: a raw report of a log at rest said NOT VERIFIABLE; the level says FAIL.
    t = np.arange(0, 20, 1 / 250.0)
    acc = 0.0039 * np.sqrt(125.0) * rng.standard_normal((t.size, 3))   # the reference IMU's noise
    acc[:, 2] -= G0
    p = tmp_path / "rest.ulg"
    write_log(FlightLog(t, dict(zip(ACC, acc.T)), source=str(p)), p)
    out = tmp_path / "r.json"
    r = _run("report", p, "--lowpass-hz", "0", "--json", out)
    assert r.exit_code == 0, r.output
    d = json.loads(out.read_text())
    assert d["verdict"] == "FAIL" and [q["passed"] for q in d["requirements"]] == [False, False]
    assert d["noise_floor_g"] > d["threshold_g"]                       # raw: the floor alone would say NOT VERIFIABLE
    # The quietest 4 s read 1 g plus the noise's peak (about 2.5 sigma of 4.4 mg per axis).
    assert 1.0 < d["requirements"][0]["best_level_g"] < 1.03
    assert f"best level held 4 s is {d['requirements'][0]['best_level_g']:.3g} g" in d["verdict_reason"]


# --------------------------------------------------------------------------- the verdict rule

def test_noise_allowance_and_the_verdict_boundaries():
    # 5 Hz zero-phase order 4: noise bandwidth 4.49 Hz; 4 s hold 2 B T = 36 independent values.
    allowance = noise_allowance_g(1.0, 4.49, 4.0)
    assert allowance == pytest.approx(np.sqrt(stats.chi2.isf(1e-3 / 35.92, 3) / 3), rel=1e-9)
    assert 2.6 < allowance < 3.0
    # P(|n| > allowance) over one value, times 36 values: the stated 1e-3.
    assert 36 * stats.chi2.sf(3 * allowance ** 2, 3) == pytest.approx(1e-3, rel=0.01)
    common = dict(required_s=4.0, longest_s=0.3, threshold_g=1e-3, floor_g=1.4e-3, duration_s=28.0)
    allow = noise_allowance_g(1.4e-3, 4.49, 4.0)
    assert requirement_verdict(**common, best_level_g=2.8e-3, allowance_g=allow)["passed"] is None
    assert requirement_verdict(**common, best_level_g=1e-3 + 1.01 * allow, allowance_g=allow)["passed"] is False
    v = requirement_verdict(**{**common, "floor_g": 1e-4, "longest_s": 4.5}, best_level_g=8e-4, allowance_g=3e-4)
    assert v["passed"] is True and "margin +0.500 s" in v["verdict"]


@pytest.mark.parametrize("column, value, expect", [("acc_x_mps2", "1e308", "beyond any accelerometer's range"),
                                                   ("acc_y_mps2", "1e300", "beyond any accelerometer's range")])
def test_absurd_readings_refused_in_one_line(tmp_path, rng, column, value, expect):
    t, acc = _drop_g(rng)
    p = tmp_path / "f.csv"
    log = FlightLog(t, dict(zip(ACC, acc.T * G0)), source=str(p))
    write_log(log, p)
    lines = p.read_text().splitlines()
    head = lines[0].split(",")
    row = lines[500].split(",")
    row[head.index(column)] = value
    lines[500] = ",".join(row)
    p.write_text("\n".join(lines) + "\n")
    _one_line_error(_run("report", p), "sample 500", expect)
    assert "Warning" not in _run("report", p).stderr
