"""Benchmark of the servo model and fit: ``python benchmarks/bench_sysid_servo.py``.

Prints the cost of one model evaluation (backlash + lag, 30 000 samples) compiled with numba and
as plain Python, and the time of the whole identification of a 60 s, 500 Hz, +-20 us sweep
(tau 0.075 s, 5 us backlash, 0.3 us noise), with and without ``--delay``, with the recovered
values; then the two reference sweeps when ../shared is beside the checkout.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import numpy as np

from zgtool.sysid.servo import ServoData, identify_servo, load_servo_data
from zgtool.models.servo import (HAVE_NUMBA, _backlash_loop, _backlash_scan, _lag_loop, _lag_scan,
                                      simulate_servo)
from timing import wall_times_s  # noqa: E402  (benchmarks/timing.py)

SHARED = Path(__file__).resolve().parents[1].parent / "shared"


def _median_s(fn, repeats: int) -> float:
    return statistics.median(wall_times_s(fn, repeats))


def sweep(rate_hz=500.0, duration_s=60.0, amp_us=20.0):
    t = np.arange(0.0, duration_s, 1.0 / rate_hz)
    k = np.log(12.0 / 0.1)
    phase = 2 * np.pi * 0.1 * duration_s / k * (np.exp(t / duration_s * k) - 1.0)
    return t, np.round(1500.0 + amp_us * np.sin(phase))


def _report(label, fit, seconds):
    se = fit.stderr
    print(f"{label}: {seconds:.2f} s  tau {fit.time_constant_s:.5f} +- {se['time_constant_s']:.5f} s, "
          f"backlash {fit.deadband_us:.3f} +- {se['deadband_us']:.3f} us, gain {fit.gain:.5f}, "
          f"delay {fit.delay_s * 1e3:.3f} ms, NRMSE {fit.fit_nrmse:.4f}")


def main(repeats: int = 5) -> None:
    t, u = sweep()
    simulate_servo(t, u, 0.075, 5.0)                       # compile (or load the numba cache)
    model_s = _median_s(lambda: simulate_servo(t, u, 0.075, 5.0), 21)
    delay_s = _median_s(lambda: simulate_servo(t, u, 0.075, 5.0, delay_s=0.0011), 21)
    print(f"numba available: {HAVE_NUMBA}")
    print(f"model, {t.size} samples: {model_s * 1e3:.2f} ms (with a fractional delay "
          f"{delay_s * 1e3:.2f} ms)")
    def scans(delay):
        _lag_scan(t, _backlash_scan(u, 5.0, u[0]), 0.075, delay, u[0], u[0])
    print(f"numpy prefix-scan fallback (no numba): {_median_s(lambda: scans(0.0), 11) * 1e3:.2f} ms "
          f"(with a fractional delay {_median_s(lambda: scans(0.0011), 11) * 1e3:.2f} ms)")
    if HAVE_NUMBA:
        def plain():
            b = _backlash_loop.py_func(u, 5.0, u[0])
            _lag_loop.py_func(t, b, 0.075, 0.0, u[0], u[0])
        print(f"same loops as plain Python: {_median_s(plain, 3) * 1e3:.0f} ms")
    rng = np.random.default_rng(1)
    y = simulate_servo(t, u, 0.075, 5.0, center_us=1500.0) + 0.3 * rng.standard_normal(t.size)
    data = ServoData(t, u, y)
    identify_servo(data)                                   # warm imports
    for delay in (False, True):
        seconds = _median_s(lambda: identify_servo(data, fit_delay=delay), repeats)
        _report(f"fit 60 s @ 500 Hz, truth tau 0.075 / 5 us{' --delay' if delay else ''}",
                identify_servo(data, fit_delay=delay).result_, seconds)
    for name in ("small", "large"):
        path = SHARED / "reference" / f"servo_sweep_{name}.csv"
        if path.is_file():
            t0 = time.perf_counter()
            fit = identify_servo(load_servo_data(path), preferred_center_us=1500.0).result_
            _report(f"reference {name} (read + fit)", fit, time.perf_counter() - t0)


if __name__ == "__main__":
    main()
