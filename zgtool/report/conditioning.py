"""Conditioning of a flight's accelerometer for the microgravity score: validation, splitting at
long gaps, resampling onto an even grid, the zero-phase Butterworth low-pass (order 4, run
forward and backward with ``scipy.signal.sosfiltfilt``), its noise bandwidth, and the noise floor
a sensor's white noise sets in the scored band. :mod:`zgtool.report.microgravity` scores the
conditioned level; this module is its input stage (the definitions are that module's docstring).
"""

from __future__ import annotations

import functools
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from zgtool.constants import G0
from zgtool.errors import ZgtoolError
from zgtool.io.flightlog import GAP_FACTOR, SampleGaps, find_gaps

FILTER_ORDER = 4
#: Shock accelerometers reach 1e5 g; a larger reading is not a measurement (and its square overflows).
MAX_ACC_MPS2 = 1.0e6
#: Under 0.01 Hz the order-4 filter's coefficients lose their precision in float64 at kHz rates
#: (its DC gain drifts by 1e-6 and worse).
MIN_LOWPASS_HZ = 0.01
#: Time steps within this relative spread of the median are filtered as they are (the filter's
#: frequency axis is then off by at most this fraction); wider spreads are resampled.
JITTER_TOLERANCE = 0.02
#: Gaps longer than this split a flight: no window spans them and the filter does not run across
#: them; shorter gaps are bridged (issue 12). The glider dropout that hid in a 5.2-s window: 0.56 s.
DEFAULT_MAX_GAP_S = 0.25
#: Length of a stretch for the quiet-stretch noise estimate, and its percentile over stretches.
NOISE_STRETCH_S = 1.0
NOISE_PERCENTILE = 10.0
_THREADED_FILTER_SAMPLES = 1 << 17        # from this many samples the axes filter in threads


@dataclass(frozen=True, eq=False)
class Conditioned:
    """A log made ready to score: gap-free segments, each on its own (resampled) time base.

    ``segments`` are half-open index ranges into the concatenated arrays; a window never crosses
    from one segment into the next. ``unscored`` are stretches between long gaps too short for
    the low-pass (their samples are left out). ``gaps`` are the input's sample gaps.
    """

    t_s: np.ndarray
    raw_mps2: np.ndarray
    filtered_mps2: np.ndarray
    resampled: bool
    fs_hz: float
    segments: tuple[tuple[int, int], ...]
    gaps: SampleGaps
    max_gap_s: float
    unscored: tuple[tuple[float, float], ...]

    @property
    def split_gaps(self) -> np.ndarray:
        """Indices (into ``gaps``) of the gaps longer than ``max_gap_s``: where segments split."""
        return np.flatnonzero(self.gaps.end_s - self.gaps.start_s > self.max_gap_s)


def validate_samples(t: np.ndarray, acc: np.ndarray, max_abs: float | None = None) -> None:
    """Refuse what cannot be scored: shapes, fewer than two samples, non-finite values, readings
    over ``max_abs`` (default MAX_ACC_MPS2), time not strictly increasing."""
    max_abs = MAX_ACC_MPS2 if max_abs is None else max_abs
    if t.ndim != 1 or acc.shape != (t.size, 3):
        raise ZgtoolError(f"accelerations: need an (N, 3) array for N={t.size} times, got {acc.shape}")
    if t.size < 2:
        raise ZgtoolError("t_s: need at least two samples to score a flight")
    if not np.all(np.isfinite(t)):
        raise ZgtoolError(f"t_s: sample {int(np.flatnonzero(~np.isfinite(t))[0]) + 1}: not a finite number")
    if not np.all(np.isfinite(acc)):
        row = int(np.flatnonzero(~np.all(np.isfinite(acc), axis=1))[0])
        raise ZgtoolError(f"acc: sample {row + 1}: not a finite number")
    big = np.abs(acc) > max_abs
    if big.any():
        row, col = (int(i[0]) for i in np.nonzero(big))
        raise ZgtoolError(f"acc: sample {row + 1}: {acc[row, col]:.3g} m/s^2 on axis {'xyz'[col]} is beyond "
                          f"any accelerometer's range ({max_abs:g} m/s^2)")
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise ZgtoolError(f"t_s: sample {int(np.flatnonzero(dt <= 0)[0]) + 2}: time is not strictly increasing")


