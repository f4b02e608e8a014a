"""``zgtool report``: foreign accelerometer tables, real phone drops, the CLI and its refusals."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from zgtool.report.assess import assess_log, load_flight
from zgtool.report.microgravity import score_flight
from zgtool.cli.main import app
from zgtool.constants import G0
from zgtool.errors import ZgtoolError
from zgtool.io import FlightLog, write_log
from zgtool.io.flightlog import ACC
from zgtool.io.foreign_accel import read_foreign_accel, sniff_format

DROP = Path(__file__).resolve().parents[1] / "data" / "freefall" / "phone_drop_fall_1.csv"
PHONE_COLS = ("Time (s)", "Acceleration x (m/s^2),Acceleration y (m/s^2),Acceleration z (m/s^2)")
runner = CliRunner()


def _run(*args):
    return runner.invoke(app, [str(a) for a in args])


def _one_line_error(r, expect: str):
    assert r.exit_code == 1, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and expect in lines[0] and "Traceback" not in r.output, r.stderr


def drop_time_s(height_m: float) -> float:
    """Vacuum free-fall time from rest through height h: t = sqrt(2 h / g) (Galileo; any
    mechanics text, e.g. Halliday, Resnick & Walker, Fundamentals of Physics, eq. 2-16)."""
    return float(np.sqrt(2 * height_m / G0))


# --------------------------------------------------------------------------- foreign tables

@pytest.mark.parametrize("text, expect", [
    ('"Time (s)","a x"\n0.1,1.5\n0.2,1.6\n', (",", ".", True)),
    ("0.1\t1.5\t2\n0.2\t1.6\t2\n", ("\t", ".", False)),
    ("0.1   1.5 2\n0.2 1.6    2\n", (r"\s+", ".", False)),
    ('"t";"x"\n0,1;1,5\n0,2;1,6\n', (";", ",", True)),
])
def test_sniff_format(text, expect):
    assert sniff_format(Path("x"), text) == expect


def test_foreign_units_columns_and_decimal_comma(tmp_path):
    p = tmp_path / "export.csv"
    p.write_text('"Zeit (s)";"ax (g)";"ay (g)";"az (g)"\n0,00;0,0;0,0;1,0\n0,01;0,5;0,0;1,0\n0,02;0,0;0,0;0,0\n')
    log = read_foreign_accel(p, "zeit (s)", "ax (g),3,az (g)", "mg")
    np.testing.assert_allclose(log.t_s, [0.0, 0.01, 0.02])
    np.testing.assert_allclose(log["acc_x_mps2"], [0.0, 0.5 * G0 / 1000, 0.0])   # mg -> m/s^2 exactly
    np.testing.assert_allclose(log["acc_z_mps2"], [G0 / 1000, G0 / 1000, 0.0])
    assert log.meta["decimal"] == "," and log.meta["acc_cols"] == ["ax (g)", "ay (g)", "az (g)"]


@pytest.mark.parametrize("body, expect", [
    ("t,x,y,z\n0,1,2,3\n0.1,1,oops,3\n", "field 'y', row 3: not a number: 'oops'"),
    ("t,x,y,z\n0,1,2,3\n0.1,1,,3\n", "field 'y', row 3: missing value"),
    ("t,x,y,z\n0,1,2,3\n0.2,1,2,3\n0.1,1,2,3\n", "field 't', row 4: time is not strictly increasing"),
])
def test_foreign_refusals_name_column_and_row(tmp_path, body, expect):
    p = tmp_path / "bad.csv"
    p.write_text(body)
    with pytest.raises(ZgtoolError, match=expect.replace("(", r"\(").replace(")", r"\)")):
        read_foreign_accel(p, "t", "x,y,z")


def test_foreign_unknown_column_lists_the_columns(tmp_path):
    p = tmp_path / "a.csv"
    p.write_text("t,x,y,z\n0,1,2,3\n0.1,1,2,3\n")
    with pytest.raises(ZgtoolError, match=r"field 'w'.*columns: 1:'t', 2:'x'"):
        read_foreign_accel(p, "t", "x,y,w")


# --------------------------------------------------------------------------- real phone drops

def test_phone_drop_window_matches_free_fall_time():
    log = read_foreign_accel(DROP, *PHONE_COLS, "mps2")
    s = score_flight(log.t_s, log.stack(ACC), threshold_g=0.2, lowpass_hz=0, required_s=0.4)
    # About 1.9 m: sqrt(2h/g) = 0.6225 s. Drag (<= 0.05 g here) lengthens a 0.6-s fall by well
    # under 1 %. Window edges quantise to one 5-ms sample; "about 1.9 m" allows +-0.1 m.
    assert s.longest_window_s == pytest.approx(0.614, abs=0.006)
    h = 0.5 * G0 * s.longest_window_s ** 2
    assert 1.8 <= h <= 2.0
    assert abs(s.longest_window_s - drop_time_s(1.9)) < drop_time_s(2.0) - drop_time_s(1.9)
    # The phone never reads 0 g: the accelerometer's offset (BMI160 zero-g offset, tens of mg)
    # keeps the free-fall level near 0.1 g, so no window exists under 0.08 g and the best level
    # held 0.4 s is 0.14 g; the level is at least the x-axis offset seen in free fall.
    w = s.longest_window
    mid = (log.t_s > w[0] + 0.1) & (log.t_s < w[1] - 0.1)
    offset_x_g = abs(np.median(log["acc_x_mps2"][mid])) / G0
    assert 0.08 < offset_x_g < 0.12
    assert s.best_level_g_for_required_s >= offset_x_g
    curve = dict(zip(np.round(s.curve_thresholds_g, 6), s.curve_longest_s))
    assert curve[round(10 ** -1.1, 6)] == 0.0
    # Removing the offsets of the two axes across the fall (x, z; drag is along y) moves the
    # 0.2-g window's end by three samples (15 ms, 2.5 %) and its start not at all: release and
    # impact are abrupt, so a 0.1-g offset barely moves the crossings. Bias-free, the window is
    # 0.629 s, h = 1.94 m, as the three vertical drops in shared/ give.
    bias = np.zeros(3)
    bias[[0, 2]] = np.median(log.stack(ACC)[mid][:, [0, 2]], axis=0)
    s_fix = score_flight(log.t_s, log.stack(ACC) - bias, threshold_g=0.2, lowpass_hz=0, required_s=0.4)
    assert s_fix.longest_window[0] == s.longest_window[0]
    assert 0 <= s_fix.longest_window_s - s.longest_window_s <= 3 * np.max(np.diff(log.t_s))


def test_phone_drop_default_filter_cost():
    # The 17-g impact smeared by the 5 Hz zero-phase filter eats a third of the 0.6-s fall.
    log = read_foreign_accel(DROP, *PHONE_COLS, "mps2")
    raw = score_flight(log.t_s, log.stack(ACC), threshold_g=0.2, lowpass_hz=0)
    f5 = score_flight(log.t_s, log.stack(ACC), threshold_g=0.2, lowpass_hz=5.0)
    assert 0.2 < raw.longest_window_s - f5.longest_window_s < 0.3
    assert f5.hypergravity["braking"]["peak_g"] < raw.hypergravity["braking"]["peak_g"] / 2


def test_phone_vertical_drops_and_static_offset(shared_dir):
    d = shared_dir / "data" / "real" / "freefall" / "phone_drop"
    static = read_foreign_accel(d / "accel_static.txt")   # header-less, tab: columns 1, 2-4
    times = []
    for k in (1, 2, 3):
        log = read_foreign_accel(d / f"fall_vertical_{k}.txt")
        assert log.meta["header"] is False
        s = score_flight(log.t_s, log.stack(ACC), threshold_g=0.2, lowpass_hz=0, required_s=0.4)
        times.append(s.longest_window_s)
        w = s.longest_window
        mid = (log.t_s > w[0] + 0.1) & (log.t_s < w[1] - 0.1)
        # The x offset in free fall equals the x reading at rest face-up within a table tilt:
        # 1 degree of tilt moves it by sin(1 deg) = 0.017 g.
        assert abs(np.median(log["acc_x_mps2"][mid]) - np.median(static["acc_x_mps2"])) / G0 < 0.02
    assert np.median(times) == pytest.approx(drop_time_s(1.9), abs=0.01)
    assert max(times) - min(times) <= 2.0 / 198.6 + 1e-9             # repeatable to two samples


# --------------------------------------------------------------------------- native logs and the CLI

def _coast_log(path: Path, rng, coast_s: float = 5.0) -> FlightLog:
    """250 Hz bang-coast-bang: rest, 2 g boost, coast at 0 g, 3 g braking, rest; with phases and
    the reference IMU's white noise (400 ug/sqrt(Hz))."""
    fs = 250.0
    t = np.arange(0, 8 + coast_s, 1 / fs)
    t_c0, t_c1 = 3.0, 3.0 + coast_s
    lev = np.select([t < 1, t < t_c0, t < t_c1, t < t_c1 + 2], [1.0, 2.0, 0.0, 3.0], 1.0)
    mode = np.select([t < 1, t < t_c0, t < t_c1, t < t_c1 + 2],
                     ["countdown", "ascent", "microgravity", "braking"], "hold").astype(object)
    sigma = 0.0039 * np.sqrt(fs / 2)
    ch = {a: sigma * rng.standard_normal(t.size) for a in ACC}
    ch["acc_z_mps2"] = ch["acc_z_mps2"] - G0 * lev
    log = FlightLog(t, ch, mode, source=str(path))
    write_log(log, path)
    return log


