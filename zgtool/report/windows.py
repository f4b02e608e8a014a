"""Window arithmetic of the microgravity score (the contract, see :mod:`zgtool.report.microgravity`).

A window is a maximal run of samples whose level is under the threshold, from its first sample
under the threshold to the first sample at or above it (or to the last sample of its gap-free
segment). ``best_level_for_duration`` is the smallest level held for a required duration; it is
exactly dual to the windows.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

def find_windows(under: np.ndarray, segments=None) -> tuple[np.ndarray, np.ndarray]:
    """Start and end sample indices of the maximal runs of True (end: first False, or the last
    sample). With ``segments`` (contiguous half-open index ranges from 0) a run also ends at its
    segment's last sample: no window spans from one segment into the next."""
    under = np.asarray(under, dtype=bool)
    if under.size == 0:
        return np.array([], dtype=int), np.array([], dtype=int)
    edges = np.diff(np.concatenate([[False], under, [False]]).astype(np.int8))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)           # first index after the run (may be N)
    if segments is not None and len(segments) > 1:
        cuts = np.array([a for a, _ in segments[1:]], dtype=int)
        split = cuts[under[cuts] & under[cuts - 1]]          # runs a segment boundary cuts in two
        starts = np.sort(np.concatenate([starts, split]))
        ends = np.sort(np.concatenate([ends, split]))
        ends = np.where(np.isin(ends, cuts), ends - 1, ends)  # a run at a cut ends on its last sample
    ends = np.minimum(ends, under.size - 1)
    return starts, ends


def longest_window(t_s: np.ndarray, level_g: np.ndarray, threshold_g: float, segments=None):
    """(duration_s, (start_s, end_s) or None, starts, ends) at one threshold."""
    starts, ends = find_windows(level_g < threshold_g, segments)
    if starts.size == 0:
        return 0.0, None, starts, ends
    dur = t_s[ends] - t_s[starts]
    i = int(np.argmax(dur))
    return float(dur[i]), (float(t_s[starts[i]]), float(t_s[ends[i]])), starts, ends


def required_end_index(t_s: np.ndarray, required_s: float) -> np.ndarray:
    """k(i): the first sample with t[k] - t[i] >= required_s (N where there is none)."""
    n = t_s.size
    k = np.searchsorted(t_s, t_s + required_s, side="left")   # >= i + 1 since required_s > 0
    # searchsorted compares t[k] >= t[i] + r; the contract compares t[k] - t[i] >= r. Fix the
    # one-ulp disagreements so that durations are computed one way everywhere.
    kc = np.minimum(k, n - 1)
    k[(k < n) & (t_s[kc] - t_s < required_s)] += 1
    km = np.minimum(k - 1, n - 1)
    k[(km > np.arange(n)) & (t_s[km] - t_s >= required_s)] -= 1
    return k


def forward_max(x: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """max(x[i : i + lengths[i]]) for every i (lengths >= 1, i + lengths[i] <= N), in O(N log r).

    Two overlapping fixed-width sliding maxima (van Herk 1992; Gil & Werman 1993; here
    ``ndimage.maximum_filter1d``) cover any length between the width and twice the width; the
    width doubles until every length is served: O(N log(max/min length)), one pass when the
    sampling is even.
    """
    x = np.asarray(x, dtype=float)
    lengths = np.asarray(lengths, dtype=np.int64)
    n_out = lengths.size
    out = np.empty(n_out)
    if n_out == 0:
        return out
    width = int(lengths.min())
    # m[i] = max(x[i : i + width]); maximum_filter1d centres its window at i + width//2.
    m = ndimage.maximum_filter1d(x, size=width, mode="nearest")[width // 2:][: x.size - width + 1]
    idx = np.arange(n_out)
    todo = None
    while True:
        if todo is None and lengths.max() <= 2 * width:          # the common, even-sampling case
            return np.maximum(m[:n_out], m[idx + lengths - width])
        todo = np.ones(n_out, dtype=bool) if todo is None else todo
        now = todo & (lengths <= 2 * width)
        i = idx[now]
        out[i] = np.maximum(m[i], m[i + lengths[i] - width])
        todo &= ~now
        if not todo.any():
            return out
        m = np.maximum(m[:-width], m[width:])  # width doubles: max(x[i : i + 2 width])
        width *= 2


def best_level_for_duration(t_s: np.ndarray, level_g: np.ndarray, required_s: float, k: np.ndarray | None = None):
    """(B, (start_s, end_s)): the smallest level held for ``required_s``; (None, None) if the
    log is shorter. ``k`` is :func:`required_end_index` when the caller already has it."""
    k = required_end_index(t_s, required_s) if k is None else k
    n_valid = int(np.searchsorted(k, t_s.size, side="left"))   # k is non-decreasing
    if n_valid == 0:
        return None, None
    lengths = k[:n_valid] - np.arange(n_valid)   # samples i .. k(i)-1 must all be under the threshold
    peaks = forward_max(level_g, lengths)
    i = int(np.argmin(peaks))
    return float(peaks[i]), (float(t_s[i]), float(t_s[k[i]]))


def segment_end_indices(t_s: np.ndarray, required_s: float, segments) -> list[np.ndarray]:
    """:func:`required_end_index` within each segment (indices local to the segment)."""
    return [required_end_index(t_s[a:b], required_s) for a, b in segments]


def best_level_over_segments(t_s, level_g, required_s, segments, ks=None):
    """:func:`best_level_for_duration` where a stretch may not cross from one segment into the
    next: the smallest over the segments long enough."""
    ks = segment_end_indices(t_s, required_s, segments) if ks is None else ks
    best = (None, None)
    for (a, b), k in zip(segments, ks):
        b_seg, where = best_level_for_duration(t_s[a:b], level_g[a:b], required_s, k)
        if b_seg is not None and (best[0] is None or b_seg < best[0]):
            best = (b_seg, where)
    return best


def duration_curve(t_s: np.ndarray, level_g: np.ndarray, thresholds_g,
                   segments=None) -> tuple[float, ...]:
    """Longest window against threshold."""
    return tuple(longest_window(t_s, level_g, float(th), segments)[0] for th in thresholds_g)


