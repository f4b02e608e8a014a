"""Sample gaps (issue 12): found once, shown by `log info` and `report`, never spanned by a window
longer than --max-gap-s, bridged when shorter; one dropout never refuses a flight."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from zgtool.cli.main import app
from zgtool.constants import G0
from zgtool.errors import ZgtoolError
from zgtool.io import FlightLog, write_log
from zgtool.io.flightlog import ACC, find_gaps
from zgtool.report.microgravity import find_windows, score_flight

runner = CliRunner()
FS_HZ = 250.0
#: White noise of the payload-grade accelerometer class (25 ug/rtHz, SPEC 3) per axis at 250 Hz.
SIGMA_MPS2 = 25e-6 * G0 * np.sqrt(FS_HZ / 2)


def _run(*args):
    return runner.invoke(app, [str(a) for a in args])


def _acc(t: np.ndarray, level_g: np.ndarray, rng) -> dict:
    ch = {a: SIGMA_MPS2 * rng.standard_normal(t.size) for a in ACC}
    ch["acc_z_mps2"] = ch["acc_z_mps2"] - G0 * level_g
    return ch


def _coast(rng, hole: tuple[float, float] | None = None, coast=(5.0, 25.0), total_s=30.0) -> FlightLog:
    """1 g at rest, 0 g coast, 1 g at rest; samples inside ``hole`` (s, s) removed."""
    t = np.arange(0, total_s, 1 / FS_HZ)
    if hole is not None:
        t = t[(t < hole[0]) | (t >= hole[1])]
    lev = np.where((t >= coast[0]) & (t < coast[1]), 0.0, 1.0)
    return FlightLog(t, _acc(t, lev, rng), source="synthetic")


def _spans(windows, gap) -> bool:
    return any(w0 <= gap[0] and w1 >= gap[1] for w0, w1 in windows)


# --------------------------------------------------------------------------- the gap finder

def test_find_gaps_exact():
    t = np.arange(100) * 0.01
    t = np.delete(t, [10, 50, 51, 52])            # one sample, then three, missing
    g = find_gaps(t)
    assert g.count == 2 and g.step_s == pytest.approx(0.01)
    np.testing.assert_allclose(g.start_s, [0.09, 0.49])
    np.testing.assert_allclose(g.end_s, [0.11, 0.53])
    # missing time: each gap less the one step a normal sample takes: 1 and 3 samples
    np.testing.assert_allclose(g.missing_s, [0.01, 0.03], atol=1e-12)
    assert g.longest_s() == pytest.approx(0.04)
    # a step of 1.4 medians is jitter, 1.6 is a gap (the 1.5x rule)
    t2 = np.array([0.0, 1.0, 2.0, 3.4, 4.4, 6.0, 7.0])
    assert find_gaps(t2).index.tolist() == [4]


# --------------------------------------------------------------------------- windows and gaps

@pytest.mark.parametrize("lowpass_hz", [0.0, 5.0])
def test_no_window_spans_a_long_gap_and_a_short_one_is_bridged(rng, lowpass_hz):
    log = _coast(rng, hole=(15.0, 15.5))            # the glider case: 0.5 s dropout in a 20-s coast
    s = score_flight(log.t_s, log.stack(ACC), threshold_g=1e-2, lowpass_hz=lowpass_hz, noise_floor_g=1e-4)
    gap = (s.gaps["gaps"][0]["start_s"], s.gaps["gaps"][0]["end_s"])
    assert s.gaps["count"] == 1 and gap == pytest.approx((15.0 - 1 / FS_HZ, 15.5))
    assert s.gaps["split_at"] == [list(gap)] and s.gaps["segments"] == 2
    assert not _spans(s.windows, gap)
    # Split in two at the dropout: the coast before ends on the last sample before the hole, the
    # one after starts on the first sample after it (the level there is 0 g: the filter runs
    # per segment, so neither edge is smeared).
    before = [w for w in s.windows if w[1] <= gap[0]]
    after = [w for w in s.windows if w[0] >= gap[1]]
    assert before[-1][1] == gap[0] and after[0][0] == gap[1]
    assert s.longest_window_s == pytest.approx(10.0, abs=0.5)        # each half ~10 s, less the filter edge
    assert all(m == 0.0 for m in s.windows_missing_s)
    # The longest half ends at the dropout: its exit transient is not looked for across the gap.
    assert s.longest_window[1] == gap[0] and s.exit is None and s.entry is not None
    # With --max-gap-s above the dropout it is bridged: one ~20-s window that says what it lacks.
    b = score_flight(log.t_s, log.stack(ACC), threshold_g=1e-2, lowpass_hz=lowpass_hz, noise_floor_g=1e-4,
                     max_gap_s=1.0)
    assert b.gaps["split_at"] == [] and _spans(b.windows, gap)
    assert b.longest_window_s == pytest.approx(20.0, abs=1.0)
    # The hole removed samples 15.000 .. 15.496: the step from 14.996 to 15.5 less one step.
    assert b.longest_window_missing_s() == pytest.approx(0.5, abs=1e-9)


def test_nine_second_hole_is_no_longer_a_false_pass(tmp_path, rng):
    # Issue 12, found 1: 1 s of 0 g, a 9 s hole, 1 s of 0 g read raw gave an 11-s window and PASS.
    t = np.concatenate([np.arange(0, 3, 1 / FS_HZ), np.arange(12, 15, 1 / FS_HZ)])
    lev = np.where((t >= 2) & (t < 13), 0.0, 1.0)
    p = tmp_path / "hole.csv"
    write_log(FlightLog(t, _acc(t, lev, rng), source=str(p)), p)
    out = tmp_path / "r.json"
    r = _run("report", p, "--lowpass-hz", "0", "--threshold-g", "0.01", "--json", out)
    assert r.exit_code == 0, r.output
    d = json.loads(out.read_text())
    assert d["longest_window_s"] == pytest.approx(1.0, abs=2 / FS_HZ)
    assert [r["passed"] for r in d["requirements"]] == [False, False]
    assert d["gaps"] == [{"start_s": pytest.approx(3 - 1 / FS_HZ), "end_s": 12.0}]
    assert "sample gaps" in r.output and "split the flight" in " ".join(r.output.split())


def test_one_dropped_sample_reports_normally(tmp_path, rng):
    log = _coast(rng)
    keep = np.ones(len(log), dtype=bool)
    keep[int(15.0 * FS_HZ)] = False                  # one sample, mid-coast
    dropped = FlightLog(log.t_s[keep], {a: log[a][keep] for a in ACC}, source="dropped")
    full = score_flight(log.t_s, log.stack(ACC), threshold_g=1e-2)
    one = score_flight(dropped.t_s, dropped.stack(ACC), threshold_g=1e-2)
    assert one.gaps["count"] == 1 and one.gaps["split_at"] == [] and one.resampled
    # Bridged by interpolation before the filter: the window moves by at most a sample per edge.
    assert one.longest_window_s == pytest.approx(full.longest_window_s, abs=2 / FS_HZ)
    assert one.longest_window_missing_s() == pytest.approx(1 / FS_HZ, abs=1e-9)
    # ... and a ULog with that dropped sample goes through `zgtool report` with the default filter.
    p = tmp_path / "dropped.ulg"
    write_log(dropped, p)
    out = tmp_path / "d.json"
    r = _run("report", p, "--threshold-g", "0.01", "--json", out)
    assert r.exit_code == 0, r.output
    d = json.loads(out.read_text())
    assert d["gap_summary"]["count"] == 1 and d["longest_window_s"] == pytest.approx(one.longest_window_s, abs=1e-3)
    assert d["verdict"] == "PASS"


def test_stretch_too_short_to_filter_is_left_out(rng):
    # 10 samples between two long gaps cannot hold the order-4 low-pass (15 needed): left out.
    t = np.concatenate([np.arange(0, 6, 1 / FS_HZ), 7 + np.arange(10) / FS_HZ, 8 + np.arange(0, 6, 1 / FS_HZ)])
    lev = np.ones(t.size)
    s = score_flight(t, np.column_stack([_acc(t, lev, rng)[a] for a in ACC]), threshold_g=1e-2)
    assert s.gaps["unscored"] == [[7.0, pytest.approx(7 + 9 / FS_HZ)]]
    assert s.gaps["segments"] == 2 and s.signals.t_s.size == t.size - 10


def test_bridging_that_would_invent_most_samples_is_refused():
    # --max-gap-s that bridges a 1e6-s hole would interpolate 2.5e8 samples among 2500 read.
    t = np.concatenate([np.arange(0, 5, 1 / FS_HZ), 1e6 + np.arange(0, 5, 1 / FS_HZ)])
    acc = np.zeros((t.size, 3))
    acc[:, 2] = -G0
    with pytest.raises(ZgtoolError, match="would interpolate 249998749 samples among 2500 read"):
        score_flight(t, acc, max_gap_s=1e9)


def test_start_and_end_select_the_time_scored(tmp_path, rng):
    p = tmp_path / "c.csv"
    write_log(_coast(rng), p)
    out = tmp_path / "r.json"
    r = _run("report", p, "--threshold-g", "0.01", "--start-s", "10", "--end-s", "20", "--json", out)
    assert r.exit_code == 0, r.output
    d = json.loads(out.read_text())
    # Inside the coast, the whole 10 s are under the threshold: no filter edge (odd extension).
    assert d["windows"] == [[10.0, 20.0]] and d["duration_s"] == 10.0
    r = _run("report", p, "--start-s", "40", "--end-s", "50")
    assert r.exit_code == 1 and "fewer than two samples between 40.0 and 50.0 s" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


# --------------------------------------------------------------------------- log info

def test_log_info_lists_gaps(tmp_path, rng):
    log = _coast(rng, hole=(15.0, 15.5), total_s=20.0)
    p = tmp_path / "g.csv"
    write_log(log, p)
    out = tmp_path / "i.json"
    r = _run("log", "info", p, "--json", out)
    assert r.exit_code == 0, r.output
    g = json.loads(out.read_text())["gaps"]
    assert g["count"] == 1 and g["longest_s"] == pytest.approx(0.5 + 1 / FS_HZ, abs=1e-6)
    assert g["missing_s"] == pytest.approx(0.5, abs=1e-6)
    assert "sample gaps: 1" in " ".join(r.output.split())


# --------------------------------------------------------------------------- real logs

REAL_ULOGS = ("ulog/kd0aij_S250_flight3_log1.ulg", "ulog/pyulog_sample.ulg", "ulog/pyulog_sample_appended_multiple.ulg",
              "ulog/pyulog_sample_log_small.ulg", "ulog/roboto_test.ulg", "ulog_sitl/pyulog_sample_px4_events.ulg")


@pytest.mark.parametrize("name", REAL_ULOGS)
def test_real_ulogs_report_through_their_dropouts_and_fail_at_1g(shared_dir, tmp_path, name):
    path = shared_dir / "data" / "real" / name
    if not path.is_file():
        pytest.skip(f"{name} is not in ../shared/data/real")
    out, info = tmp_path / "r.json", tmp_path / "i.json"
    r = _run("report", path, "--json", out)
    assert r.exit_code == 0, r.stderr
    d = json.loads(out.read_text())
    # Every one of them sits or hovers at about 1 g: FAIL, decided by the measured level.
    assert d["verdict"] == "FAIL" and "above the threshold by more than" in d["verdict_reason"]
    assert 0.9 < d["best_level_g_for_required_s"] < 3.0
    assert _run("log", "info", path, "--json", info).exit_code == 0
    assert json.loads(info.read_text())["gaps"]["count"] == d["gap_summary"]["count"]
    assert len(d["gaps"]) == d["gap_summary"]["count"]


def test_real_phone_drop_unchanged_by_gap_handling(shared_dir):
    # A gap-free real log scores the same as before (0.62-s drop, test_report's figures).
    from zgtool.report.assess import load_flight

    path = shared_dir / "data" / "real" / "freefall" / "phone_drop" / "fall_vertical_1.txt"
    if not path.is_file():
        pytest.skip("phone drops are not in ../shared/data/real")
    log = load_flight(path, acc_cols="2,3,4")
    s = score_flight(log.t_s, log.stack(ACC), threshold_g=0.2, lowpass_hz=0, required_s=0.4)
    assert s.gaps["count"] == 0 and s.longest_window_s == pytest.approx(0.62, abs=0.02)
    assert Path(log.source).name == "fall_vertical_1.txt"


@settings(max_examples=80, deadline=None)
@given(st.lists(st.booleans(), min_size=2, max_size=60), st.sets(st.integers(1, 59), max_size=6))
def test_windows_with_segments_equal_windows_per_segment(under, cuts):
    # No run crosses a segment boundary: the same as finding the runs of each segment alone.
    under = np.array(under)
    bounds = [0, *sorted(c for c in cuts if c < under.size), under.size]
    segments = list(zip(bounds[:-1], bounds[1:]))
    starts, ends = find_windows(under, segments)
    per = [find_windows(under[a:b]) for a, b in segments]
    np.testing.assert_array_equal(starts, np.concatenate([s + a for (s, _), (a, _) in zip(per, segments)]))
    np.testing.assert_array_equal(ends, np.concatenate([e + a for (_, e), (a, _) in zip(per, segments)]))
