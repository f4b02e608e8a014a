"""Coverage of `zgtool diagnose`'s parameter intervals: how often the stated 95 % interval holds
the truth on zgtool's own flights with nuisances perturbed within their uncertainty (the
calibration's flights: bootstrapped stand curve, sensor noise 0.1-3x, one-sample skews, a third
without read-back; benchmarks/diagnose_calibration.py), each effect at several magnitudes.

    python benchmarks/diagnose_coverage.py [--seeds 7 8]

Prints one row per parameter (the flight's effect as fitted in the first round, named or not;
body drag's lateral factor and the accelerometer's other axes have the truth 1 and 0), whether
the interval holds the truth, and the count. The labelled foreign flights:
benchmarks/diagnose_foreign.py.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from diagnose_calibration import perturbed_flight
from zgtool.diagnosis.select import Diagnoser
from zgtool.tuning.defaults import resolve_gains
from zgtool.vehicle import load_vehicle

#: effect -> [(parameter, magnitude)]: small to large, within what the mission survives.
SETS = {
    "body_drag": [("drag_coefficient_factor", v) for v in (1.1, 1.3, 1.6, 2.0)],
    "rotor_inflow": [("climb_slope_n_per_mps", v) for v in (0.3, 0.6, 1.2, 2.0)],
    "accel_bias": [("bias_z_mps2", v) for v in (0.05, 0.1, 0.25)] + [("bias_x_mps2", 0.05)],
    "servo_lag": [("time_constant_s", v) for v in (0.06, 0.085, 0.095, 0.1)],
    "actuator_delay": [("delay_s", v) for v in (0.008, 0.016, 0.024, 0.03)],
    "servo_deadband": [("deadband_us", v) for v in (2.0, 9.0, 12.0, 16.0)],
    "rotor_speed_droop": [("fraction_per_kj", v) for v in (2e-4, 5e-4, 1e-3)],
}


def truths(effect: str, param: str, value: float) -> dict[str, float]:
    if effect == "accel_bias":
        return {f"bias_{a}_mps2": value if param == f"bias_{a}_mps2" else 0.0 for a in "xyz"}
    if effect == "body_drag":
        return {param: value, "lateral_drag_factor": 1.0}
    return {param: value}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[7, 8])
    args = ap.parse_args()
    base = load_vehicle()
    gains = resolve_gains(base)
    held = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in args.seeds:
            rng = np.random.default_rng(seed)
            for effect, items in SETS.items():
                for param, value in items:
                    log = perturbed_flight(base, gains, {effect: {param: value}}, rng, Path(tmp))
                    if log is None:
                        print(f"seed {seed} {effect} {param} {value:g}: mission did not complete; skipped")
                        continue
                    r = Diagnoser(base).fit([log]).result_
                    row = next(x for x in r.ranking if x["effect"] == effect)
                    for name, truth in truths(effect, param, value).items():
                        got = row["parameters"][name]
                        lo, hi = got["interval"]
                        held.append(lo <= truth <= hi)
                        print(f"seed {seed} {effect:18s} {name:24s} truth {truth:<9.4g} fit {got['value']:<10.4g} "
                              f"[{lo:.4g}, {hi:.4g}] {'holds' if held[-1] else 'MISSES'} (named {r.effect})",
                              flush=True)
    print(f"coverage: {sum(held)}/{len(held)} intervals hold the truth ({100.0 * np.mean(held):.1f} %, 95 % nominal)")


if __name__ == "__main__":
    main()
