"""Monte Carlo throughput, side by side in one run: N dispersed missions (the default
dispersions, no faults) on the local engine with 1 and with 2 workers. Prints each wall time,
vehicle-steps per second (the missions' flown steps at the 4 ms controller step over the wall
time), the 2-worker speed-up, and checks that both tables are identical.

    python benchmarks/bench_monte_carlo.py [--runs 1000]
"""

from __future__ import annotations

import argparse
import time

from zgtool.sim.montecarlo import load_dispersions, run_monte_carlo
from zgtool.sim.simulator import SimConfig
from zgtool.tuning.defaults import resolve_gains
from zgtool.vehicle import load_vehicle


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    vehicle = load_vehicle()
    gains = resolve_gains(vehicle)
    base, disp = SimConfig(), load_dispersions()
    run_monte_carlo(vehicle, gains, base, 2, 0, disp, workers=1)      # numba cache load, imports
    tables, walls = {}, {}
    for workers in (1, 2):
        t0 = time.perf_counter()
        tables[workers] = run_monte_carlo(vehicle, gains, base, args.runs, args.seed, disp, workers=workers)
        walls[workers] = time.perf_counter() - t0
    steps = float(tables[1]["flown_s"].sum()) / base.dt_s
    for workers, wall in walls.items():
        print(f"local engine, {workers} worker(s): {args.runs} missions in {wall:7.2f} s wall, "
              f"{steps / wall:10.0f} vehicle-steps/s")
    print(f"2 workers / 1 worker speed-up: {walls[1] / walls[2]:.2f}x; tables identical: "
          f"{tables[1].equals(tables[2])}; {steps:.0f} vehicle-steps in all")


if __name__ == "__main__":
    main()