def test_cli_report_native_csv_json_html(tmp_path, rng):
    p = tmp_path / "flight.csv"
    _coast_log(p, rng)
    out, page = tmp_path / "r.json", tmp_path / "r.html"
    r = _run("report", p, "--threshold-g", "0.01", "--json", out, "--html", page)
    assert r.exit_code == 0, r.output
    d = json.loads(out.read_text())
    for key in ("longest_window_s", "threshold_g", "windows", "best_level_g_for_required_s"):
        assert key in d
    # Under 1e-2 g (well above the 1.5e-3 g floor) the 5-s coast loses the filter's settling at
    # both ends (2 g and 3 g steps, 0.29 s and 0.31 s analytically) plus noise: 4.3-4.5 s.
    assert 4.3 < d["longest_window_s"] < 4.5
    assert d["requirements"][0]["passed"] is True and d["requirements"][1]["passed"] is False
    assert d["hypergravity"]["basis"] == "logged phases"
    assert d["noise_floor_vehicle_g"] == pytest.approx(1.46e-3, rel=0.01)
    text = " ".join(r.output.split())
    assert "PASS (4 s at 0.01 g)" in text and "FAIL (5 s at 0.01 g)" in text
    assert page.read_text().startswith("<!DOCTYPE html>")
    # The default 1e-3 g is under the reference IMU's floor at 5 Hz: said in words.
    r2 = _run("report", p)
    assert r2.exit_code == 0 and "NOT VERIFIABLE" in " ".join(r2.output.split())


