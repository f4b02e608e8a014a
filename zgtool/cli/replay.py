"""``zgtool simulate --replay LOG``: drive the model with the log's own states and servo commands
and compare with what was measured (numerics in zgtool.diagnosis.replay)."""

from __future__ import annotations

from pathlib import Path

from rich.markup import escape
from rich.table import Table

from zgtool.cli.common import console, write_json_opt


def replay_command(vehicle, log_path: Path, out_dir: Path, json_path: Path | None, overwrite: bool = False) -> None:
    """The caller (simulate) has checked the outputs against the inputs (zgtool.cli.guards)."""
    from zgtool.diagnosis.plots import replay_figure
    from zgtool.diagnosis.replay import replay_summary
    from zgtool.figures import save_figure
    from zgtool.io import read_log
    from zgtool.io.atomic import atomic_dir, write_json

    out_dir = Path(out_dir)
    report, summary = replay_summary(read_log(log_path), vehicle)
    with atomic_dir(out_dir, replace=overwrite) as tmp:
        write_json(tmp / "replay.json", summary)
        title = f"force replay of {log_path} ({vehicle.source})".replace("$", r"\$")   # '$' is not mathtext
        save_figure(replay_figure(report, title), tmp / "replay.png")
    write_json_opt(json_path, summary)
    _print(summary, log_path)
    console.print(f"wrote {escape(str(out_dir))}/ (replay.json, replay.png)")


#: Short column names for the mission phases (the 80-column table).
PHASE_ABBREV = {"microgravity": "0-g", "countdown": "count", "braking": "brake", "manual": "man."}


def _short(value: float) -> str:
    """At most five characters: two significant digits, a power of ten below 0.01."""
    if value != 0.0 and abs(value) < 0.01:
        return f"{value:.0e}".replace("e-0", "e-")
    return f"{value:.2g}"


def _print(summary: dict, log_path: Path) -> None:
    # Whole flight: NRMSE, VAF and time in tolerance; per phase the NRMSE only, so the table
    # reads at 80 columns (the JSON has every figure per phase).
    table = Table(title=f"force replay of {escape(str(log_path))} (per phase: NRMSE)")
    phases = [p for p in dict.fromkeys(p for sig in summary["signals"].values() for p in sig) if p != "all"]
    for col in ("signal", "NRMSE", "VAF %", "in tol.", *(PHASE_ABBREV.get(p, p) for p in phases)):
        table.add_column(col, justify="left" if col == "signal" else "right")
    for name, by_phase in summary["signals"].items():
        whole = by_phase.get("all")
        head = ["-"] * 3 if whole is None else [_short(whole["nrmse"]), f"{whole['vaf_pct']:.0f}",
                                                 f"{whole['time_in_tolerance']:.2f}"]
        cells = ["-" if by_phase.get(p) is None else _short(by_phase[p]["nrmse"]) for p in phases]
        table.add_row(name, *head, *cells)
    console.print(table)
    tr = summary["trajectory_replay"]
    if tr["windows"]:
        console.print(f"trajectory replay: {tr['windows']} open-loop windows of {tr['window_s']:g} s, velocity error "
                      f"RMS {tr['vel_error_rms_mps']:.3g} m/s, max {tr['vel_error_max_mps']:.3g} m/s")
    console.print(f"servo fault detector: {escape(str(summary['fault_detector']))}")
    if summary.get("bridged_samples"):
        console.print(f"missing samples bridged before filtering: {summary['bridged_samples']}")
