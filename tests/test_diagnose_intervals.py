"""Parameter intervals that allow for correlated misfit (zgtool.diagnosis.intervals) and the
masked low-pass that keeps left-out samples out of the filter (zgtool.diagnosis.lowpass)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from zgtool.diagnosis.intervals import andrews_bandwidth, hac_meat, parameter_variance
from zgtool.diagnosis.lowpass import MIN_FILTER_SUPPORT, masked_lowpass
from zgtool.diagnosis.select import Z95


def ar1(rng, n: int, rho: float) -> np.ndarray:
    """Unit-variance AR(1) series."""
    e = rng.standard_normal(n) * np.sqrt(1.0 - rho * rho)
    return signal.lfilter([1.0], [1.0, -rho], e)


def test_newey_west_variance_of_a_correlated_sum(rng):
    """var(sum x) of a unit-variance AR(1) series is n (1 + rho) / (1 - rho) (Wilks, Statistical
    Methods in the Atmospheric Sciences, 3rd ed., eq. 5.12); Newey-West with Andrews' bandwidth
    recovers it to 15 % on average over 20 series of 4000 (its Bartlett bias at this bandwidth is
    about -2 rho / ((1 - rho^2) L) = -9 %), where the white-noise sum of squares is 9x too small."""
    n, rho = 4000, 0.8
    ratios, white = [], []
    for _ in range(20):
        g = ar1(rng, n, rho)[:, None]
        s = hac_meat(g - g.mean(), andrews_bandwidth(g))
        ratios.append(float(s[0, 0]) / (n * (1 + rho) / (1 - rho)))
        white.append(float(g[:, 0] @ g[:, 0]) / (n * (1 + rho) / (1 - rho)))
    assert np.mean(ratios) == pytest.approx(1.0, abs=0.15)
    assert np.mean(white) < 0.15


def test_andrews_bandwidth_grows_with_correlation(rng):
    """alpha(1) = 4 rho^2 / ((1 - rho)^2 (1 + rho)^2) for one AR(1) column, bandwidth
    1.1447 (alpha n)^(1/3): ~49 lags at rho 0.8, n 4000; a few for white noise."""
    n = 4000
    lags = [andrews_bandwidth(ar1(rng, n, rho)[:, None]) for rho in (0.0, 0.5, 0.8)]
    assert lags[0] <= 3 and lags[0] < lags[1] < lags[2]
    assert lags[2] == pytest.approx(1.1447 * (4 * 0.64 / (0.04 * 3.24) * n) ** (1 / 3), rel=0.15)


def test_interval_covers_a_slope_fitted_through_correlated_misfit(rng):
    """A slope fitted by least squares through residuals correlated over ~10 samples (rho 0.8: a
    model-form error, not white noise): the Fisher interval of the white-noise model covers the
    truth in about half of 300 trials; the intervals diagnose states (larger of Fisher and the
    fixed-b sandwich) in 85-99 % (95 % nominal; binomial sd 1.3 %, and the HAC estimate's known
    small-sample shortfall at this persistence, 5-8 % in simulation studies such as Kiefer &
    Vogelsang 2005)."""
    n, rho, trials = 300, 0.8, 300
    x = np.sin(np.linspace(0.0, 3.0 * np.pi, n))[:, None]
    fisher_in = stated_in = 0
    for _ in range(trials):
        y = 2.0 * x[:, 0] + ar1(rng, n, rho)
        a = float(x[:, 0] @ y / (x[:, 0] @ x[:, 0]))
        r = y - a * x[:, 0]
        var_fisher = 1.0 / float(x[:, 0] @ x[:, 0])
        var = parameter_variance(x, r, n, 0, 1.0, max(1.0, float(r @ r) / (n - 1)), None)[0]
        fisher_in += abs(a - 2.0) <= Z95 * np.sqrt(var_fisher)
        stated_in += abs(a - 2.0) <= Z95 * np.sqrt(var)
    assert fisher_in / trials < 0.6
    assert 0.85 <= stated_in / trials <= 0.99


def test_thrust_curve_uncertainty_adds_variance():
    """The propagated curve term: a residual change B per bump coefficient adds (J^T J)^-1 J^T B
    squared to the variance, here 1 / (J^T J) for B = J."""
    j = np.linspace(-1.0, 1.0, 50)[:, None]
    r = np.zeros(50)
    base = parameter_variance(j, r, 50, 0, 1.0, 1.0, None)[0]
    with_curve = parameter_variance(j, r, 50, 0, 1.0, 1.0, j.copy())[0]
    assert with_curve == pytest.approx(base + 1.0, rel=1e-9)


def test_masked_lowpass_ignores_left_out_samples(rng):
    """Normalized convolution: the output at every kept sample is the same whatever the left-out
    samples hold (a contact load of 1e6 does not leak into the lift-off); a constant stays exactly
    constant where the filter's support is enough; far (> 3 periods) from a left-out stretch it is
    the plain zero-phase filter."""
    fs = 250.0
    sos = signal.butter(4, 2.0, fs=fs, output="sos")
    n = 5000
    keep = np.ones(n)
    keep[1000:1300] = 0.0
    support = masked_lowpass(sos, keep, keep, 1.0)
    x = np.sin(np.arange(n) / fs) + 0.1 * rng.standard_normal(n)
    spiked = x.copy()
    spiked[1000:1300] = 1e6
    used = (keep > 0.5) & (support >= MIN_FILTER_SUPPORT)
    a, b = masked_lowpass(sos, x, keep, support), masked_lowpass(sos, spiked, keep, support)
    assert np.max(np.abs(a - b)[used]) < 1e-6
    assert np.max(np.abs(masked_lowpass(sos, np.full(n, 3.0), keep, support) - 3.0)[used]) < 1e-9
    far = np.zeros(n, dtype=bool)
    far[1300 + 375:n - 375] = True
    assert np.max(np.abs(a - signal.sosfiltfilt(sos, x))[far]) < 1e-3