def _filter_segment(t, acc, step, sos):
    """One gap-free stretch: resampled onto an even grid when its steps spread (short gaps are
    then bridged by linear interpolation), and low-passed. None when too short to filter."""
    dt = np.diff(t)
    resampled = bool(dt.size and np.max(np.abs(dt / step - 1.0)) > JITTER_TOLERANCE)
    if resampled:
        n = int(np.floor((t[-1] - t[0]) / step + 1e-9)) + 1
        if n > 2 * t.size + 1000:   # mostly invented: the bridged gaps outweigh the data
            raise ZgtoolError(f"t_s: bridging the gaps between t={t[0]:.6g} and {t[-1]:.6g} s would interpolate "
                              f"{n - t.size} samples among {t.size} read; give a smaller --max-gap-s")
        grid = t[0] + step * np.arange(n)
        acc = np.column_stack([np.interp(grid, t, acc[:, i]) for i in range(3)])
        t = grid
    if t.size <= 3 * (2 * len(sos) + 1):
        return None
    from scipy import signal     # scipy.signal takes 0.7 s to import: only a filtered score pays it

    # Contiguous rows filter faster than axis 0 of (N, 3); a long log's axes in three threads
    # (scipy's loop releases the GIL: 0.7 s against 1.25 s for 3.6 M samples, 2 cores; same bits).
    rows = np.ascontiguousarray(acc.T)
    if t.size < _THREADED_FILTER_SAMPLES:
        return t, acc, signal.sosfiltfilt(sos, rows, axis=-1).T, resampled
    with ThreadPoolExecutor(max_workers=3) as pool:
        return t, acc, np.array(list(pool.map(lambda row: signal.sosfiltfilt(sos, row), rows))).T, resampled


def condition(t_s, acc_xyz_mps2, lowpass_hz: float, max_gap_s: float = DEFAULT_MAX_GAP_S) -> Conditioned:
    """Validate, split at gaps longer than ``max_gap_s``, resample and low-pass each segment."""
    t = np.asarray(t_s, dtype=float)
    acc = np.asarray(acc_xyz_mps2, dtype=float)
    validate_samples(t, acc)
    if not max_gap_s > 0 or not np.isfinite(max_gap_s):
        raise ZgtoolError(f"max_gap_s: {max_gap_s} must be a positive number of seconds")
    gaps = find_gaps(t)
    step = gaps.step_s
    fs = 1.0 / step
    cuts = gaps.index[gaps.end_s - gaps.start_s > max_gap_s] + 1
    bounds = list(zip([0, *cuts.tolist()], [*cuts.tolist(), t.size]))
    if not lowpass_hz:
        return Conditioned(t, acc, acc, False, fs, tuple(bounds), gaps, float(max_gap_s), ())
    if lowpass_hz < 0 or lowpass_hz >= fs / 2:
        raise ZgtoolError(f"lowpass_hz: {lowpass_hz} Hz must be positive and under the Nyquist "
                          f"frequency {fs / 2:.4g} Hz (0 disables the filter)")
    sos = _lowpass_sos(float(lowpass_hz), float(fs))
    parts, unscored = [], []
    for a, b in bounds:
        seg = _filter_segment(t[a:b], acc[a:b], step, sos)
        if seg is None:
            unscored.append((float(t[a]), float(t[b - 1])))
        else:
            parts.append(seg)
    if not parts and len(bounds) == 1:
        raise ZgtoolError(f"t_s: {t.size} samples are too few for the {lowpass_hz} Hz low-pass")
    if not parts:
        raise ZgtoolError(f"t_s: no stretch between gaps longer than {max_gap_s:g} s has enough samples "
                          f"for the {lowpass_hz} Hz low-pass (more than {3 * (2 * len(sos) + 1)} needed)")
    if len(parts) == 1:
        t_out, raw, filt, res = parts[0]
        segs = ((0, t_out.size),)
    else:
        t_out, raw, filt = (np.concatenate([p[k] for p in parts]) for k in range(3))
        ends = np.cumsum([p[0].size for p in parts])
        segs = tuple(zip([0, *ends[:-1].tolist()], ends.tolist()))
        res = any(p[3] for p in parts)
    return Conditioned(t_out, raw, filt, bool(res), fs, segs, gaps, float(max_gap_s), tuple(unscored))


