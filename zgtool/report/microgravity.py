"""The microgravity score, defined once: how long, at what level, how clean (issue #6).

Level: |specific force| / g0 from the three accelerometer axes (SPEC section 1), after an
optional zero-phase Butterworth low-pass (order 4, run forward and backward with
``scipy.signal.sosfiltfilt``; default 5 Hz, the convention issue #6 attributes to NASA PIMS).

Window arithmetic (the contract): a window is a maximal run of samples whose level is under the
threshold; it runs from its first sample under the threshold to the first sample at or above it
(or to the last sample of the log), and its duration is the difference of those two times.

Gaps (issue 12; a step over 1.5 median intervals, ``zgtool.io.flightlog.find_gaps``): a gap
longer than ``max_gap_s`` splits the flight into segments; each is filtered on its own and a
window ends at its segment's last sample, so no window spans such a gap. Shorter gaps are bridged
(linear interpolation onto the even grid the filter needs) and each window states the time it
lacks (``windows_missing_s``). The verdicts are :mod:`zgtool.report.verdict`'s.

``best_level_g_for_required_s`` is B = min over start samples i of max(level[i .. k(i)-1]), with
k(i) the first sample at least ``required_s`` after i. It is exactly dual to the windows: the
longest window at threshold thr lasts at least ``required_s`` if and only if thr > B.

``score_flight`` is pure (arrays in, frozen result out) and O(N): the simulator's summary and
``zgtool report`` both call it with the same defaults, so they give the same numbers.
"""

from __future__ import annotations

import functools
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from zgtool.constants import G0
from zgtool.errors import ZgtoolError
from zgtool.io.flightlog import GAP_FACTOR, SampleGaps, find_gaps
from zgtool.report.verdict import noise_allowance_g, requirement_verdict
# The window arithmetic lives in its own module; its names are part of this module's face.
from zgtool.report.windows import (best_level_for_duration, best_level_over_segments, duration_curve,  # noqa: F401
                                   find_windows, forward_max, longest_window, required_end_index,
                                   segment_end_indices)

DEFAULT_THRESHOLD_G = 1.0e-3
DEFAULT_LOWPASS_HZ = 5.0
DEFAULT_REQUIRED_S = 4.0
FILTER_ORDER = 4
#: Seed: abstract says at least 4 s at 1e-3 g, the requirement list says 5 s (SPEC section 2).
SEED_REQUIREMENTS_S = (4.0, 5.0)
#: Thresholds of the duration-against-threshold curve: 1e-1 to 1e-4 g, 10 per decade (extended
#: upwards to the scored threshold when that is coarser, e.g. 0.2 g for a phone drop).
CURVE_THRESHOLDS_G = np.logspace(-1.0, -4.0, 31)


def curve_thresholds(threshold_g: float) -> np.ndarray:
    top = max(0.1, float(threshold_g))
    if top == 0.1:
        return CURVE_THRESHOLDS_G
    return np.concatenate([np.logspace(np.log10(top), -1.0, int(np.ceil(10 * np.log10(top / 0.1))) + 1)[:-1],
                           CURVE_THRESHOLDS_G])
#: Bounds on the options: above 10 g nothing is microgravity; under 0.01 Hz the order-4 filter's
#: coefficients lose their precision in float64 at kHz rates (its DC gain drifts by 1e-6 and worse).
MAX_THRESHOLD_G = 10.0
#: Shock accelerometers reach 1e5 g; a larger reading is not a measurement (and its square overflows).
MAX_ACC_MPS2 = 1.0e6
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
class Signals:
    """The conditioned arrays behind a score (for plots and in-window statistics)."""

    t_s: np.ndarray
    raw_mps2: np.ndarray        # (N, 3), on the scored time base
    filtered_mps2: np.ndarray   # (N, 3), equal to raw_mps2 when the low-pass is off
    level_g: np.ndarray         # (N,)
    segments: tuple = ()        # half-open index ranges between the gaps that split the flight


