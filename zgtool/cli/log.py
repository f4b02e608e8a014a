"""``zgtool log``: inspect a flight log (``info``) and convert between CSV and ULog (``convert``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape
from rich.table import Table

from zgtool.cli.common import JsonOpt, VehicleOpt, console, handle_errors, load_vehicle_opt, write_json_opt
from zgtool.cli.guards import check_outputs, vehicle_inputs

log_app = typer.Typer(help="Flight logs (CSV, SPEC 4.1; PX4 ULog, SPEC 4.2): summarise and convert.",
                      no_args_is_help=True)

LogArg = Annotated[Path, typer.Argument(help="Flight log: .csv (SPEC 4.1) or .ulg (PX4 ULog).", dir_okay=False)]


def register(app) -> None:
    app.add_typer(log_app, name="log")


def _fmt(value, spec: str = ".4g") -> str:
    return "-" if value is None else format(value, spec)


@log_app.command("info")
@handle_errors
def info_command(file: LogArg, vehicle: VehicleOpt = None, json: JsonOpt = None) -> None:
    """Duration (s), sample rates (Hz) per channel and topic, sample gaps (steps over 1.5x the
    median interval: count, longest, time missing), channels present / incomplete /
    lacking per purpose (report, replay, diagnose, faults, geofence), modes with seconds spent in
    each, and for a ULog the topics read. Servo commands (us) are checked against the vehicle's
    command range."""
    from zgtool.io.loginfo import log_info

    veh = load_vehicle_opt(vehicle)
    check_outputs([file, vehicle, *vehicle_inputs(veh)], [("--json", json)])
    s = log_info(file, veh)
    console.print(f"[bold]{escape(str(s.source))}[/bold]  format {s.format}, {s.samples} samples, "
                  f"{s.duration_s:.3f} s (t_s {s.t_start_s:.3f} .. {s.t_end_s:.3f}), time base {s.rate_hz:.2f} Hz")
    table = Table(title="Channels")
    for col, just in (("channel", "left"), ("source", "left"), ("rate Hz", "right"), ("valid %", "right"),
                      ("first s", "right"), ("last s", "right")):
        table.add_column(col, justify=just)
    for c in s.channels:
        table.add_row(escape(c.name), escape(c.source), _fmt(c.rate_hz, ".1f"), f"{100 * c.valid_fraction:.1f}",
                      _fmt(c.first_s, ".3f"), _fmt(c.last_s, ".3f"))
    console.print(table)
    g = s.gaps
    if g.get("count"):
        console.print(f"[yellow]sample gaps:[/yellow] {g['count']} (steps over {g['gap_factor']:g}x the median "
                      f"{1e3 * g['median_step_s']:.3g} ms), longest {g['longest_s']:.3f} s, "
                      f"{g['missing_s']:.3f} s missing in all")
    else:
        console.print("sample gaps: none")
    purposes = Table(title="Purposes (SPEC 4.1)")
    for col in ("purpose", "ready", "lacking", "incomplete (NaN)"):
        purposes.add_column(col)
    for p in s.purposes:
        purposes.add_row(p.purpose, "yes" if p.ready else "[red]no[/red]", escape(", ".join(p.lacking) or "-"),
                         escape(", ".join(p.incomplete) or "-"))
    console.print(purposes)
    modes = ", ".join(f"{m} {sec:.2f} s" for m, sec in s.modes) or "none"
    console.print(f"modes: {escape(modes)}" + (f"  [dim]({escape(s.mode_source)})[/dim]" if s.mode_source else ""))
    if s.nav_states:
        console.print("PX4 nav_state: " + escape(", ".join(f"{k}={v}" for k, v in s.nav_states.items())))
    if s.topics_used:
        console.print("topics: " + escape(", ".join(f"{g}<-{t}" for g, t in s.topics_used.items())))
    if s.servo_check:
        sc = s.servo_check
        console.print(f"servo commands {_fmt(sc['min_us'], '.0f')}..{_fmt(sc['max_us'], '.0f')} us; "
                      f"{100 * sc['fraction_outside']:.1f} % outside the vehicle range "
                      f"{sc['command_range_us'][0]:.0f}..{sc['command_range_us'][1]:.0f} us")
    for note in s.notes:
        console.print(f"[yellow]note:[/yellow] {escape(note)}")
    write_json_opt(json, s.to_dict())


@log_app.command("convert")
@handle_errors
def convert_command(
        input: LogArg,
        output: Annotated[Path, typer.Argument(help="Output log: .csv or .ulg (format by extension).",
                                               dir_okay=False)],
        vehicle: VehicleOpt = None,
        json: JsonOpt = None) -> None:
    """Convert a flight log between CSV and ULog (also CSV->CSV, ULog->ULog), by extension.
    ULog values are float32 and times integer microseconds. Never overwrites the input.
    (--vehicle is validated, as by every command; the conversion itself does not depend on it.)"""
    from zgtool.io.loginfo import convert_log

    veh = load_vehicle_opt(vehicle)
    check_outputs([input, vehicle, *vehicle_inputs(veh)], [("OUTPUT", output), ("--json", json)])
    r = convert_log(input, output)
    console.print(f"wrote {escape(str(r.output))}: {r.samples} samples, {r.duration_s:.3f} s, "
                  f"{len(r.channels)} channels{', modes' if r.has_mode else ''}")
    write_json_opt(json, r.to_dict())
