"""Side by side in one run: the reference mission's closed loop against a minimal compiled quadrotor.

The minimal quadrotor is written here as the yardstick of what one core does when the whole loop
is compiled: a 13-state rigid body (position, velocity, quaternion, body rates; Newton-Euler as in
the seed's "Physical modeling"), four first-order actuators, a PD attitude loop and an altitude
PD, classic RK4 at the seed's 4 ms step, all in one numba loop. zgtool's mission runs the same
step size with the full flight computer, mixer, servo chain, sensors, detector, geofence and
logging. The ratio says how far zgtool's loop is from a compiled one.

    python benchmarks/bench_closed_loop.py [--seconds 60]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from numba import njit

DT_S = 0.004


@njit(cache=True)
def _derivative(x, u_thrust, tau_act, act_cmd, out):
    # x: 0-2 pos NED, 3-5 vel NED, 6-9 quat [w,x,y,z], 10-12 body rates, 13-16 actuator thrusts
    m, g, arm, ixx, izz, kq = 9.0, 9.80665, 0.45, 0.32, 0.55, 0.02
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    t = x[13] + x[14] + x[15] + x[16]
    # body z axis in NED (third column of R(q)), thrust along -z_body
    zx = 2.0 * (qx * qz + qw * qy)
    zy = 2.0 * (qy * qz - qw * qx)
    zz = 1.0 - 2.0 * (qx * qx + qy * qy)
    out[0], out[1], out[2] = x[3], x[4], x[5]
    out[3] = -t * zx / m
    out[4] = -t * zy / m
    out[5] = -t * zz / m + g
    p, q, r = x[10], x[11], x[12]
    out[6] = 0.5 * (-qx * p - qy * q - qz * r)
    out[7] = 0.5 * (qw * p + qy * r - qz * q)
    out[8] = 0.5 * (qw * q - qx * r + qz * p)
    out[9] = 0.5 * (qw * r + qx * q - qy * p)
    mx = arm * (-x[13] + x[14] + x[15] - x[16])
    my = arm * (x[13] - x[14] + x[15] - x[16])
    mz = kq * (x[13] + x[14] - x[15] - x[16])
    out[10] = (mx + (ixx - izz) * q * r) / ixx
    out[11] = (my - (ixx - izz) * p * r) / ixx
    out[12] = mz / izz
    for i in range(4):
        out[13 + i] = (act_cmd[i] - x[13 + i]) / tau_act


@njit(cache=True)
def minimal_quadrotor(n_steps, h):
    """Hover-to-climb of the minimal vehicle; returns the final state (so nothing is optimised away)."""
    x = np.zeros(17)
    x[6] = 1.0
    x[13:17] = 9.0 * 9.80665 / 4.0
    k1, k2, k3, k4, xt = np.zeros(17), np.zeros(17), np.zeros(17), np.zeros(17), np.zeros(17)
    cmd = np.zeros(4)
    for step in range(n_steps):
        alt_ref = 10.0 if step * h > 1.0 else 0.0
        # PD altitude and attitude (roll/pitch from the quaternion's vector part)
        t_total = 9.0 * (9.80665 + 2.0 * (alt_ref + x[2]) - 3.0 * x[5])
        roll_t = -20.0 * x[7] - 2.0 * x[10]
        pitch_t = -20.0 * x[8] - 2.0 * x[11]
        yaw_t = -2.0 * x[12]
        base = 0.25 * t_total
        cmd[0] = base + (-roll_t + pitch_t) / 1.8 + yaw_t
        cmd[1] = base + (roll_t - pitch_t) / 1.8 + yaw_t
        cmd[2] = base + (roll_t + pitch_t) / 1.8 - yaw_t
        cmd[3] = base + (-roll_t - pitch_t) / 1.8 - yaw_t
        _derivative(x, 0.0, 0.075, cmd, k1)
        for i in range(17):
            xt[i] = x[i] + 0.5 * h * k1[i]
        _derivative(xt, 0.0, 0.075, cmd, k2)
        for i in range(17):
            xt[i] = x[i] + 0.5 * h * k2[i]
        _derivative(xt, 0.0, 0.075, cmd, k3)
        for i in range(17):
            xt[i] = x[i] + h * k3[i]
        _derivative(xt, 0.0, 0.075, cmd, k4)
        for i in range(17):
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        nq = np.sqrt(x[6] ** 2 + x[7] ** 2 + x[8] ** 2 + x[9] ** 2)
        for i in range(6, 10):
            x[i] /= nq
    return x


def time_minimal(seconds: float) -> tuple[float, int]:
    n = int(round(seconds / DT_S))
    t0 = time.perf_counter()
    minimal_quadrotor(n, DT_S)
    return time.perf_counter() - t0, n


def _mission_setup():
    from zgtool.sim.simulator import SimConfig, prepare
    from zgtool.tuning.defaults import resolve_gains
    from zgtool.vehicle import load_vehicle

    vehicle = load_vehicle()
    gains = resolve_gains(vehicle)
    return vehicle, gains, SimConfig(), prepare


def time_mission(engine: str, setup) -> tuple[float, float, int]:
    """(wall of the loop alone, wall of the whole simulate_mission call, steps) of the reference
    mission: the loop alone excludes building the objects (prepare) and the FlightLog."""
    from zgtool.sim.kernel.pack import fly_compiled
    from zgtool.sim.simulator import simulate_mission_python

    vehicle, gains, cfg, prepare = setup
    t0 = time.perf_counter()
    prep = prepare(vehicle, gains, cfg, np.random.default_rng(0))
    t1 = time.perf_counter()
    out = (fly_compiled if engine == "compiled" else simulate_mission_python)(prep, cfg)
    t2 = time.perf_counter()
    return t2 - t1, t2 - t0, len(out.log.t_s)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="simulated time of the minimal quadrotor")
    ap.add_argument("--repeats", type=int, default=7, help="alternating runs of each; medians are printed")
    args = ap.parse_args()
    setup = _mission_setup()
    minimal_quadrotor(10, DT_S)                     # compile (or load the cache) first
    time_mission("compiled", setup)
    rows = {"compiled": [], "whole": [], "minimal": []}
    python = time_mission("python", setup)         # the readable reference: one run is enough
    for _ in range(args.repeats):
        loop_s, whole_s, steps = time_mission("compiled", setup)
        rows["compiled"].append(steps / loop_s)
        rows["whole"].append(steps / whole_s)
        wall_q, steps_q = time_minimal(args.seconds)
        rows["minimal"].append(steps_q / wall_q)
    med = {k: float(np.median(v)) for k, v in rows.items()}
    print(f"{'loop (medians of ' + str(args.repeats) + ', alternating)':44s} {'steps/s':>11s} {'x real time':>12s} "
          f"{'us/step':>8s}")
    for name, rate in (("zgtool mission, compiled loop", med["compiled"]),
                       ("zgtool mission, whole simulate_mission call", med["whole"]),
                       ("zgtool mission, Python reference loop", python[2] / python[0]),
                       ("minimal compiled quadrotor", med["minimal"])):
        print(f"{name:44s} {rate:11.0f} {rate * DT_S:12.0f} {1e6 / rate:8.2f}")
    print(f"ratio minimal / zgtool compiled loop: {med['minimal'] / med['compiled']:.1f}x; compiled / Python "
          f"reference: {med['compiled'] / (python[2] / python[0]):.0f}x  (issue 13's target: >= 2000x real time, "
          "within 10x of the minimal quadrotor)")


if __name__ == "__main__":
    main()
