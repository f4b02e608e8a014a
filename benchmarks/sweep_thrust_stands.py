"""Sweep of the static thrust fit over public stand files: ``python benchmarks/sweep_thrust_stands.py``.

Reads every RCbenchmark stand file of ``../shared/data/real/thrust/rcbenchmark_strawson/rawdata``
(208 files, 11 commands each; SOURCES.md there) or the folder given as the first argument, fits
each with ``zgtool.sysid.thrust.fit_stand`` and prints: how many fit (and why the others were
refused), the models chosen, how many chose more parameters than half their distinct commands,
the invertible range against the data's range (the ends the measured thrust rises to:
``thrust_select.rising_ends``), and the peak error (fit against the highest measured level mean,
in % of it). ``--verbose`` prints one line per file.
"""

from __future__ import annotations

import collections
import sys
import time
from pathlib import Path

import numpy as np

from zgtool.errors import ZgtoolError
from zgtool.sysid import stand_io, thrust
from zgtool.sysid.thrust_select import END_TOLERANCE, rising_ends

DEFAULT = Path(__file__).resolve().parents[2] / "shared/data/real/thrust/rcbenchmark_strawson/rawdata"
RCB = dict(command_col="ESC signal (µs)", thrust_col="Thrust (gf)", thrust_unit="gf")


def one_file(path: Path) -> dict:
    stand = stand_io.read_stand(path, **RCB)
    x, y = stand.command_us, stand.thrust_n
    try:
        fit = thrust.fit_stand(stand)
    except ZgtoolError as exc:
        return {"file": path.name, "refused": str(exc).split(": ", 1)[-1][:60]}
    bottom, peak, spacing = rising_ends(x, y)
    lo, hi = fit.invertible_range_us
    levels = np.unique(x)
    peak_mean = float(np.mean(y[x == peak]))
    chosen = next(s for s in fit.details["cv_scores"] if s["chosen"])
    return {"file": path.name, "model": fit.model, "n_params": chosen["n_params"], "n_levels": levels.size,
            "range": (lo, hi), "data": (float(x.min()), float(x.max())), "tolerance": END_TOLERANCE * spacing,
            "bottom_loss_us": 0.0 if bottom is None else max(0.0, lo - bottom),
            "top_loss_us": max(0.0, peak - hi), "rises_to_top": peak == levels[-1],
            "peak_error_pct": 100 * abs(float(fit.thrust_n(peak)) - peak_mean) / abs(peak_mean)}


def _summary(rows: list[dict], wall_s: float) -> None:
    ok = [r for r in rows if "refused" not in r]
    print(f"files: {len(rows)}, fitted: {len(ok)}, refused: {len(rows) - len(ok)} ({wall_s:.1f} s)")
    for r in rows:
        if "refused" in r:
            print(f"  refused {r['file']}: {r['refused']}")
    print("models chosen:", dict(collections.Counter(r["model"] for r in ok).most_common()))
    flexible = [r for r in ok if r["n_params"] > r["n_levels"] // 2]
    print(f"more parameters than half the distinct commands: {len(flexible)} "
          f"({dict(collections.Counter(r['model'] for r in flexible))})")
    for end, key in (("top", "top_loss_us"), ("bottom", "bottom_loss_us")):
        short = sorted(r[key] for r in ok if r[key] > r["tolerance"])
        span = f", {short[0]:.1f} to {short[-1]:.1f} us" if short else ""
        print(f"invertible range short of the {end} the data rise to: {len(short)} files{span}")
    full = sum(r["range"] == r["data"] for r in ok)
    top = [r for r in ok if r["rises_to_top"]]
    print(f"invertible range = whole data range: {full} of {len(ok)}; data rise to the top in "
          f"{len(top)}, of which the range reaches it in {sum(r['top_loss_us'] <= r['tolerance'] for r in top)}")
    cover = np.array([(r["range"][1] - r["range"][0]) / (r["data"][1] - r["data"][0]) for r in ok])
    print(f"invertible share of the data range: median {np.median(cover):.3f}, min {cover.min():.3f}")
    peak = np.array([r["peak_error_pct"] for r in ok])
    worst = ok[int(np.argmax(peak))]
    print(f"peak error (% of the highest level mean): median {np.median(peak):.2f}, "
          f"95th percentile {np.percentile(peak, 95):.2f}, max {peak.max():.2f} ({worst['file']})")


def main(argv: list[str]) -> None:
    verbose = "--verbose" in argv
    folder = Path(next((a for a in argv if not a.startswith("--")), DEFAULT))
    files = sorted(folder.glob("*.csv"))
    if not files:
        sys.exit(f"no stand files in {folder}")
    t0 = time.perf_counter()
    rows = [one_file(p) for p in files]
    wall_s = time.perf_counter() - t0
    if verbose:
        for r in rows:
            print(r)
    _summary(rows, wall_s)


if __name__ == "__main__":
    main(sys.argv[1:])