@dataclass(frozen=True, eq=False)
class MicrogravityScore:
    """Result of :func:`score_flight`; ``to_dict()`` gives the SPEC section 5 report keys."""

    threshold_g: float
    lowpass_hz: float
    required_s: float
    sample_rate_hz: float
    resampled: bool
    duration_s: float
    longest_window_s: float
    longest_window: tuple[float, float] | None
    windows: tuple[tuple[float, float], ...]
    total_under_threshold_s: float
    best_level_g_for_required_s: float | None
    best_level_window: tuple[float, float] | None
    noise_floor_g: float
    noise_floor_source: str
    filter_enbw_hz: float
    curve_thresholds_g: tuple[float, ...]
    curve_longest_s: tuple[float, ...]
    per_axis: dict
    inside: dict | None
    entry: dict | None
    exit: dict | None
    hypergravity: dict
    mode_summary: dict | None
    requirements: tuple[dict, ...]
    gaps: dict
    windows_missing_s: tuple[float, ...]
    signals: Signals = field(repr=False)

    @property
    def best_level_claim(self) -> str:
        return claim_level(self.best_level_g_for_required_s, self.noise_floor_g)

    @property
    def verdict(self) -> dict:
        """The verdict on ``required_s`` (the scored requirement)."""
        return next(r for r in self.requirements if r["required_s"] == self.required_s)

    def longest_window_missing_s(self) -> float | None:
        if self.longest_window is None:
            return None
        return self.windows_missing_s[self.windows.index(self.longest_window)]

    def to_dict(self) -> dict:
        def pair(p):
            return None if p is None else [float(p[0]), float(p[1])]

        return {
            "longest_window_s": self.longest_window_s,
            "threshold_g": self.threshold_g,
            "windows": [pair(w) for w in self.windows],
            "best_level_g_for_required_s": self.best_level_g_for_required_s,
            "required_s": self.required_s,
            "lowpass_hz": self.lowpass_hz,
            "filter": {"kind": "butterworth, zero-phase (sosfiltfilt)", "order": FILTER_ORDER,
                       "noise_bandwidth_hz": self.filter_enbw_hz},
            "sample_rate_hz": self.sample_rate_hz,
            "resampled": self.resampled,
            "duration_s": self.duration_s,
            "longest_window": pair(self.longest_window),
            "n_windows": len(self.windows),
            "total_under_threshold_s": self.total_under_threshold_s,
            "best_level_window": pair(self.best_level_window),
            "best_level_claim": self.best_level_claim,
            "noise_floor_g": self.noise_floor_g,
            "noise_floor_source": self.noise_floor_source,
            "duration_vs_threshold": {"threshold_g": list(self.curve_thresholds_g),
                                      "longest_window_s": list(self.curve_longest_s)},
            "per_axis": self.per_axis,
            "longest_window_stats": self.inside,
            "entry_transient": self.entry,
            "exit_transient": self.exit,
            "hypergravity": self.hypergravity,
            "mode": self.mode_summary,
            "requirements": list(self.requirements),
            "verdict": {True: "PASS", False: "FAIL", None: "NOT VERIFIABLE"}[self.verdict["passed"]],
            "verdict_reason": self.verdict["verdict"],
            "gaps": self.gaps["gaps"],
            "gap_summary": {k: v for k, v in self.gaps.items() if k != "gaps"},
            "windows_missing_s": list(self.windows_missing_s),
            "longest_window_missing_s": self.longest_window_missing_s(),
        }

    def to_pandas(self):
        """One row per window: start, end, duration, and the largest and mean level inside it."""
        import pandas as pd

        t, lev = self.signals.t_s, self.signals.level_g
        starts, ends = find_windows(lev < self.threshold_g, self.signals.segments or None)
        # Samples inside a window: start .. end-1, plus the end sample when the run reaches the
        # last sample of the log (it is then under the threshold too).
        stops = np.where(lev[ends] < self.threshold_g, ends + 1, ends)
        # reduceat runs each slice up to the next start; masking the samples at or above the
        # threshold keeps each maximum inside its own run.
        masked = np.where(lev < self.threshold_g, lev, -np.inf)
        peak = np.maximum.reduceat(masked, starts) if starts.size else np.array([])
        csum = np.concatenate([[0.0], np.cumsum(lev)])
        mean = (csum[stops] - csum[starts]) / np.maximum(stops - starts, 1)
        return pd.DataFrame({"start_s": t[starts], "end_s": t[ends], "duration_s": t[ends] - t[starts],
                             "max_level_g": peak, "mean_level_g": mean,
                             "missing_s": np.asarray(self.windows_missing_s, dtype=float)})


def claim_level(level_g: float | None, floor_g: float) -> str:
    """Words for a level: never claim one under the sensor noise floor."""
    if level_g is None:
        return "no window of the required duration (log too short)"
    if level_g < floor_g:
        return f"below noise floor {floor_g:.2g} g"
    return f"{level_g:.3g} g"


# --------------------------------------------------------------------------- conditioning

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


