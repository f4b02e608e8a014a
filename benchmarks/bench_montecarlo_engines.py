"""Side by side in one run: one Monte Carlo on the local engine with 1 and 2 workers and on the Dask
engine (a LocalCluster the engine starts and closes, so its start-up is in the wall time), with
the check that all three tables are identical.

    python benchmarks/bench_montecarlo_engines.py [--runs 20] [--max-time-s 60]
"""

from __future__ import annotations

import argparse
import time

from zgtool.sim.montecarlo import load_dispersions, run_monte_carlo
from zgtool.sim.simulator import SimConfig
from zgtool.tuning.defaults import resolve_gains
from zgtool.vehicle import load_vehicle


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--max-time-s", type=float, default=60.0)
    args = ap.parse_args()
    vehicle = load_vehicle()
    gains = resolve_gains(vehicle)
    base, disp = SimConfig(max_time_s=args.max_time_s), load_dispersions()
    run_monte_carlo(vehicle, gains, base, 1, 0, disp, workers=1)      # numba cache load, imports
    tables, walls = {}, {}
    for label, kw in (("local, 1 worker", dict(workers=1)), ("local, 2 workers", dict(workers=2)),
                      ("dask LocalCluster, 2 workers", dict(engine="dask", workers=2))):
        t0 = time.perf_counter()
        tables[label] = run_monte_carlo(vehicle, gains, base, args.runs, 1, disp, random_faults=True, **kw)
        walls[label] = time.perf_counter() - t0
    first = next(iter(walls))
    for label, wall in walls.items():
        print(f"{label:30s} {wall:7.2f} s wall  {args.runs / wall:6.2f} runs/s  "
              f"{walls[first] / wall:5.2f}x the 1-worker wall")
    same = all(t.equals(tables[first]) for t in tables.values())
    print(f"{args.runs} runs, seed 1, random faults, max {args.max_time_s:g} s: tables identical: {same}")


if __name__ == "__main__":
    main()
