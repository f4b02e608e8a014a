"""The longest microgravity windows of a flight and nothing else: what a Monte Carlo row keeps.

``score_flight`` computes a whole report (noise floor, phases, per-axis windows, requirement
verdicts, band spectra) of which a Monte Carlo row keeps two or three durations; the rest was
four fifths of a dispersed run's scoring. This is the same conditioning (``condition``: gaps,
resampling, the zero-phase low-pass) and the same window arithmetic (``longest_window``) on the
same level, so each duration is the one ``zgtool report`` gives for the log, to the bit (tested).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from zgtool.io.flightlog import FlightLog
from zgtool.report.microgravity import DEFAULT_LOWPASS_HZ, DEFAULT_MAX_GAP_S, condition, curve_thresholds, level_g
from zgtool.report.windows import longest_window


def longest_windows_s(log: FlightLog, channels: Sequence[str], thresholds_g: Sequence[float],
                      lowpass_hz: float = DEFAULT_LOWPASS_HZ, max_gap_s: float = DEFAULT_MAX_GAP_S) -> tuple[float, ...]:
    """Longest window (s) under each threshold (g) of the level of ``channels`` (three, m/s^2),
    conditioned as ``score_flight`` conditions it."""
    cond = condition(log.t_s, log.stack(tuple(channels)), lowpass_hz, max_gap_s)
    level = level_g(cond.filtered_mps2)
    return tuple(longest_window(cond.t_s, level, float(th), cond.segments)[0] for th in thresholds_g)


def curve_threshold_near(threshold_g: float, target_g: float) -> float:
    """The threshold of the score's duration curve (``curve_thresholds(threshold_g)``) nearest to
    ``target_g`` on a log scale: where the report's curve reads a duration at ``target_g``."""
    curve = np.asarray(curve_thresholds(threshold_g), dtype=float)
    return float(curve[int(np.argmin(np.abs(np.log(curve / target_g))))])
