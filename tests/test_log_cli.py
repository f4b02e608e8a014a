"""``zgtool log info`` and ``zgtool log convert``: results, JSON, refusals, exit codes."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from zgtool.cli.main import app
from zgtool.constants import G0
from zgtool.io import FlightLog, read_log
from zgtool.io.csvlog import write_csv_log
from zgtool.io.flightlog import ACC, GYRO, SERVO_CMD

GOLDEN = Path(__file__).resolve().parents[1] / "data" / "ulog" / "pyulog_sample_appended_multiple.ulg"
runner = CliRunner()


def _run(*args):
    return runner.invoke(app, [str(a) for a in args])


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _bench_csv(path: Path, rng: np.random.Generator, n: int = 500) -> FlightLog:
    """100 Hz bench log at rest with a 'manual' then 'hold' mode and servo commands at neutral."""
    t = np.arange(n) * 0.01
    ch = {a: 0.02 * rng.standard_normal(n) for a in ACC[:2]}
    ch["acc_z_mps2"] = -G0 + 0.02 * rng.standard_normal(n)
    ch.update({g: 0.001 * rng.standard_normal(n) for g in GYRO})
    ch.update({s: np.full(n, 1500.0) for s in SERVO_CMD})
    ch["servo_cmd_us_3"][:100] = 2000.0                  # beyond the reference vehicle's 1900 us
    mode = np.array(["manual"] * 300 + ["hold"] * (n - 300), dtype=object)
    log = FlightLog(t, ch, mode, source=str(path))
    write_csv_log(log, path)
    return log


def test_info_golden_ulog_json(tmp_path):
    out = tmp_path / "info.json"
    r = _run("log", "info", GOLDEN, "--json", out)
    assert r.exit_code == 0, r.output
    text = " ".join(r.output.split())                 # rich wraps lines at the terminal width
    assert "acc<-sensor_combined" in text and "2373 samples" in text and "modes: manual 9.62 s" in text
    d = json.loads(out.read_text())
    assert d["format"] == "ulog" and d["samples"] == 2373
    assert d["duration_s"] == pytest.approx(9.6176, abs=1e-6)
    assert d["rate_hz"] == pytest.approx(250.0)
    assert d["channels"]["q_w"]["source"] == "vehicle_attitude"
    assert d["channels"]["q_w"]["rate_hz"] == pytest.approx(31.26, abs=0.01)   # median message rate
    assert d["channels"]["servo_cmd_us_1"]["rate_hz"] == pytest.approx(10.34, abs=0.01)
    assert d["purposes"]["report"]["ready"] is True
    assert d["purposes"]["geofence"]["lacking"] == ["pos_n_m", "pos_e_m"]
    assert d["modes"] == {"manual": pytest.approx(9.6176, abs=1e-6)}             # one mode, whole log
    assert d["topics_used"]["acc"] == "sensor_combined"
    # disarmed motors at 900 us are all below the reference vehicle's 1100..1900 us servo range
    assert d["servo_check"]["command_range_us"] == pytest.approx([1100.0, 1900.0], abs=0.01)
    assert d["servo_check"]["fraction_outside"] == 1.0


def test_info_csv_modes_and_servo_range(tmp_path, rng):
    csv = tmp_path / "bench.csv"
    _bench_csv(csv, rng)
    out = tmp_path / "i.json"
    r = _run("log", "info", csv, "--json", out)
    assert r.exit_code == 0, r.output
    d = json.loads(out.read_text())
    assert d["format"] == "csv" and d["samples"] == 500 and d["rate_hz"] == pytest.approx(100.0)
    # each sample's mode holds 10 ms: 300 manual samples -> 3.00 s, then 1.99 s of hold
    assert d["modes"] == {"manual": pytest.approx(3.0), "hold": pytest.approx(1.99)}
    assert d["purposes"]["faults"]["ready"] is True and d["purposes"]["replay"]["ready"] is False
    # 100 of 500 samples of one of four servos at 2000 us: 5 % of all commands
    assert d["servo_check"]["fraction_outside"] == pytest.approx(100 / 2000)


def test_convert_ulog_to_csv_and_back(tmp_path):
    csv, ulg = tmp_path / "g.csv", tmp_path / "g.ulg"
    before = _sha(GOLDEN)
    r = _run("log", "convert", GOLDEN, csv, "--json", tmp_path / "c.json")
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "c.json").read_text())["samples"] == 2373
    r = _run("log", "convert", csv, ulg)
    assert r.exit_code == 0, r.output
    a, b = read_log(csv), read_log(ulg)
    assert len(a) == len(b) == 2373 and a.names == b.names
    np.testing.assert_allclose(b.t_s, a.t_s, atol=0.5e-6 + 1e-7)       # integer us, CSV 9 digits
    for name in a.names:   # float32 in the ULog: one ulp 2**-23, plus CSV's 9 significant digits
        np.testing.assert_allclose(b[name], a[name], rtol=2.0 ** -23 + 1e-8, equal_nan=True)
    assert list(b.mode) == list(a.mode) == ["manual"] * 2373
    assert _sha(GOLDEN) == before                                        # input untouched


def test_convert_refuses_to_overwrite_input(tmp_path, rng, monkeypatch):
    csv = tmp_path / "bench.csv"
    _bench_csv(csv, rng)
    before = _sha(csv)
    monkeypatch.chdir(tmp_path)
    for target in (csv, Path("./bench.csv")):
        r = _run("log", "convert", csv, target)
        assert r.exit_code == 1
        assert "overwrite" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert _sha(csv) == before


@pytest.mark.parametrize("content, name, expect", [
    (b"this is not a ulog", "junk.ulg", "junk.ulg: not a readable ULog"),
    (None, "absent.csv", "absent.csv: no such file"),
    (b"t_s,acc_x_mps2\n0,1\n1,x\n", "bad.csv", "field 'acc_x_mps2', row 2"),
    (b"whatever", "log.txt", "unknown log format '.txt'"),
])
def test_bad_input_exit_1_one_line(tmp_path, content, name, expect):
    path = tmp_path / name
    if content is not None:
        path.write_bytes(content)
    for args in (("log", "info", path), ("log", "convert", path, tmp_path / "o.csv")):
        r = _run(*args)
        assert r.exit_code == 1, r.output
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and expect in lines[0] and "Traceback" not in r.output
    assert not (tmp_path / "o.csv").exists()


def test_convert_refuses_unknown_output_format_before_reading(tmp_path):
    r = _run("log", "convert", GOLDEN, tmp_path / "out.bin")
    assert r.exit_code == 1 and "unknown log format '.bin'" in r.stderr
    assert not (tmp_path / "out.bin").exists()


def test_usage_errors_exit_2():
    assert _run("log", "info").exit_code == 2
    assert _run("log", "convert", GOLDEN).exit_code == 2
    assert _run("log", "info", GOLDEN, "--no-such-option").exit_code == 2


def _figures(output: str) -> list[str]:
    """The summary figures `log info` prints: the header's counts and times, servo range, gaps."""
    text = " ".join(output.split())
    head = text[text.index("format"):text.index("time base")].split(",", 1)[1]
    servo = text[text.index("servo commands"):text.index(" us", text.index("outside")) + 3]
    gaps = text[text.index("sample gaps"):].split(" purpose")[0].split("┏")[0]
    return [head, servo, gaps]


