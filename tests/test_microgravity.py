"""The microgravity score: window arithmetic, the filter's cost, noise floor, transients."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from zgtool.report.microgravity import (best_level_for_duration, filter_enbw_hz, find_windows, forward_max,
                                          longest_window, noise_floor_from_density, score_flight)
from zgtool.constants import G0
from zgtool.errors import ZgtoolError


def z_only(level_g: np.ndarray) -> np.ndarray:
    """(N, 3) specific force whose level is ``level_g``, all on the z axis (FRD: -z up at rest)."""
    acc = np.zeros((level_g.size, 3))
    acc[:, 2] = -G0 * level_g
    return acc


def filtfilt_butterworth_step_residual(tau_s: np.ndarray, fc_hz: float, order: int) -> np.ndarray:
    """Analytic residual 1 - s(tau) of the zero-phase Butterworth after a unit step down at tau=0.

    filtfilt of an order-n Butterworth has the real, even frequency response
    F(w) = 1 / (1 + (w/wc)^(2n)). Closing the inverse Fourier integral in the upper half plane
    (residue theorem; e.g. Oppenheim & Schafer, Discrete-Time Signal Processing, 3rd ed., for
    the Butterworth poles) gives, for tau >= 0, 1 - s(tau) = (1/2n) sum_k exp(i w_k tau) with
    w_k = wc exp(i pi (2k+1) / (2n)), k = 0..n-1: 1/2 at tau = 0, decaying with ringing.
    """
    wc = 2 * np.pi * fc_hz
    wk = wc * np.exp(1j * np.pi * (2 * np.arange(order) + 1) / (2 * order))
    return (np.exp(1j * np.outer(tau_s, wk)).sum(axis=1) / (2 * order)).real


def analytic_filter_cost_s(threshold_g: float, step_g: float, fc_hz: float = 5.0, order: int = 4) -> float:
    """Time after a step from ``step_g`` to 0 g until the filtered level stays under the threshold."""
    # Coarse 0.1-ms grid (the ringing period is 1/fc = 0.2 s), then 0.1 us around the last crossing.
    tau = np.arange(0.0, 3.0, 1e-4)
    r = np.abs(step_g * filtfilt_butterworth_step_residual(tau, fc_hz, order))
    t0 = tau[np.flatnonzero(r >= threshold_g)[-1]]
    fine = np.arange(t0, t0 + 1e-4, 1e-7)
    r = np.abs(step_g * filtfilt_butterworth_step_residual(fine, fc_hz, order))
    return float(fine[np.flatnonzero(r >= threshold_g)[-1]])


# --------------------------------------------------------------------------- window arithmetic

def test_windows_exact_on_constructed_levels():
    dt = 0.01
    t = np.arange(1000) * dt
    lev = np.full(t.size, 0.5)
    lev[0:50] = 1e-4          # from the first sample
    lev[100:350] = 1e-4       # 250 samples: window [1.00, 3.50]
    lev[400] = 1e-4           # single sample: [4.00, 4.01]
    lev[900:] = 1e-4          # runs to the last sample: [9.00, 9.99]
    s = score_flight(t, z_only(lev), threshold_g=1e-3, lowpass_hz=0, required_s=2.0, noise_floor_g=1e-5)
    # Times come from the same array, so the arithmetic is exact (no tolerance).
    assert s.windows == ((t[0], t[50]), (t[100], t[350]), (t[400], t[401]), (t[900], t[999]))
    assert s.longest_window_s == t[350] - t[100]
    assert s.longest_window == (t[100], t[350])
    assert s.total_under_threshold_s == pytest.approx((0.5 + 2.5 + 0.01 + 0.99), abs=1e-12)
    assert s.best_level_g_for_required_s == pytest.approx(1e-4)
    # A level exactly at the threshold ends a window ("at or above").
    lev2 = lev.copy()
    lev2[200] = 1e-3
    s2 = score_flight(t, z_only(lev2), threshold_g=1e-3, lowpass_hz=0, noise_floor_g=1e-5)
    assert (t[100], t[200]) in s2.windows and (t[201], t[350]) in s2.windows


@pytest.mark.parametrize("jitter", [0.0, 0.3])
def test_window_of_a_parabolic_level_within_one_sample(rng, jitter):
    # level = A (t - 5)^2 is under thr for |t - 5| < sqrt(thr / A): analytic length 2 sqrt(thr/A).
    dt = 0.002
    t = np.cumsum(np.full(6000, dt) * (1 + jitter * rng.uniform(-1, 1, 6000)))
    a_per_s2, thr = 0.01, 1e-3
    lev = a_per_s2 * (t - 5.0) ** 2
    s = score_flight(t, z_only(lev), threshold_g=thr, lowpass_hz=0, noise_floor_g=0.0)
    exact = 2 * np.sqrt(thr / a_per_s2)
    # Each edge lands on the first sample past the crossing: error under one (largest) step.
    assert abs(s.longest_window_s - exact) < np.max(np.diff(t))
    assert abs(0.5 * sum(s.longest_window) - 5.0) < np.max(np.diff(t))


def test_per_axis_versus_norm():
    t = np.arange(2000) * 1e-3
    thr = 1e-3
    acc = np.full((t.size, 3), 0.7 * thr * G0)      # each axis under, norm 0.7 sqrt(3) = 1.21 thr
    s = score_flight(t, acc, threshold_g=thr, lowpass_hz=0, noise_floor_g=0.0)
    assert s.longest_window_s == 0.0 and s.windows == ()
    for ax in "xyz":
        assert s.per_axis[ax]["longest_window_s"] == pytest.approx(t[-1] - t[0], abs=1e-12)
        assert s.per_axis[ax]["best_level_g_for_required_s"] is None   # log (2 s) shorter than 4 s
    # With one axis only, norm and that axis agree exactly.
    acc1 = np.zeros_like(acc)
    acc1[:, 1] = G0 * np.where((t > 0.5) & (t < 1.5), 1e-4, 0.2)
    s1 = score_flight(t, acc1, threshold_g=thr, lowpass_hz=0, required_s=0.5, noise_floor_g=0.0)
    assert s1.per_axis["y"]["longest_window_s"] == s1.longest_window_s
    assert s1.per_axis["y"]["best_level_g_for_required_s"] == pytest.approx(s1.best_level_g_for_required_s)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=2, max_size=60), st.integers(0, 2 ** 32 - 1))
def test_forward_max_against_brute_force(values, seed):
    x = np.array(values)
    r = np.random.default_rng(seed)
    lengths = np.array([r.integers(1, x.size - i + 1) for i in range(x.size)])
    brute = np.array([x[i:i + n].max() for i, n in enumerate(lengths)])
    np.testing.assert_array_equal(forward_max(x, lengths), brute)


@settings(max_examples=80, deadline=None)
@given(st.lists(st.floats(1e-5, 1.0), min_size=2, max_size=80), st.floats(0.05, 30.0), st.integers(0, 2 ** 32 - 1))
def test_best_level_is_dual_to_longest_window(levels, required_s, seed):
    # The longest window at threshold thr lasts >= required_s exactly when thr > B.
    lev = np.array(levels)
    t = np.cumsum(np.random.default_rng(seed).uniform(0.2, 1.8, lev.size))
    b, where = best_level_for_duration(t, lev, required_s)
    if b is None:
        assert t[-1] - t[0] < required_s
        return
    assert longest_window(t, lev, np.nextafter(b, np.inf))[0] >= required_s
    assert longest_window(t, lev, b)[0] < required_s
    assert where[1] - where[0] >= required_s


def test_find_windows_edges():
    s, e = find_windows(np.array([True, True, False, True, False, False, True]))
    np.testing.assert_array_equal(s, [0, 3, 6])
    np.testing.assert_array_equal(e, [2, 4, 6])


# --------------------------------------------------------------------------- the filter's cost

@pytest.mark.parametrize("thr", [1e-2, 1e-3])
def test_step_into_zero_g_costs_the_analytic_filter_settling(thr):
    fs = 1000.0
    t = np.arange(0, 10, 1 / fs)
    lev = np.where((t >= 2.0) & (t < 8.0), 0.0, 1.0)
    raw = score_flight(t, z_only(lev), threshold_g=thr, lowpass_hz=0, noise_floor_g=0.0)
    assert raw.longest_window_s == pytest.approx(6.0, abs=1e-9)
    s = score_flight(t, z_only(lev), threshold_g=thr, lowpass_hz=5.0, noise_floor_g=0.0)
    cost = analytic_filter_cost_s(thr, 1.0)
    # Sampled steps sit half a sample before 2.000 and 8.000 s; each edge then lands on the next
    # sample: within one sample period per edge.
    assert abs(s.longest_window_s - (6.0 - 2 * cost)) <= 2 / fs
    # Settling adds the half-amplitude sample's own half-sample offset: within two samples.
    assert abs(s.entry["settling_time_s"] - cost) <= 2 / fs
    assert abs(s.exit["settling_time_s"] - cost) <= 2 / fs
    # The numbers the report states: 5 Hz costs about 0.24 s per edge at 1e-2 g, 0.45 s at 1e-3 g.
    assert cost == pytest.approx({1e-2: 0.2416, 1e-3: 0.4494}[thr], abs=1e-3)


def test_bang_coast_bang_transients_and_hypergravity():
    # Boost 2 g, coast 0 g (5 s), brake 3 g: with logged phases.
    fs = 500.0
    t = np.arange(0, 12, 1 / fs)
    lev = np.select([t < 3, t < 8, t < 10], [2.0, 0.0, 3.0], 1.0)
    mode = np.select([t < 3, t < 8, t < 10], ["ascent", "microgravity", "braking"], "hold").astype(object)
    s = score_flight(t, z_only(lev), threshold_g=1e-3, lowpass_hz=5.0, required_s=4.0, noise_floor_g=0.0, mode=mode)
    # Zero-phase filtered step of height d: peak jerk d * h(0), h(0) = (wc/pi)(pi/2n)/sin(pi/2n)
    # (the integral of F(w) / 2 pi, Gradshteyn & Ryzhik 3.241.2), wc = 2 pi 5 Hz, n = 4.
    wc = 2 * np.pi * 5.0
    h0 = wc / (2 * 4 * np.sin(np.pi / 8))
    assert s.entry["peak_jerk_mps3"] == pytest.approx(2 * G0 * h0, rel=0.01)
    assert s.exit["peak_jerk_mps3"] == pytest.approx(3 * G0 * h0, rel=0.01)
    assert s.entry["settling_time_s"] == pytest.approx(analytic_filter_cost_s(1e-3, 2.0), abs=2 / fs)
    # Filtered steps overshoot: the zero-phase Butterworth's step overshoot is 1.0681 (analytic
    # residual minimum), so peaks read 2.136 g and 3.204 g (plus the 3 g -> 1 g step's ringing).
    assert s.hypergravity["basis"] == "logged phases"
    assert s.hypergravity["boost"]["peak_g"] == pytest.approx(2 * 1.0681, rel=0.01)
    assert 3.0 < s.hypergravity["braking"]["peak_g"] < 3.25
    assert s.mode_summary["phase_s"]["microgravity"] == pytest.approx(5.0, abs=1 / fs)
    # A perfect 5.0-s coast keeps 5 - 0.50 - 0.53 = 3.97 s under 1e-3 g after the 5 Hz filter:
    # the filter alone fails the 4-s requirement.
    expected = 5.0 - analytic_filter_cost_s(1e-3, 2.0) - analytic_filter_cost_s(1e-3, 3.0)
    assert s.longest_window_s == pytest.approx(expected, abs=2 / fs)
    assert expected < 4.0
    assert [r["passed"] for r in s.requirements] == [False, False]


def test_filter_overshoot_constant_used_above():
    tau = np.linspace(0, 1, 200001)
    assert 1 - np.min(filtfilt_butterworth_step_residual(tau, 5.0, 4)) == pytest.approx(1.0681, abs=2e-4)


# --------------------------------------------------------------------------- noise floor

def test_enbw_closed_form():
    # Gradshteyn & Ryzhik 3.241.4: integral (1+x^8)^-2 = (1 - 1/8)(pi/8)/sin(pi/8) = 0.898.
    closed = 5.0 * (1 - 1 / 8) * (np.pi / 8) / np.sin(np.pi / 8)
    assert filter_enbw_hz(5.0, 1000.0) == pytest.approx(closed, rel=2e-3)
    assert filter_enbw_hz(0, 250.0) == 125.0


def test_noise_floor_from_white_noise_matches_density_and_level(rng):
    fs, density = 250.0, 0.0039              # the reference IMU's 400 ug/sqrt(Hz)
    n = int(120 * fs)
    t = np.arange(n) / fs
    noise = rng.normal(0.0, density * np.sqrt(fs / 2), (n, 3))
    s = score_flight(t, noise, threshold_g=1e-3, lowpass_hz=5.0)   # true level: exactly 0 g
    expected = noise_floor_from_density(density, 5.0, fs)
    # 1-s stretches of 250 samples: var(diff) has relative spread sqrt(3/250) = 11 %; the 10th
    # percentile sits ~1.3 spreads low in variance: about -7 % in the floor. Allow 15 %.
    assert s.noise_floor_g == pytest.approx(expected, rel=0.15)
    # The floor is the RMS level pure noise reads: 120 s at 4.5 Hz noise bandwidth gives ~1000
    # independent values per axis, ~3 % on the RMS.
    assert np.sqrt(np.mean(s.signals.level_g ** 2)) == pytest.approx(expected, rel=0.06)
    # 1.46e-3 g for the reference IMU at 5 Hz: above the 1e-3 g requirement, so not verifiable.
    assert expected == pytest.approx(0.0039 * np.sqrt(3 * filter_enbw_hz(5.0, fs)) / G0)
    assert s.requirements[0]["passed"] is None and "NOT VERIFIABLE" in s.requirements[0]["verdict"]
    # Held for 4 s, pure noise reaches well above its RMS: the best level is never under the floor.
    assert s.best_level_g_for_required_s > s.noise_floor_g


# --------------------------------------------------------------------------- sampling and input

def test_uneven_sampling_is_resampled_to_the_same_window(rng):
    fs = 200.0
    t_u = np.arange(0, 10, 1 / fs)
    t_j = t_u + rng.uniform(-0.3, 0.3, t_u.size) / fs
    shape = lambda tt: np.where((tt >= 2.0) & (tt < 8.0), 0.0, 1.0)  # noqa: E731
    su = score_flight(t_u, z_only(shape(t_u)), lowpass_hz=5.0, noise_floor_g=0.0)
    sj = score_flight(t_j, z_only(shape(t_j)), lowpass_hz=5.0, noise_floor_g=0.0)
    assert sj.resampled and not su.resampled
    # Jitter moves each step by up to 0.3 sample, resampling by up to one more: 2 samples in all.
    assert sj.longest_window_s == pytest.approx(su.longest_window_s, abs=2 / fs)


def test_refusals():
    t = np.arange(100) * 0.01
    acc = z_only(np.zeros(100))
    with pytest.raises(ZgtoolError, match="Nyquist"):
        score_flight(t, acc, lowpass_hz=60.0)
    # A dropout no longer refuses a flight (issue 12: it splits it, see test_gaps.py); only when
    # no stretch between long gaps can hold the filter (15 samples for order 4) is it refused.
    t_gap = (np.arange(24) * 0.01) + np.where(np.arange(24) >= 12, 1.0, 0.0)
    with pytest.raises(ZgtoolError, match="no stretch between gaps"):
        score_flight(t_gap, acc[:24], lowpass_hz=5.0)
    bad = acc.copy()
    bad[7, 1] = np.nan
    with pytest.raises(ZgtoolError, match="sample 8"):
        score_flight(t, bad, lowpass_hz=0)
    with pytest.raises(ZgtoolError, match="not strictly increasing"):
        score_flight(t[::-1], acc, lowpass_hz=0)
    with pytest.raises(ZgtoolError, match="threshold_g"):
        score_flight(t, acc, threshold_g=0.0)


def test_to_dict_has_spec_keys_and_is_json(rng):
    t = np.arange(0, 8, 1e-3)
    acc = z_only(np.where((t > 1) & (t < 6.5), 0.0, 1.0)) + rng.normal(0, 1e-4, (t.size, 3))
    d = score_flight(t, acc).to_dict()
    for key in ("longest_window_s", "threshold_g", "windows", "best_level_g_for_required_s"):
        assert key in d
    assert all(len(w) == 2 and w[1] >= w[0] for w in d["windows"])
    json.dumps(d, allow_nan=False)
    df = score_flight(t, acc).to_pandas()
    assert (df["max_level_g"] < 1e-3).all() and df["duration_s"].max() == pytest.approx(d["longest_window_s"])


# --------------------------------------------------------------------------- spectra

def test_third_octave_band_rms_of_sines_and_noise(rng):
    from zgtool.report.spectra import band_rms, iss_vibratory_limit_g, third_octave_bands

    fs, n = 1000.0, 8000
    t = np.arange(n) / fs
    acc = np.zeros((n, 3))
    acc[:, 0] = 0.01 * G0 * np.sin(2 * np.pi * 10.0 * t)          # 10 Hz: a band centre
    acc[:, 1] = 0.004 * G0 * np.sin(2 * np.pi * 10 ** 1.5 * t)    # 31.6 Hz: a band centre
    b = band_rms(acc, fs)
    i10, i31 = np.argmin(abs(b.centre_hz - 10)), np.argmin(abs(b.centre_hz - 10 ** 1.5))
    # A sine of amplitude A has RMS A / sqrt(2); the Hann window's leakage (+-2 bins of 0.125 Hz)
    # stays inside bands 2.3 Hz and 7.3 Hz wide.
    assert b.rms_g["x"][i10] == pytest.approx(0.01 / np.sqrt(2), rel=1e-3)
    assert b.rms_g["y"][i31] == pytest.approx(0.004 / np.sqrt(2), rel=1e-3)
    # White noise of density d: band share d sqrt(width), summed over many bands within a few %.
    density = 1e-4                                       # g / sqrt(Hz) per axis
    w = rng.normal(0, density * np.sqrt(fs / 2), (n, 3)) * G0
    bw = band_rms(w, fs, noise_density_rss_g_rthz=density * np.sqrt(3))
    total, expect = np.sqrt(np.sum(bw.rss_g ** 2)), np.sqrt(np.sum(bw.noise_rss_g ** 2))
    assert total == pytest.approx(expect, rel=0.03)      # 8 s x 3 axes x ~400 Hz: ~0.5 % spread
    # IEC 61260-1 base-10 bands and the SSP 41000 curve at its corners.
    edges = third_octave_bands(1.0, 1.0)[0]
    assert edges == pytest.approx([10 ** -0.05, 1.0, 10 ** 0.05])
    np.testing.assert_allclose(iss_vibratory_limit_g([0.01, 0.1, 1.0, 100.0, 200.0]),
                               [1.6e-6, 1.6e-6, 16e-6, 1600e-6, 1600e-6])


def test_phase_codes_number_phases_in_order_of_first_appearance():
    # the codes pandas.factorize gives (the implementation it replaced), on runs of phases as a
    # mission logs them and on phases that come back (hold, then abort, then hold)
    import pandas as pd

    from zgtool.report.transients import phase_codes

    rng = np.random.default_rng(11)
    cases = [np.array(rng.choice(["manual", "ascent", "microgravity", "hold", ""], rng.integers(1, 80)), dtype=object)
             for _ in range(100)]
    cases.append(np.repeat(np.array(["manual", "ascent", "hold", "abort", "hold"], dtype=object), [3, 4, 5, 1, 2]))
    for mode in cases:
        codes, names = phase_codes(mode)
        expected_codes, expected_names = pd.factorize(mode, use_na_sentinel=False)
        assert np.array_equal(codes, expected_codes) and names == [str(n) for n in expected_names]
    codes, names = phase_codes(np.array([], dtype=object))
    assert codes.size == 0 and names == []
