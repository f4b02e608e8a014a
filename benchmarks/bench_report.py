"""Benchmark: score a one-hour, 1 kHz, three-axis log (everything ``zgtool report`` does but the
HTML). Issue #6 asks for under 5 s. Run: ``python benchmarks/bench_report.py`` (``--csv`` also
times writing and reading the log as a SPEC 4.1 CSV, which is slow and takes ~300 MB of disk).

The log: 60 bang-coast-bang cycles (1 g rest, 2 g boost, 6-s coast at 0 g, 3 g braking), each a
minute long, with the reference IMU's white noise (400 ug/sqrt(Hz)).
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np


def make_log(hours: float = 1.0, fs: float = 1000.0, seed: int = 1):
    from zgtool.constants import G0
    from zgtool.io import FlightLog
    from zgtool.io.flightlog import ACC

    rng = np.random.default_rng(seed)
    t = np.arange(int(hours * 3600 * fs)) / fs
    phase = t % 60.0
    lev = np.select([phase < 20, phase < 23, phase < 29, phase < 31], [1.0, 2.0, 0.0, 3.0], 1.0)
    sigma = 0.0039 * np.sqrt(fs / 2)
    acc = sigma * rng.standard_normal((t.size, 3))
    acc[:, 2] -= G0 * lev
    return FlightLog(t, {name: acc[:, i] for i, name in enumerate(ACC)}, None, source="bench-1h-1kHz")


def main() -> None:
    from zgtool.report.assess import assess_log
    from zgtool.report.microgravity import score_flight
    from zgtool.io.flightlog import ACC

    log = make_log()
    acc = log.stack(ACC)
    print(f"log: {len(log)} samples x 3 axes, {log.duration_s:.0f} s at {log.rate_hz:.0f} Hz")
    timings = {}
    t0 = time.perf_counter()
    score = score_flight(log.t_s, acc, threshold_g=1e-2)
    timings["score_flight"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    a = assess_log(log, threshold_g=1e-2)
    text = json.dumps(a.to_dict(), allow_nan=False)
    timings["assess_log + JSON (the whole report but the HTML)"] = time.perf_counter() - t0
    for name, sec in timings.items():
        print(f"{name:55s} {sec:6.2f} s")
    print(f"longest window {score.longest_window_s:.3f} s, {len(score.windows)} windows, "
          f"best level held 4 s {score.best_level_g_for_required_s:.3g} g, floor {score.noise_floor_g:.2g} g, "
          f"JSON {len(text) / 1e6:.2f} MB")
    worst = timings["assess_log + JSON (the whole report but the HTML)"]
    print(("PASS" if worst < 5.0 else "FAIL") + f": {worst:.2f} s against the 5 s budget")
    if "--csv" in sys.argv:
        _time_csv(log)


def _time_csv(log) -> None:
    """Reading the same log from a SPEC 4.1 CSV (informational: the reader is not the score)."""
    import tempfile
    from pathlib import Path

    from zgtool.report.assess import load_flight
    from zgtool.io import write_log

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "bench.csv"
        t0 = time.perf_counter()
        write_log(log, path)
        t_write = time.perf_counter() - t0
        t0 = time.perf_counter()
        load_flight(path)
        t_read = time.perf_counter() - t0
        print(f"CSV ({path.stat().st_size / 1e6:.0f} MB): write {t_write:.1f} s, read {t_read:.1f} s")


if __name__ == "__main__":
    main()
