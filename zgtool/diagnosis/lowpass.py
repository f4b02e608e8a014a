"""The low-pass every compared signal goes through, over the samples kept only.

A zero-phase Butterworth (run forward and back) smears whatever a left-out stretch holds -- the
ground-contact load at lift-off, a motor cut -- over a second of its neighbours; trimming that
second loses the lift-off, where ground effect is strongest. Instead the left-out samples are left
out of the filter itself: normalized convolution (Knutsson & Westin, "Normalized and differential
convolution", IEEE CVPR 1993), L(w x) / L(w), w the kept-sample mask, the log zero-padded so that
outside it counts as left out.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

#: Left-out samples (contact, motors cut, long gaps, outside the log) are left out of the filter
#: too, not only of the comparison: every signal is low-passed by normalized convolution,
#: L(w x) / L(w) with w the kept-sample mask (Knutsson & Westin, "Normalized and differential
#: convolution", IEEE CVPR 1993), so the contact load never leaks into the lift-off through the
#: filter's memory. A sample is used when at least this share of the filter's weight L(w) falls
#: on kept samples: at the edge of a stretch (a one-sided mean, half the weight) the measurement
#: noise is sqrt(2) larger, which the noise model carries (``ReplayData.support``,
#: ``Context._noise_model``).
MIN_FILTER_SUPPORT = 0.5
#: Zero padding outside the log, in low-pass periods (1/cutoff): the 8th-order zero-phase
#: Butterworth's impulse response has decayed below 1e-3 of its peak (5e-4) by then.
PAD_CYCLES = 3.0


def masked_lowpass(sos: np.ndarray, x: np.ndarray, keep: np.ndarray, support) -> np.ndarray:
    """Zero-phase low-pass of ``x`` (along axis 0) over the kept samples only: L(keep x) / support,
    support = L(keep) (normalized convolution; ``MIN_FILTER_SUPPORT``), the log zero-padded at
    both ends so that outside it counts as left out. Where the support is below the threshold
    (samples not used) it divides by the threshold instead: finite, and never compared."""
    x = np.asarray(x, dtype=float)
    shape = (-1,) + (1,) * (x.ndim - 1)
    pad = _pad_samples(sos)
    z = np.zeros((pad,) + x.shape[1:])
    y = signal.sosfiltfilt(sos, np.concatenate([z, keep.reshape(shape) * x, z]), axis=0,
                           padtype=None)[pad:pad + x.shape[0]]
    s = np.asarray(support, dtype=float)
    return y / np.maximum(s, MIN_FILTER_SUPPORT).reshape(shape) if s.ndim else y / s


def _pad_samples(sos: np.ndarray) -> int:
    """``PAD_CYCLES`` periods of the low-pass's cut-off, in samples (the cut-off read off the
    design: the -3 dB point of one pass)."""
    w, h = signal.sosfreqz(sos, worN=4096)
    cut = float(w[np.argmax(np.abs(h) < 1.0 / np.sqrt(2.0))]) / (2.0 * np.pi)   # cycles per sample
    return int(np.ceil(PAD_CYCLES / max(cut, 1e-6)))