# --------------------------------------------------------------------------- the score

def score_flight(t_s, acc_xyz_mps2, threshold_g: float = DEFAULT_THRESHOLD_G,
                 lowpass_hz: float = DEFAULT_LOWPASS_HZ, required_s: float = DEFAULT_REQUIRED_S,
                 noise_floor_g: float | None = None, mode=None, *,
                 requirements_s=SEED_REQUIREMENTS_S, curve_thresholds_g=None,
                 max_gap_s: float = DEFAULT_MAX_GAP_S, unverifiable: str | None = None) -> MicrogravityScore:
    """Score a flight from its time base (s) and (N, 3) specific force (m/s^2).

    ``noise_floor_g`` None: estimated from the log's quiet stretches (:func:`noise_floor_from_data`).
    ``mode`` (optional, SPEC 4.1 phase names per sample) labels boost and braking. Pass/fail is
    given for ``required_s`` and for the seed's 4 s and 5 s (``requirements_s``). Gaps longer than
    ``max_gap_s`` split the flight (no window spans them); ``unverifiable`` (why the sensor cannot
    be trusted) makes every verdict NOT VERIFIABLE.
    """
    from zgtool.report import transients as tr

    for name, value in (("threshold_g", threshold_g), ("required_s", required_s)):
        if not (value > 0 and np.isfinite(value)):
            raise ZgtoolError(f"{name}: {value} must be a positive finite number")
    if threshold_g > MAX_THRESHOLD_G:
        raise ZgtoolError(f"threshold_g: {threshold_g} g is over {MAX_THRESHOLD_G:g} g, no microgravity threshold")
    lowpass_hz = float(lowpass_hz or 0.0)
    if not np.isfinite(lowpass_hz) or 0 < lowpass_hz < MIN_LOWPASS_HZ:
        raise ZgtoolError(f"lowpass_hz: {lowpass_hz} must be 0 (no filter) or a cutoff of at least "
                          f"{MIN_LOWPASS_HZ:g} Hz")
    curve_thresholds_g = curve_thresholds(threshold_g) if curve_thresholds_g is None else curve_thresholds_g
    t0, acc0 = np.asarray(t_s, dtype=float), np.asarray(acc_xyz_mps2, dtype=float)
    cond = condition(t0, acc0, lowpass_hz, max_gap_s)
    t, raw, filt, segs = cond.t_s, cond.raw_mps2, cond.filtered_mps2, cond.segments
    level = np.sqrt(np.einsum("ij,ij->i", filt, filt)) / G0
    longest, lw, starts, ends = longest_window(t, level, threshold_g, segs)
    k_req = segment_end_indices(t, required_s, segs)
    best, bw = best_level_over_segments(t, level, required_s, segs, k_req)
    enbw = filter_enbw_hz(lowpass_hz, cond.fs_hz)
    if noise_floor_g is None:
        floor, floor_src = noise_floor_from_data(t0, acc0, lowpass_hz)
    else:
        floor, floor_src = float(noise_floor_g), "given"
    phases = _phases_on(t0, t, mode)
    win_idx = None
    if lw is not None:
        j = int(np.argmax(t[ends] - t[starts]))
        win_idx = (int(starts[j]), int(ends[j]))
    inside, entry, exit_ = _window_details(t, raw, filt, level, threshold_g, win_idx, bool(lowpass_hz), segs)
    durations = sorted({float(required_s), *map(float, requirements_s)})
    reqs = _requirements(t, level, segs, threshold_g, floor, enbw, durations, longest, unverifiable,
                         {float(required_s): best})
    return MicrogravityScore(
        threshold_g=float(threshold_g), lowpass_hz=lowpass_hz, required_s=float(required_s),
        sample_rate_hz=float(cond.fs_hz), resampled=cond.resampled, duration_s=float(t[-1] - t[0]),
        longest_window_s=longest, longest_window=lw,
        windows=tuple(zip(t[starts].tolist(), t[ends].tolist())),
        total_under_threshold_s=float(np.sum(t[ends] - t[starts])),
        best_level_g_for_required_s=best, best_level_window=bw,
        noise_floor_g=floor, noise_floor_source=floor_src, filter_enbw_hz=enbw,
        curve_thresholds_g=tuple(float(x) for x in curve_thresholds_g),
        curve_longest_s=duration_curve(t, level, curve_thresholds_g, segs),
        per_axis=_per_axis(t, filt, threshold_g, required_s, segs, k_req), inside=inside, entry=entry, exit=exit_,
        hypergravity=tr.hypergravity(t, level, win_idx, phases),
        mode_summary=tr.mode_summary(t, level, phases, threshold_g), requirements=reqs,
        gaps=_gap_report(cond), windows_missing_s=_missing_in_windows(t[starts], t[ends], cond),
        signals=Signals(t, raw, filt, level, segs))


