"""Benchmark of `zgtool diagnose`: run time on the reference mission's flight (40.7 s at 250 Hz); calibration of the detection
threshold on flights with no hidden effect; accuracy on flights with each effect switched on.

    python benchmarks/bench_diagnose.py [--seeds N]

Prints: seconds per diagnose; the largest BIC drop any candidate reaches on clean flights (with
and without servo read-back), against DETECTION_DELTA_BIC; for each effect the named effect,
fitted value, 95 % interval and gap before/after (physical gap, noise-model units; trajectory
replay, m/s); pairs of effects found in turn; ground effect in a 0.6 m low hover. The false-alarm
rate on perturbed clean flights and detection against magnitude: benchmarks/diagnose_calibration.py;
the labelled foreign flights: benchmarks/diagnose_foreign.py.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from zgtool.diagnosis.select import DETECTION_DELTA_BIC, Diagnoser
from zgtool.io.flightlog import FlightLog
from zgtool.tuning.defaults import resolve_gains
from zgtool.sim.simulator import SimConfig, simulate_mission
from zgtool.vehicle import load_vehicle

EFFECTS = {
    "body_drag": ("drag_coefficient_factor", 1.6),
    "rotor_inflow": ("climb_slope_n_per_mps", 0.6),
    "accel_bias": ("bias_z_mps2", 0.25),
    "servo_lag": ("time_constant_s", 0.10),
    "actuator_delay": ("delay_s", 0.024),
    "servo_deadband": ("deadband_us", 12.0),
    "rotor_speed_droop": ("fraction_per_kj", 5e-4),
    "ground_effect": ("strength", 1.0),
}


PAIRS = (
    {"body_drag": {"drag_coefficient_factor": 1.6}, "accel_bias": {"bias_z_mps2": 0.25}},
    {"rotor_inflow": {"climb_slope_n_per_mps": 0.6}, "servo_lag": {"time_constant_s": 0.10}},
)


def low_hover(vehicle, park_m=0.6):
    return dataclasses.replace(vehicle, mission=dataclasses.replace(vehicle.mission, park_altitude_m=park_m))


def describe(r) -> str:
    found = "; ".join(f"{e['effect']} " + ", ".join(f"{k} {v['value']:.4g} [{v['interval'][0]:.4g}, "
                                                     f"{v['interval'][1]:.4g}]" for k, v in e["parameters"].items()
                                                     if v["identified"])
                      for e in r.effects) or "none"
    traj = "-" if r.gap_before_trajectory is None else f"{r.gap_before_trajectory:.3g} -> {r.gap_after_trajectory:.3g}"
    return f"{found}; gap {r.gap_before:.3g} -> {r.gap_after:.3g}; trajectory gap {traj} m/s"


def fly(vehicle, effects, seed):
    veh = dataclasses.replace(vehicle, effects=effects)
    return simulate_mission(veh, resolve_gains(vehicle), SimConfig(), np.random.default_rng(seed)).log


def strip_positions(log):
    return FlightLog(log.t_s, {k: v for k, v in log.channels.items() if not k.startswith("servo_pos")},
                     log.mode, source=log.source)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=4)
    args = ap.parse_args()
    veh = load_vehicle()
    clean = [fly(veh, {}, 100 + s) for s in range(args.seeds)]
    log = clean[0]
    print(f"flight: {log.duration_s:.1f} s at {log.rate_hz:.0f} Hz, {log.t_s.size} samples")
    t0 = time.perf_counter()
    Diagnoser(veh).fit([log])
    print(f"diagnose (8 candidates, nuisances, trajectory gap): {time.perf_counter() - t0:.2f} s (goal < 5 s)")

    print(f"\ncalibration on {args.seeds} clean flights (threshold {DETECTION_DELTA_BIC:g}):")
    for label, logs in (("with read-back", clean), ("without read-back", [strip_positions(c) for c in clean])):
        tops = []
        for c in logs:
            r = Diagnoser(veh).fit([c]).result_
            tops.append((r.ranking[0]["delta_bic"], r.ranking[0]["effect"], r.effect, r.gap_before))
        worst = max(tops)
        print(f"  {label}: largest BIC drop {worst[0]:.1f} ({worst[1]}); named: {sorted({t[2] for t in tops})}; "
              f"gap before {min(t[3] for t in tops):.2f}-{max(t[3] for t in tops):.2f}")

    print("\naccuracy (seed 1, against the vehicle without the effect):")
    for name, (param, value) in EFFECTS.items():
        r = Diagnoser(veh).fit([fly(veh, {name: {param: value}}, 1)]).result_
        p = r.parameters.get(param)
        fit = "-" if p is None else f"{p['value']:.5g} [{p['interval'][0]:.5g}, {p['interval'][1]:.5g}]"
        second = r.ranking[1]
        print(f"  {name:18s} -> {r.effect:18s} {param} true {value:g} fit {fit}; gap {r.gap_before:.3g} -> "
              f"{r.gap_after:.3g}; BIC drop {r.ranking[0]['delta_bic']:.0f}, runner-up {second['effect']} "
              f"{second['delta_bic']:.0f}; trajectory gap {r.gap_before_trajectory:.3g} -> "
              f"{r.gap_after_trajectory:.3g} m/s; found in turn: {[e['effect'] for e in r.effects]}")

    print("\ntwo effects at once (seed 1), found in turn:")
    for effects in PAIRS:
        t0 = time.perf_counter()
        r = Diagnoser(veh).fit([fly(veh, effects, 1)]).result_
        print(f"  {' + '.join(effects):28s} -> {describe(r)} ({time.perf_counter() - t0:.1f} s)")

    print("\nground effect, hold parked 0.6 m over the ground (seed 1; clean seed 2):")
    low = low_hover(veh)
    for effects, seed in (({"ground_effect": {"strength": 1.0}}, 1), ({}, 2)):
        r = Diagnoser(low).fit([fly(low, effects, seed)]).result_
        print(f"  {' + '.join(effects) or 'none':28s} -> {describe(r)}")


if __name__ == "__main__":
    main()
