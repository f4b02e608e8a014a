"""Several flights side by side: each one's figures of merit and their repeatability (median
and spread), for the seed's "must produce repeatable results" requirement."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from zgtool.report.assess import FlightAssessment


def _get(path: Sequence[str]) -> Callable[[dict], float | None]:
    def pick(d: dict):
        for key in path:
            if d is None:
                return None
            d = d.get(key)
        return d

    return pick


#: Figure of merit name -> where it lives in FlightAssessment.to_dict().
METRICS = {
    "longest_window_s": _get(["longest_window_s"]),
    "best_level_g_for_required_s": _get(["best_level_g_for_required_s"]),
    "total_under_threshold_s": _get(["total_under_threshold_s"]),
    "noise_floor_g": _get(["noise_floor_g"]),
    "entry_settling_time_s": _get(["entry_transient", "settling_time_s"]),
    "exit_settling_time_s": _get(["exit_transient", "settling_time_s"]),
    "boost_peak_g": _get(["hypergravity", "boost", "peak_g"]),
    "braking_peak_g": _get(["hypergravity", "braking", "peak_g"]),
    "vibratory_rms_g": _get(["longest_window_stats", "vibratory_rms_g", "rss"]),
}


#: Short labels with units, for narrow tables.
LABELS = {
    "longest_window_s": "longest window (s)", "best_level_g_for_required_s": "best level (g)",
    "total_under_threshold_s": "total under (s)", "noise_floor_g": "noise floor (g)",
    "entry_settling_time_s": "entry settling (s)", "exit_settling_time_s": "exit settling (s)",
    "boost_peak_g": "boost peak (g)", "braking_peak_g": "braking peak (g)",
    "vibratory_rms_g": "vibratory RMS (g)",
}


def spread(values: Sequence[float | None]) -> dict:
    """Median, extremes, range and interquartile range of the values that exist."""
    v = np.array([x for x in values if x is not None], dtype=float)
    if v.size == 0:
        return {"n": 0, "median": None, "min": None, "max": None, "range": None, "iqr": None}
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return {"n": int(v.size), "median": float(med), "min": float(v.min()), "max": float(v.max()),
            "range": float(v.max() - v.min()), "iqr": float(q3 - q1)}


@dataclass(frozen=True, eq=False)
class Comparison:
    flights: tuple[FlightAssessment, ...]

    def values(self) -> dict[str, list]:
        dicts = [f.to_dict() for f in self.flights]
        return {name: [pick(d) for d in dicts] for name, pick in METRICS.items()}

    def repeatability(self) -> dict:
        return {name: spread(vals) for name, vals in self.values().items()}

    def to_dict(self) -> dict:
        return {"flights": [f.to_dict() for f in self.flights], "repeatability": self.repeatability()}

    def to_pandas(self):
        import pandas as pd

        vals = self.values()
        df = pd.DataFrame(vals, index=[f.source for f in self.flights])
        rep = self.repeatability()
        for stat in ("median", "range", "iqr"):
            df.loc[stat] = [rep[name][stat] for name in df.columns]
        return df