def test_info_same_figures_for_ulog_and_csv_of_one_flight(tmp_path, rng):
    # Issue 11 item 4: a command of 1899.99996 us (what a CSV keeps) is 1900.0 in float32 (what a
    # ULog keeps); the 1100..1900 us range check must not call it outside in one and not the other.
    log = _bench_csv(tmp_path / "b.csv", rng)
    ch = dict(log.channels)
    ch["servo_cmd_us_3"] = np.where(np.arange(len(log)) < 100, 1899.99996, 1100.00004)
    one = FlightLog(log.t_s, ch, log.mode, source="one")
    csv, ulg = tmp_path / "one.csv", tmp_path / "one.ulg"
    write_csv_log(one, csv)
    from zgtool.io import write_log

    write_log(one, ulg)
    assert np.float32(1899.99996) == np.float32(1900.0)         # the rounding this is about
    outs = [_run("log", "info", p, "--json", tmp_path / f"{p.suffix[1:]}.json") for p in (csv, ulg)]
    assert all(r.exit_code == 0 for r in outs), [r.output for r in outs]
    d_csv, d_ulg = (json.loads((tmp_path / f"{s}.json").read_text()) for s in ("csv", "ulg"))
    assert d_csv["servo_check"]["fraction_outside"] == d_ulg["servo_check"]["fraction_outside"] == 0.0
    assert _figures(outs[0].output) == _figures(outs[1].output)
    assert "0.0 % outside" in _figures(outs[1].output)[1]
