"""What happens inside and around a microgravity window: in-window statistics, the entry and
exit transients (settling time, peak jerk), the hypergravity of boost and braking, and a
summary of the logged flight phases. All inputs are the arrays of a scored flight.
"""

from __future__ import annotations

import numpy as np

from zgtool.constants import G0

AXES = ("x", "y", "z")
#: How far before a window's start (after its end) the entry (exit) transient is looked for.
TRANSIENT_LOOK_S = 1.0


def window_slice(level_g: np.ndarray, threshold_g: float, i0: int, i1: int) -> slice:
    """Samples inside a window [i0, i1]: i0 .. i1-1, plus i1 when it is still under the
    threshold (a window that runs to the last sample of the log)."""
    return slice(i0, i1 + 1 if level_g[i1] < threshold_g else i1)


def window_statistics(raw_mps2: np.ndarray, filtered_mps2: np.ndarray, level_g: np.ndarray,
                      sl: slice, filtered: bool) -> dict:
    """Per-axis mean, RMS and peak of the (low-passed) specific force inside a window, in g,
    the level's mean/RMS/peak, and the vibratory RMS above the low-pass (raw minus filtered)."""
    f = filtered_mps2[sl] / G0
    lev = level_g[sl]
    out = {"n_samples": int(lev.size)}
    for i, ax in enumerate(AXES):
        out[ax] = {"mean_g": float(f[:, i].mean()), "rms_g": float(np.sqrt(np.mean(f[:, i] ** 2))),
                   "peak_g": float(np.max(np.abs(f[:, i])))}
    out["level"] = {"mean_g": float(lev.mean()), "rms_g": float(np.sqrt(np.mean(lev ** 2))),
                    "peak_g": float(lev.max())}
    if filtered:
        vib = (raw_mps2[sl] - filtered_mps2[sl]) / G0
        per = np.sqrt(np.mean(vib ** 2, axis=0))
        out["vibratory_rms_g"] = {**{ax: float(per[i]) for i, ax in enumerate(AXES)},
                                  "rss": float(np.sqrt(np.sum(per ** 2)))}
    else:
        out["vibratory_rms_g"] = None
    return out


def _jerk(t_s: np.ndarray, filtered_mps2: np.ndarray, lo: int, hi: int) -> float | None:
    """Largest |d(specific force)/dt| (m/s^3) between samples lo and hi, by first differences."""
    if hi - lo < 1:
        return None
    d = np.diff(filtered_mps2[lo:hi + 1], axis=0) / np.diff(t_s[lo:hi + 1])[:, None]
    return float(np.max(np.sqrt(np.einsum("ij,ij->i", d, d))))


def transition(t_s: np.ndarray, level_g: np.ndarray, filtered_mps2: np.ndarray, threshold_g: float,
               edge: int, side: str, bounds: tuple[int, int] | None = None) -> dict | None:
    """Entry (side='entry', edge = window's first sample) or exit (side='exit', edge = window's
    end sample) transient.

    Settling time follows the usual step-response definition (Ogata, Modern Control Engineering,
    5th ed., section 5-3): from the step's half-amplitude crossing to entering (entry) or leaving
    (exit) the band under the threshold. The step is taken from the level TRANSIENT_LOOK_S before
    the entry (after the exit) to zero; for a zero-phase filter the half-amplitude point of a
    filtered step is the step's own time, so on a clean step this is the window length the
    filter costs. None when the reference level is not above the threshold (no step there).
    ``bounds`` (first, last sample of the gap-free segment holding the window; default the whole
    log): the transient is looked for inside it, never across a gap.
    """
    first, last = (0, t_s.size - 1) if bounds is None else bounds
    if side == "entry":
        if edge == first:
            return None
        lo = max(first, int(np.searchsorted(t_s, t_s[edge] - TRANSIENT_LOOK_S, side="left")))
        hi = edge
        ref = float(level_g[lo])
    else:
        if edge >= last and level_g[edge] < threshold_g:
            return None
        lo = edge
        hi = min(last, int(np.searchsorted(t_s, t_s[edge] + TRANSIENT_LOOK_S, side="right")) - 1)
        ref = float(level_g[hi])
    seg = level_g[lo:hi + 1]
    out = {"step_g": ref, "peak_g": float(seg.max()), "settling_time_s": None, "half_amplitude_t_s": None,
           "peak_jerk_mps3": _jerk(t_s, filtered_mps2, lo, hi),
           "interval_s": [float(t_s[lo]), float(t_s[hi])]}
    if ref <= threshold_g:
        return out
    above = np.flatnonzero(seg >= 0.5 * ref)
    if side == "entry":
        t_half = float(t_s[lo + above[-1]])
        out["settling_time_s"] = float(t_s[edge] - t_half)
    else:
        t_half = float(t_s[lo + above[0]])
        out["settling_time_s"] = float(t_half - t_s[edge])
    out["half_amplitude_t_s"] = t_half
    return out