def _phases_on(t0: np.ndarray, t: np.ndarray, mode):
    """The logged phases on the scored time base (zero-order hold when it was resampled or cut),
    as ``transients.phase_codes``: a code per sample and the phase names."""
    from zgtool.report.transients import phase_codes

    if mode is None:
        return None
    mode = np.asarray(mode, dtype=object)
    if mode.shape != t0.shape:
        raise ZgtoolError(f"mode: {mode.size} phases for {t0.size} samples")
    codes, names = phase_codes(mode)
    if t.shape == t0.shape and np.array_equal(t, t0):
        return codes, names
    return codes[np.clip(np.searchsorted(t0, t, side="right") - 1, 0, t0.size - 1)], names


def _requirements(t, level, segs, threshold_g, floor, enbw, durations, longest, unverifiable, known) -> tuple:
    """One verdict per required duration; the best level held is computed per duration."""
    out = []
    longest_segment_s = max(float(t[b - 1] - t[a]) for a, b in segs)
    for r in durations:
        best = known[r] if r in known else best_level_over_segments(t, level, r, segs)[0]
        out.append(requirement_verdict(r, longest, threshold_g, floor, longest_segment_s, best_level_g=best,
                                       allowance_g=noise_allowance_g(floor, enbw, r), unverifiable=unverifiable))
    return tuple(out)


def _gap_report(cond: Conditioned) -> dict:
    """The input's sample gaps, which of them split the flight, and what could not be scored."""
    g = cond.gaps
    split = cond.split_gaps
    return {"gaps": g.to_list(), "count": g.count, "longest_s": g.longest_s(),
            "missing_s": float(np.sum(g.missing_s)), "median_step_s": g.step_s, "max_gap_s": cond.max_gap_s,
            "split_at": [[float(g.start_s[i]), float(g.end_s[i])] for i in split],
            "segments": len(cond.segments), "unscored": [list(u) for u in cond.unscored]}


def _missing_in_windows(w0: np.ndarray, w1: np.ndarray, cond: Conditioned) -> tuple[float, ...]:
    """Time missing inside each window: the bridged gaps' overlap with it, less one median step."""
    g = cond.gaps
    short = np.setdiff1d(np.arange(g.count), cond.split_gaps)
    g0, g1, step = g.start_s[short], g.end_s[short], g.step_s
    if g0.size == 0:
        return tuple(0.0 for _ in w0)
    out = []
    for a, b in zip(w0, w1):
        i, j = int(np.searchsorted(g1, a, side="right")), int(np.searchsorted(g0, b, side="left"))
        overlap = np.minimum(g1[i:j], b) - np.maximum(g0[i:j], a)
        out.append(float(np.sum(np.maximum(overlap - step, 0.0))))
    return tuple(out)


def _per_axis(t, filt, threshold_g, required_s, segs, k_req) -> dict:
    """Each axis alone: |f_i| / g0 scored like the level."""
    out = {}
    for i, ax in enumerate(("x", "y", "z")):
        lev_i = np.abs(filt[:, i]) / G0
        d_i, w_i, _, _ = longest_window(t, lev_i, threshold_g, segs)
        b_i, _ = best_level_over_segments(t, lev_i, required_s, segs, k_req)
        out[ax] = {"longest_window_s": d_i, "longest_window": None if w_i is None else list(w_i),
                   "best_level_g_for_required_s": b_i}
    return out


def _window_details(t, raw, filt, level, threshold_g, win_idx, filtered: bool, segs):
    """In-window statistics and the entry and exit transients of the longest window."""
    from zgtool.report import transients as tr

    if win_idx is None:
        return None, None, None
    a, b = next((a, b) for a, b in segs if a <= win_idx[0] < b)
    sl = tr.window_slice(level, threshold_g, *win_idx)
    return (tr.window_statistics(raw, filt, level, sl, filtered=filtered),
            tr.transition(t, level, filt, threshold_g, win_idx[0], "entry", bounds=(a, b - 1)),
            tr.transition(t, level, filt, threshold_g, win_idx[1], "exit", bounds=(a, b - 1)))
