"""Calibration of `zgtool diagnose`'s "none": false alarms on clean flights whose nuisances are
perturbed within their uncertainty, and detection against magnitude per effect.

    python benchmarks/diagnose_calibration.py [--flights N] [--levels K]

Each clean flight is zgtool's simulator flying the reference vehicle with:
- another thrust curve: the stand's points re-drawn by a residual bootstrap (Efron & Tibshirani,
  An Introduction to the Bootstrap, sec. 9.5) and fitted again -- the flight's "true" curve, while
  diagnose keeps the reference fit;
- sensor noise 0.1-3x (log-uniform) on both accelerometers;
- a one-sample skew (half of the flights: the servo read-back advanced one sample; a quarter:
  the navigation states lagged one sample);
- a third of the flights without the servo read-back.
Prints the false-alarm rate (effect named on a clean flight) with the largest BIC drop reached,
then for each effect, at K magnitudes, whether it was named, the parameter's error and whether its
95 % interval holds the truth (the coverage the intervals are calibrated by); the lateral drag is
flown in a 2 m/s mean wind (stated to diagnose), where it is observable on the vertical mission.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
from pathlib import Path

import numpy as np

from zgtool.diagnosis.select import DETECTION_DELTA_BIC, Diagnoser
from zgtool.io.flightlog import POS, QUAT, SERVO_POS, VEL, FlightLog
from zgtool.sim.simulator import SimConfig, simulate_mission
from zgtool.sysid.stand_io import read_stand
from zgtool.tuning.defaults import resolve_gains
from zgtool.vehicle import load_vehicle
from zgtool.vehicle.load import resolve_thrust_curve

#: row -> (effect, parameter, magnitudes from small to moderate, mean wind NED m/s)
MAGNITUDES = {
    "body_drag": ("body_drag", "drag_coefficient_factor", (1.05, 1.15, 1.4), (0.0, 0.0, 0.0)),
    "lateral drag, wind": ("body_drag", "lateral_drag_factor", (1.2, 1.5, 1.8), (2.0, 0.0, 0.0)),
    "rotor_inflow": ("rotor_inflow", "climb_slope_n_per_mps", (0.1, 0.3, 0.9), (0.0, 0.0, 0.0)),
    "accel_bias": ("accel_bias", "bias_z_mps2", (0.01, 0.03, 0.1), (0.0, 0.0, 0.0)),
    "servo_lag": ("servo_lag", "time_constant_s", (0.08, 0.09, 0.11), (0.0, 0.0, 0.0)),
    "actuator_delay": ("actuator_delay", "delay_s", (0.004, 0.01, 0.024), (0.0, 0.0, 0.0)),
    "servo_deadband": ("servo_deadband", "deadband_us", (7.0, 9.0, 14.0), (0.0, 0.0, 0.0)),
    "rotor_speed_droop": ("rotor_speed_droop", "fraction_per_kj", (1e-4, 3e-4, 1e-3), (0.0, 0.0, 0.0)),
}


def bootstrap_vehicle(vehicle, rng, folder: Path):
    """The vehicle with its thrust curve fitted to a residual bootstrap of its stand points."""
    spec = vehicle.thrust_curve
    stand = read_stand(spec.stand_csv)
    fit = spec.curve.thrust_n(stand.command_us)
    thrust = fit + rng.choice(stand.thrust_n - fit, size=fit.size, replace=True)
    path = folder / f"stand_{rng.integers(1 << 30)}.csv"
    cols = [stand.command_us, thrust, stand.torque_nm, stand.rpm]
    header = "command_us,thrust_n" + (",torque_nm" if stand.torque_nm is not None else "") + \
        (",rpm" if stand.rpm is not None else "")
    np.savetxt(path, np.column_stack([c for c in cols if c is not None]), delimiter=",", header=header, comments="")
    curve = resolve_thrust_curve(dataclasses.replace(spec, stand_csv=path, curve=None))
    return dataclasses.replace(vehicle, thrust_curve=curve)


def noisy_vehicle(vehicle, scale: float):
    out = dataclasses.replace(vehicle, imu=dataclasses.replace(
        vehicle.imu, accel_noise_density_mps2_rthz=vehicle.imu.accel_noise_density_mps2_rthz * scale))
    pay = getattr(vehicle, "payload_accelerometer", None)
    if pay is not None:
        out = dataclasses.replace(out, payload_accelerometer=dataclasses.replace(
            pay, accel_noise_density_mps2_rthz=pay.accel_noise_density_mps2_rthz * scale))
    return out


def skewed(log: FlightLog, names, shift: int) -> FlightLog:
    """``names`` moved ``shift`` samples (positive: later), the ends held."""
    chans = dict(log.channels)
    for n in names:
        if n in chans:
            v = chans[n]
            chans[n] = np.concatenate([np.repeat(v[:1], shift), v[:-shift]]) if shift > 0 else \
                np.concatenate([v[-shift:], np.repeat(v[-1:], -shift)])
    return FlightLog(log.t_s, chans, log.mode, log.source, log.meta)


def perturbed_flight(base, gains, effects, rng, folder, wind_ned_mps=(0.0, 0.0, 0.0)):
    veh = noisy_vehicle(bootstrap_vehicle(base, rng, folder), float(np.exp(rng.uniform(np.log(0.1), np.log(3.0)))))
    out = simulate_mission(dataclasses.replace(veh, effects=effects), gains, SimConfig(wind_ned_mps=wind_ned_mps), rng)
    if out.exit_status != "completed":
        return None
    log = out.log
    u = rng.uniform()
    if u < 0.5:
        log = skewed(log, SERVO_POS, -1)
    elif u < 0.75:
        log = skewed(log, POS + VEL + QUAT, 1)
    if rng.uniform() < 1.0 / 3.0:
        log = FlightLog(log.t_s, {k: v for k, v in log.channels.items() if k not in SERVO_POS}, log.mode, log.source)
    return log


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--flights", type=int, default=50)
    ap.add_argument("--levels", type=int, default=3, help="magnitudes per effect, largest first kept (0: none)")
    ap.add_argument("--figure", type=Path, default=None, help="write the calibration figure (PNG, SVG, ...)")
    args = ap.parse_args()
    detections = []   # (effect, magnitude, named?)
    base = load_vehicle()
    gains = resolve_gains(base)
    rng = np.random.default_rng(20261216)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        alarms, worst = [], []
        for i in range(args.flights):
            log = perturbed_flight(base, gains, {}, rng, folder)
            if log is None:
                print(f"  clean {i:3d}: mission did not complete; skipped")
                continue
            r = Diagnoser(base).fit([log]).result_
            worst.append(max(row["delta_bic"] for row in r.ranking))
            if r.effect != "none":
                alarms.append((i, r.effect))
            print(f"  clean {i:3d}: {r.effect:18s} best BIC drop {worst[-1]:9.1f} gap {r.gap_before:.3g}", flush=True)
        if worst:
            print(f"false alarms: {len(alarms)}/{len(worst)} ({100.0 * len(alarms) / len(worst):.1f} %) {alarms}; "
                  f"largest BIC drop {max(worst):.1f}, median {np.median(worst):.1f} "
                  f"(threshold {DETECTION_DELTA_BIC:g})")
        print(f"\n{'effect':18s} {'magnitude':>10s} {'named':18s} {'fit':>10s} {'error %':>8s} {'95 % interval':>24s}")
        inside = []
        for row, (name, param, levels, wind) in MAGNITUDES.items():
            for value in levels[len(levels) - args.levels:]:
                log = perturbed_flight(base, gains, {name: {param: value}}, rng, folder, wind)
                if log is None:
                    print(f"{row:18s} {value:10.4g} mission did not complete; skipped")
                    continue
                r = Diagnoser(base, wind_ned_mps=wind).fit([log]).result_
                got = r.parameters.get(param) if r.effect == name else None
                err = "-" if got is None else f"{100.0 * (got['value'] - value) / value:+.1f}"
                fit = "-" if got is None else f"{got['value']:.4g}"
                held = "-"
                if got is not None:
                    lo, hi = got["interval"]
                    inside.append(lo <= value <= hi)
                    held = f"[{lo:.4g}, {hi:.4g}] " + ("holds" if inside[-1] else "MISSES")
                print(f"{row:18s} {value:10.4g} {r.effect:18s} {fit:>10s} {err:>8s} {held:>24s}", flush=True)
                detections.append((row, value, r.effect == name))
        if inside:
            print(f"intervals: {sum(inside)}/{len(inside)} of the named effects' 95 % intervals hold the truth")
    if args.figure is not None and worst:
        from zgtool.figures import save_figure

        save_figure(calibration_figure(worst, alarms, detections), args.figure)
        print(f"wrote {args.figure}")


def calibration_figure(worst: list[float], alarms: list, detections: list):
    """Left: the largest BIC drop each clean flight reached, against the threshold (what the gap
    rule then had to reject). Right: named or not, per effect, against its magnitude."""
    from zgtool.figures import new_figure

    fig = new_figure(11, 4.2)
    ax0, ax1 = fig.subplots(1, 2)
    order = np.sort(np.asarray(worst))
    ax0.semilogy(np.arange(1, order.size + 1), np.maximum(order, 0.1), "o", ms=4, label="clean flight")
    ax0.axhline(DETECTION_DELTA_BIC, color="C3", ls="--", label=f"threshold {DETECTION_DELTA_BIC:g}")
    ax0.set_xlabel("clean flight, sorted (count)")
    ax0.set_ylabel("largest BIC drop (unitless; <= 0.1 shown at 0.1)")
    ax0.set_title(f"false alarms: {len(alarms)} of {len(worst)} (the gap rule rejects the rest)")
    ax0.legend(loc="upper left", fontsize=8)
    names = list(dict.fromkeys(d[0] for d in detections))
    for row, name in enumerate(names):
        for _, value, named in (d for d in detections if d[0] == name):
            base = NOMINAL.get(name)
            x = value / base if base else value
            ax1.plot(x, row, "o", ms=7, color="C2" if named else "C3", fillstyle="full" if named else "none")
    ax1.set_yticks(range(len(names)), names, fontsize=8)
    ax1.set_xscale("log")
    ax1.set_xlabel("magnitude (ratio to the vehicle file, or the SI value)")
    ax1.set_ylabel("effect (category)")
    ax1.set_title("named (filled) or not (open)")
    return fig


#: Nominal values for the ratio axis (effects that scale a vehicle number); others plot their value.
NOMINAL = {"servo_lag": 0.075, "servo_deadband": 5.0}


if __name__ == "__main__":
    main()