def _peak(t_s, level_g, mask) -> dict | None:
    if not np.any(mask):
        return None
    idx = np.flatnonzero(mask)
    j = int(idx[np.argmax(level_g[idx])])
    return {"peak_g": float(level_g[j]), "t_s": float(t_s[j])}


def phase_codes(mode: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """Each sample's phase as a code into the phase names, in order of first appearance: one
    comparison of each sample with the one before (phases come in runs), then a name per run,
    instead of a comparison of every sample per phase (and without importing pandas)."""
    mode = np.asarray(mode, dtype=object)
    if mode.size == 0:
        return np.zeros(0, dtype=np.intp), []
    starts = np.flatnonzero(np.r_[True, mode[1:] != mode[:-1]])
    run_names = [str(m) for m in mode[starts]]
    names = list(dict.fromkeys(run_names))
    index = {n: i for i, n in enumerate(names)}
    run_codes = np.array([index[n] for n in run_names], dtype=np.intp)
    return np.repeat(run_codes, np.diff(np.r_[starts, mode.size])), names


def _phase_mask(codes: np.ndarray, names: list[str], phase: str) -> np.ndarray:
    return codes == names.index(phase) if phase in names else np.zeros(codes.size, dtype=bool)


def hypergravity(t_s: np.ndarray, level_g: np.ndarray, window: tuple[int, int] | None,
                 phases: tuple[np.ndarray, list[str]] | None) -> dict:
    """Peak level of the boost and of the braking. With logged phases (``phase_codes`` of the
    mode) these are the 'ascent' and 'braking' phases; without, the stretches before and after
    the longest window."""
    out = {"overall": _peak(t_s, level_g, np.ones(t_s.size, dtype=bool))}
    codes, names = phases if phases is not None else (None, [])
    if "ascent" in names and "braking" in names:
        out["basis"] = "logged phases"
        out["boost"] = _peak(t_s, level_g, _phase_mask(codes, names, "ascent"))
        out["braking"] = _peak(t_s, level_g, _phase_mask(codes, names, "braking"))
    elif window is not None:
        out["basis"] = "before and after the longest window"
        idx = np.arange(t_s.size)
        out["boost"] = _peak(t_s, level_g, idx < window[0])
        out["braking"] = _peak(t_s, level_g, idx > window[1])
    else:
        out["basis"] = "no window"
        out["boost"] = out["braking"] = None
    return out


def peak_label(phase: str, basis: str | None) -> str:
    """Name of a hypergravity peak ('boost' or 'braking' key of the score) by what it is: the
    boost and braking phases only when the log has mission modes; otherwise (a phone drop, a
    foreign accelerometer) the stretches before and after the longest window."""
    if basis == "logged phases":
        return f"{phase} peak"
    return f"peak {'before' if phase == 'boost' else 'after'} the longest window"


def mode_summary(t_s: np.ndarray, level_g: np.ndarray, phases: tuple[np.ndarray, list[str]] | None,
                 threshold_g: float) -> dict | None:
    """Time in each logged phase (``phase_codes`` of the mode), and how much of the
    'microgravity' phase was under the threshold."""
    if phases is None:
        return None
    codes, names = phases
    dt = np.diff(t_s, append=t_s[-1])
    present = np.bincount(codes, minlength=len(names)) > 0     # a phase the resampling left out is not listed
    phases = {name: float(dt[codes == k].sum()) for k, name in enumerate(names) if present[k]}
    out = {"phase_s": phases}
    mg = _phase_mask(codes, names, "microgravity")
    if mg.any():
        idx = np.flatnonzero(mg)
        under = float(dt[mg & (level_g < threshold_g)].sum())
        out["microgravity_phase"] = [float(t_s[idx[0]]), float(t_s[idx[-1]])]
        out["microgravity_phase_under_threshold_fraction"] = under / max(phases["microgravity"], 1e-300)
    return out