def test_report_equals_score_flight_on_the_same_arrays(tmp_path, rng):
    # What the simulator will check: report on a written log = score_flight on its arrays.
    p = tmp_path / "f.csv"
    log = _coast_log(p, rng)
    direct = score_flight(log.t_s, log.stack(ACC), mode=log.mode).to_dict()
    via = assess_log(load_flight(p)).to_dict()
    # The CSV keeps 9 significant digits: levels agree to 1e-8 relative, windows sample for sample.
    for key in ("longest_window_s", "best_level_g_for_required_s", "noise_floor_g"):
        assert via[key] == pytest.approx(direct[key], rel=1e-6, abs=1e-9)
    assert len(via["windows"]) == len(direct["windows"])
    np.testing.assert_allclose(np.array(via["windows"]), np.array(direct["windows"]), atol=1e-9)


def test_cli_compare_repeatability(tmp_path, rng):
    paths = []
    for k, coast in enumerate((4.8, 5.0, 5.2)):
        p = tmp_path / f"f{k}.csv"
        _coast_log(p, rng, coast)
        paths.append(p)
    out = tmp_path / "c.json"
    r = _run("report", "--compare", *paths, "--threshold-g", "0.01", "--json", out)
    assert r.exit_code == 0, r.output
    rep = json.loads(out.read_text())["repeatability"]["longest_window_s"]
    # Coasts of 4.8, 5.0, 5.2 s less the same filter settling: median 5.0 - 0.6, range 0.4 s.
    assert rep["n"] == 3 and rep["median"] == pytest.approx(4.4, abs=0.1)
    assert rep["range"] == pytest.approx(0.4, abs=2 / 250 * 2)


def test_cli_foreign_phone_drop(tmp_path):
    out = tmp_path / "p.json"
    r = _run("report", DROP, "--time-col", "1", "--acc-cols", "2,3,4", "--acc-unit", "mps2",
             "--threshold-g", "0.2", "--lowpass-hz", "0", "--required-s", "0.5", "--json", out)
    assert r.exit_code == 0, r.output
    d = json.loads(out.read_text())
    assert d["longest_window_s"] == pytest.approx(0.614, abs=0.006)
    assert d["log_format"] == "foreign-accel"


def test_cli_refusals(tmp_path, rng):
    p = tmp_path / "noacc.csv"
    p.write_text("t_s,gyro_x_radps\n0,0\n0.1,0\n")
    _one_line_error(_run("report", p), "field 'acc_x_mps2': missing")
    _one_line_error(_run("report", DROP, "--time-col", "Time (s)", "--acc-cols", "2,3,9"), "field '9'")
    _one_line_error(_run("report", DROP), "--time-col")
    _one_line_error(_run("report", tmp_path / "absent.csv"), "no such file")
    _one_line_error(_run("report", DROP, "--acc-cols", "2,3,4", "--lowpass-hz", "150"), "Nyquist")
    _one_line_error(_run("report", DROP, "--compare"), "at least two")
    _one_line_error(_run("report", DROP, "--acc-cols", "2,3,4", "--json", DROP), "overwrite")
    assert _run("report", DROP, "--acc-unit", "furlong").exit_code == 2          # usage error
