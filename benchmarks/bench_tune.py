"""Timing of `zgtool tune`: gains only (what the simulator calls for its default gains) and the
full report (margins, disk margins, step responses, servo-tau sensitivity). Plain script:
``python benchmarks/bench_tune.py`` prints the figures."""

from __future__ import annotations

import statistics
import time

from zgtool.dynamics.model import build_model
from zgtool.tuning.tune import tune, tune_gains
from zgtool.vehicle import load_vehicle


def _time(fn, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def main() -> None:
    vehicle = load_vehicle()
    model = build_model(vehicle)
    rows = (("tune_gains (builds the model)", lambda: tune_gains(vehicle), 3),
            ("tune_gains (model given)", lambda: tune_gains(vehicle, model=model), 5),
            ("tune: full report", lambda: tune(vehicle, model=model), 3))
    for label, fn, n in rows:
        times = _time(fn, n)
        print(f"{label:32s} median {statistics.median(times) * 1e3:8.1f} ms  min {min(times) * 1e3:8.1f} ms  (n={n})")


if __name__ == "__main__":
    main()
