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


def _print(summary: dict, log_path: Path) -> None:
    table = Table(title=f"force replay of {escape(str(log_path))}: NRMSE / VAF % / time in tolerance")
    phases = list(dict.fromkeys(p for sig in summary["signals"].values() for p in sig))
    table.add_column("signal")
    for p in phases:
        table.add_column(p, justify="right")
    for name, by_phase in summary["signals"].items():
        cells = []
        for p in phases:
            m = by_phase.get(p)
            cells.append("-" if m is None else f"{m['nrmse']:.3g} / {m['vaf_pct']:.1f} / {m['time_in_tolerance']:.2f}")
        table.add_row(name, *cells)
    console.print(table)
    tr = summary["trajectory_replay"]
    if tr["windows"]:
        console.print(f"trajectory replay: {tr['windows']} open-loop windows of {tr['window_s']:g} s, velocity error "
                      f"RMS {tr['vel_error_rms_mps']:.3g} m/s, max {tr['vel_error_max_mps']:.3g} m/s")
    console.print(f"servo fault detector: {escape(str(summary['fault_detector']))}")
    if summary.get("bridged_samples"):
        console.print(f"missing samples bridged before filtering: {summary['bridged_samples']}")
