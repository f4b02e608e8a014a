"""Benchmark: one reference mission (wall time, simulated seconds per wall second) and a
Monte Carlo of 100 runs on all cores. Run: python benchmarks/bench_simulate.py [--mc N]"""

from __future__ import annotations

import argparse
import os
import time

from zgtool.tuning.defaults import resolve_gains
from zgtool.sim.montecarlo import load_dispersions, run_monte_carlo
from zgtool.sim.run import fly
from zgtool.sim.simulator import SimConfig, simulate_mission
from zgtool.vehicle import load_vehicle


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--mc", type=int, default=100)
    args = ap.parse_args()
    t0 = time.perf_counter()
    vehicle = load_vehicle()
    gains = resolve_gains(vehicle)
    print(f"load vehicle + fit curve + gains: {time.perf_counter() - t0:.3f} s")
    t0 = time.perf_counter()
    simulate_mission(vehicle, gains, SimConfig(max_time_s=1.0))
    print(f"first call (numba compile or cache load): {time.perf_counter() - t0:.3f} s")
    walls = []
    for seed in range(3):
        t0 = time.perf_counter()
        out = simulate_mission(vehicle, gains, SimConfig(), None)
        walls.append(time.perf_counter() - t0)
    best = min(walls)
    print(f"one mission: {best:.3f} s wall (best of 3) for {out.log.duration_s:.1f} s simulated "
          f"= {out.log.duration_s / best:.1f} simulated s per wall s")
    t0 = time.perf_counter()
    fly(vehicle, gains, SimConfig(), seed=0)
    print(f"one mission with scoring: {time.perf_counter() - t0:.3f} s")
    t0 = time.perf_counter()
    run_monte_carlo(vehicle, gains, SimConfig(), args.mc, 1, load_dispersions())
    wall = time.perf_counter() - t0
    print(f"Monte Carlo {args.mc} runs on {os.cpu_count()} cores: {wall:.1f} s ({wall / args.mc:.3f} s per run)")


if __name__ == "__main__":
    main()