def _lowpass_sos(lowpass_hz: float, fs_hz: float) -> np.ndarray:
    """The Butterworth low-pass of the score (second-order sections), designed once per cutoff
    and rate (a Monte Carlo conditions hundreds of flights at one rate); a copy, as scipy's
    filter wants a writable array."""
    return _butter_sos(lowpass_hz, fs_hz).copy()


@functools.lru_cache(maxsize=64)
def _butter_sos(lowpass_hz: float, fs_hz: float) -> np.ndarray:
    from scipy import signal

    return signal.butter(FILTER_ORDER, lowpass_hz, fs=fs_hz, output="sos")


@functools.lru_cache(maxsize=64)
def filter_enbw_hz(lowpass_hz: float, fs_hz: float) -> float:
    """Equivalent noise bandwidth of the zero-phase filter, integral of |H|^4 over 0..fs/2.

    sosfiltfilt applies H twice, so the noise power gain is |H|^4. For an order-n Butterworth
    with fc << fs this is fc (1 - 1/(2n)) (pi/(2n)) / sin(pi/(2n)) (Gradshteyn & Ryzhik 3.241.4:
    integral_0^inf (1+x^m)^-2 dx = (1-1/m) (pi/m)/sin(pi/m) with m = 2n); 0.898 fc for n = 4.
    A pure function of two floats, cached: a Monte Carlo scores hundreds of flights at one rate.
    """
    if not lowpass_hz:
        return fs_hz / 2.0
    from scipy import signal

    sos = _lowpass_sos(float(lowpass_hz), float(fs_hz))
    f, h = signal.sosfreqz(sos, worN=1 << 15, fs=fs_hz)
    return float(np.trapezoid(np.abs(h) ** 4, f))


def noise_floor_from_density(density_mps2_rthz: float, lowpass_hz: float, fs_hz: float) -> float:
    """Level that white sensor noise alone produces: RMS of the 3-axis noise vector, in g.

    sigma per axis = density * sqrt(ENBW); |n| for three independent axes has RMS sqrt(3) sigma.
    """
    return float(density_mps2_rthz * np.sqrt(3.0 * filter_enbw_hz(lowpass_hz, fs_hz)) / G0)


def noise_floor_from_data(t_s: np.ndarray, raw_mps2: np.ndarray, lowpass_hz: float) -> tuple[float, str]:
    """Noise floor from the quiet stretches of the log itself.

    White noise of variance s^2 per sample gives first differences of variance 2 s^2, while slow
    motion barely changes them; so var(diff)/2 per axis over 1-s stretches, summed over the axes,
    estimates the sensor's white-noise power (Allan 1966 two-sample variance at one sample).
    The 10th percentile over stretches picks a quiet one (on the ground, before launch) without
    trusting a single unusually flat stretch. Converted to a density at the log's rate and taken
    over the filter's noise bandwidth like :func:`noise_floor_from_density`.
    """
    fs = 1.0 / float(np.median(np.diff(t_s)))
    n = raw_mps2.shape[0]
    if n < 8:
        raise ZgtoolError("acc: too few samples to estimate the noise floor")
    n_per = max(64, int(round(NOISE_STRETCH_S * fs)))
    n_str = (n - 1) // n_per
    if n_str == 0:
        n_str, n_per = 1, n - 1
    d = np.diff(raw_mps2[: n_str * n_per + 1], axis=0).reshape(n_str, n_per, 3)
    var_total = (d.var(axis=1) / 2.0).sum(axis=1)
    # A difference across a sample gap is not the noise's: stretches holding one are left out
    # (unless every stretch does).
    dt = np.diff(t_s[: n_str * n_per + 1]).reshape(n_str, n_per)
    clean = np.flatnonzero(~np.any(dt > GAP_FACTOR / fs, axis=1))
    cand = clean if clean.size else np.arange(n_str)
    k = int(cand[np.argsort(var_total[cand])[int(np.floor(NOISE_PERCENTILE / 100.0 * (cand.size - 1)))]])
    density2 = var_total[k] / (fs / 2.0)
    floor = float(np.sqrt(density2 * filter_enbw_hz(lowpass_hz, fs)) / G0)
    t0 = float(t_s[min(k * n_per, t_s.size - 1)])
    return floor, f"quiet stretch of the log at t={t0:.3g} s"
