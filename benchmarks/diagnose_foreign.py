"""`zgtool diagnose` on flights it did not simulate: the labelled foreign flights (an independent
simulator of the reference vehicle, ``../shared/foreign_flights``).

    python benchmarks/diagnose_foreign.py [DIR]

Prints one row per flight: file, label (effect and value), the effect named, its fitted
parameters with 95 % intervals (a labelled one marked "holds" or "MISSES" the label), the force
gap (noise-model units) and the trajectory gap (m/s) before -> after, the best candidate when
"none" is named, and the run time; then the number named right, the labelled parameters inside
their intervals, and the effect flights whose gap was at least halved.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from zgtool.diagnosis.select import diagnose_paths
from zgtool.vehicle import load_vehicle
from zgtool.diagnosis.labels import label_parameters as labelled



def default_dir() -> Path:
    """``shared/foreign_flights`` beside the checkout, or beside a folder holding it (worktrees)."""
    for parent in Path(__file__).resolve().parents[1:]:
        if (parent / "shared" / "foreign_flights" / "labels.json").is_file():
            return parent / "shared" / "foreign_flights"
    raise SystemExit("no shared/foreign_flights beside this checkout; give the folder")


def label_text(label: dict) -> str:
    if label["effect"] == "accel_bias":
        return "accel_bias " + ",".join(f"{b:g}" for b in label["extra"]["bias"])
    return label["effect"] + ("" if label["effect"] == "none" else f" {label['value']:g}")


def params_text(params: dict, truth: dict) -> str:
    def one(k, v):
        lo, hi = v["interval"]
        mark = "" if k not in truth else (" holds" if lo <= truth[k] <= hi else " MISSES")
        return f"{k} {v['value']:.4g} [{lo:.4g}, {hi:.4g}]{mark}"
    return "; ".join(one(k, v) for k, v in params.items() if v.get("identified", True))


def traj_text(before, after) -> str:
    return "-" if before is None else f"{before:.3g} -> {after:.3g}"


def main() -> None:
    folder = Path(sys.argv[1]) if len(sys.argv) > 1 else default_dir()
    labels = json.loads((folder / "labels.json").read_text())
    veh = load_vehicle()
    right, held, halved = 0, [], []
    print(f"{'file':24s} {'label':26s} {'named':18s} {'force gap':>16s} {'traj gap m/s':>16s}  parameters")
    for name, label in sorted(labels.items()):
        t0 = time.perf_counter()
        r = diagnose_paths(veh, [folder / name])
        wall = time.perf_counter() - t0
        right += r.effect == label["effect"]
        truth = labelled(label) if r.effect == label["effect"] else {}
        held += [r.parameters[k]["interval"][0] <= v <= r.parameters[k]["interval"][1] for k, v in truth.items()]
        if label["effect"] != "none":
            halved.append(r.gap_after <= 0.5 * r.gap_before)
        extra = ""
        if len(r.effects) > 1:
            extra = "  (then found in turn: " + ", ".join(e["effect"] for e in r.effects[1:]) + ")"
        if r.effect == "none" and r.stopped.get("effect"):
            extra = f"  (best {r.stopped['effect']}: {r.stopped.get('why', '')})"
        print(f"{name:24s} {label_text(label):26s} {r.effect:18s} {r.gap_before:7.3g} -> {r.gap_after:<6.3g} "
              f"{traj_text(r.gap_before_trajectory, r.gap_after_trajectory):>16s}  {params_text(r.parameters, truth)}"
              f"{extra}  [{wall:.1f} s]", flush=True)
    print(f"named right: {right}/{len(labels)}; labelled parameters inside their 95 % interval: "
          f"{sum(held)}/{len(held)}; gap at least halved: {sum(halved)}/{len(halved)} effect flights")


if __name__ == "__main__":
    main()
