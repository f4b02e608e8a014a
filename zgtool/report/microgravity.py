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

from dataclasses import dataclass, field

import numpy as np

from zgtool.constants import G0
from zgtool.errors import ZgtoolError
# The conditioning (gaps, resampling, the low-pass, the noise floor) is its own module; its names
# are part of this module's face.
from zgtool.report.conditioning import (DEFAULT_MAX_GAP_S, FILTER_ORDER, MAX_ACC_MPS2, MIN_LOWPASS_HZ,  # noqa: F401
                                        Conditioned, condition, filter_enbw_hz, noise_floor_from_data,
                                        noise_floor_from_density, validate_samples)
from zgtool.report.verdict import noise_allowance_g, requirement_verdict
# The window arithmetic lives in its own module; its names are part of this module's face.
from zgtool.report.windows import (best_level_for_duration, best_level_over_segments, duration_curve,  # noqa: F401
                                   find_windows, forward_max, longest_window, required_end_index,
                                   segment_end_indices)

DEFAULT_THRESHOLD_G = 1.0e-3
DEFAULT_LOWPASS_HZ = 5.0
DEFAULT_REQUIRED_S = 4.0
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
#: Above 10 g nothing is microgravity (the low-pass bound, MIN_LOWPASS_HZ, is the conditioning's).
MAX_THRESHOLD_G = 10.0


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


# --------------------------------------------------------------------------- the score

def level_g(filtered_mps2: np.ndarray) -> np.ndarray:
    """The level (g) of conditioned (N, 3) specific force: its magnitude over g0 (module doc)."""
    return np.sqrt(np.einsum("ij,ij->i", filtered_mps2, filtered_mps2)) / G0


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
    level = level_g(filt)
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
