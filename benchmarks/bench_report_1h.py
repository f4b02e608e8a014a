"""Benchmark: `zgtool report` on a one-hour, 1 kHz flight against the parsers it stands on.

Issue 13's targets, measured side by side in one run, alternating the commands over ``--runs``
rounds (median of each):
  (a) ``pandas.read_csv(FILE)`` against (b) ``zgtool report FILE``: wall within 2x, peak memory
      under 2.5x;
  (c) ``pyulog.ULog(FILE.ulg)`` against (d) ``zgtool report FILE.ulg``: wall within 1.5x.
Every command runs in its own Python process (interpreter start and imports included for all);
its peak resident memory and CPU time (user + system, all threads) come from ``/usr/bin/time``
when present, else from ``os.wait4`` (the flight is generated in a child process, so this one
stays small: a forked child's peak counts its parent's memory at the fork). The CPU times say
how much of a wall-time ratio is other work on a shared machine.

The flight: the reference mission flown once by the simulator with ideal sensors (seed 1),
interpolated to 1 kHz and repeated back to back for an hour, with the vehicle's own white sensor
noise drawn afresh at 1 kHz (IMU and payload accelerometer, gyro; seeded), every SPEC 4.1
channel the simulator logs plus ``mode``; written once by zgtool's own writers (``write_log``)
as CSV and ULog into a temporary folder (``--keep DIR`` writes them there and reuses them).

Run: ``python benchmarks/bench_report_1h.py [--runs 3] [--hours 1] [--keep DIR]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

FS_HZ = 1000.0
PANDAS = "import sys, pandas; pandas.read_csv(sys.argv[1])"
PYULOG = "import sys, pyulog; pyulog.ULog(sys.argv[1])"
TIME = "/usr/bin/time" if os.access("/usr/bin/time", os.X_OK) else None


def make_flight(hours: float, fs_hz: float = FS_HZ, seed: int = 1):
    """The reference mission (ideal sensors) at ``fs_hz``, repeated for ``hours``, with the
    vehicle's white accelerometer and gyro noise at that rate (sigma = density * sqrt(fs / 2),
    the white-noise variance over the Nyquist band)."""
    import zgtool
    from zgtool.io import FlightLog
    from zgtool.io.flightlog import ACC, GYRO, PAYLOAD_ACC, STANDARD_CHANNELS
    from zgtool.sim.simulator import SimConfig

    vehicle = zgtool.load_vehicle()
    base = zgtool.simulate(vehicle, config=SimConfig(sensor_noise=False), seed=seed).log
    period_s = base.duration_s + 1.0 / base.rate_hz
    t_s = np.arange(int(round(hours * 3600.0 * fs_hz))) / fs_hz
    tau = t_s % period_s
    rng = np.random.default_rng(seed)
    channels = {name: np.interp(tau, base.t_s, base[name]) for name in STANDARD_CHANNELS if name in base}
    sigma = {ACC: vehicle.imu.accel_noise_density_mps2_rthz, GYRO: vehicle.imu.gyro_noise_density_radps_rthz,
             PAYLOAD_ACC: vehicle.payload_accelerometer.accel_noise_density_mps2_rthz}
    for names, density in sigma.items():
        for name in names:
            channels[name] += density * np.sqrt(fs_hz / 2.0) * rng.standard_normal(t_s.size)
    mode = base.mode[np.searchsorted(base.t_s, tau, side="right") - 1]
    return FlightLog(t_s, channels, mode, source=f"bench-{hours:g}h-{fs_hz:g}Hz")


def write_flight(folder: Path, hours: float) -> None:
    from zgtool.io import write_log

    t0 = time.perf_counter()
    log = make_flight(hours)
    print(f"flight: {len(log)} rows x {len(log.names) + 2} columns, {log.duration_s:.0f} s "
          f"({time.perf_counter() - t0:.1f} s to make)", flush=True)
    for path in (folder / f"flight_{hours:g}h.csv", folder / f"flight_{hours:g}h.ulg"):
        t0 = time.perf_counter()
        write_log(log, path)
        print(f"wrote {path.name}: {path.stat().st_size / 1e6:.0f} MB in {time.perf_counter() - t0:.1f} s",
              flush=True)


def run_measured(argv: list[str]) -> tuple[float, float, float]:
    """Wall time (s), peak resident memory (MB) and CPU time (s) of one process running ``argv``."""
    with tempfile.TemporaryDirectory() as tmp:
        report, err = Path(tmp) / "time.txt", Path(tmp) / "stderr.txt"
        timed = [TIME, "-f", "%U %S %M", "-o", str(report), *argv] if TIME else argv
        with open(err, "wb") as fh:
            t0 = time.perf_counter()
            proc = subprocess.Popen(timed, stdout=subprocess.DEVNULL, stderr=fh)
            _, status, usage = os.wait4(proc.pid, 0)
            wall = time.perf_counter() - t0
        code = os.waitstatus_to_exitcode(status)
        if code != 0:
            raise SystemExit(f"{' '.join(argv)} failed ({code}):\n{err.read_text()[-2000:]}")
        if TIME:
            user, system, peak_kib = report.read_text().split()[-3:]
            cpu, peak_kib = float(user) + float(system), int(peak_kib)
        else:
            cpu, peak_kib = usage.ru_utime + usage.ru_stime, usage.ru_maxrss     # Linux: KiB
    return wall, peak_kib / 1024.0, cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--keep", type=Path, default=None, help="Write (and reuse) the flight files here.")
    ap.add_argument("--generate", type=Path, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.generate is not None:
        return write_flight(args.generate, args.hours)
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        csv, ulg = folder / f"flight_{args.hours:g}h.csv", folder / f"flight_{args.hours:g}h.ulg"
        if not (csv.exists() and ulg.exists()):
            subprocess.run([sys.executable, __file__, "--generate", str(folder), "--hours", str(args.hours)],
                           check=True)
        py, zg = [sys.executable, "-c"], [sys.executable, "-m", "zgtool", "report"]
        cases = {"pandas.read_csv": py + [PANDAS, str(csv)], "zgtool report CSV": zg + [str(csv)],
                 "pyulog.ULog": py + [PYULOG, str(ulg)], "zgtool report ULog": zg + [str(ulg)]}
        runs = {k: [] for k in cases}
        for r in range(args.runs):
            for name, argv in cases.items():
                runs[name].append(run_measured(argv))
                wall, peak, cpu = runs[name][-1]
                print(f"run {r + 1}: {name:20s} {wall:7.2f} s wall {cpu:7.2f} s CPU {peak:8.0f} MB", flush=True)
        sizes_mb = csv.stat().st_size / 1e6, ulg.stat().st_size / 1e6   # before the folder is removed
    med = {k: tuple(statistics.median(x[i] for x in runs[k]) for i in range(3)) for k in cases}
    print(f"\nmedians of {args.runs} runs ({sizes_mb[0]:.0f} MB CSV, "
          f"{sizes_mb[1]:.0f} MB ULog; {os.cpu_count()} cores):")
    for name, (wall, peak, cpu) in med.items():
        print(f"  {name:20s} {wall:7.2f} s wall {cpu:7.2f} s CPU {peak:8.0f} MB peak")
    checks = [("CSV wall, zgtool / pandas", med["zgtool report CSV"][0] / med["pandas.read_csv"][0], 2.0),
              ("CSV peak memory, zgtool / pandas", med["zgtool report CSV"][1] / med["pandas.read_csv"][1], 2.5),
              ("ULog wall, zgtool / pyulog", med["zgtool report ULog"][0] / med["pyulog.ULog"][0], 1.5)]
    for label, ratio, target in checks:
        print(f"  {label:34s} {ratio:5.2f}x (target < {target:g}x): {'PASS' if ratio < target else 'FAIL'}")
    for label, a, b, i in (("ULog peak memory, zgtool / pyulog", "zgtool report ULog", "pyulog.ULog", 1),
                           ("CSV CPU time, zgtool / pandas", "zgtool report CSV", "pandas.read_csv", 2),
                           ("ULog CPU time, zgtool / pyulog", "zgtool report ULog", "pyulog.ULog", 2)):
        print(f"  {label:34s} {med[a][i] / med[b][i]:5.2f}x (no target)")


if __name__ == "__main__":
    main()
