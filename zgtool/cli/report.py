"""``zgtool report``: microgravity quality of any flight (how long, at what level, how clean)."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Annotated, List, Optional

import typer
from rich.markup import escape
from rich.table import Table

from zgtool.cli.common import JsonOpt, VehicleOpt, console, handle_errors, load_vehicle_opt, write_json_opt
from zgtool.cli.guards import check_outputs, vehicle_inputs
from zgtool.cli.options import bounded
from zgtool.errors import ZgtoolError


class AccUnit(str, Enum):
    mps2 = "mps2"
    g = "g"
    mg = "mg"


class TimeUnit(str, Enum):
    s = "s"
    ms = "ms"
    us = "us"


def register(app) -> None:
    app.command("report")(report_command)


@handle_errors
def report_command(
    logs: Annotated[List[Path], typer.Argument(help="Flight log(s): SPEC 4.1 CSV, PX4 ULog (.ulg), or a foreign "
                                               "accelerometer table with --time-col/--acc-cols/--acc-unit.",
                                               dir_okay=False, show_default=False, metavar="LOG")],
    compare: Annotated[bool, typer.Option("--compare", help="Put the logs side by side with their repeatability "
                                          "(median and spread); implied by several LOGs.")] = False,
    threshold_g: Annotated[Optional[float], typer.Option("--threshold-g", callback=bounded(0, 10, lo_open=True), help="Level threshold in g "
                           "(default: the vehicle's mission.microgravity_threshold_g, 1e-3).")] = None,
    lowpass_hz: Annotated[float, typer.Option("--lowpass-hz", callback=bounded(1e-2, 1e5, zero_ok=True), help="Zero-phase Butterworth low-pass cutoff in Hz "
                          "applied before the level is taken; 0 disables it.")] = 5.0,
    required_s: Annotated[Optional[float], typer.Option("--required-s", callback=bounded(0, 3600, lo_open=True), help="Required window duration in s "
                          "(default: the vehicle's mission.required_duration_s, 4 s); 4 s and 5 s (seed) "
                          "are judged as well.")] = None,
    time_col: Annotated[Optional[str], typer.Option("--time-col", help="Foreign table: time column, in s: "
                        "header name, or number counted from 1 (column 1 is the first; default 1).")] = None,
    acc_cols: Annotated[Optional[str], typer.Option("--acc-cols", help="Foreign table: the X,Y,Z acceleration "
                        "columns: names, or numbers counted from 1, comma-separated (default 2,3,4).")] = None,
    acc_unit: Annotated[Optional[AccUnit], typer.Option("--acc-unit", help="Foreign table: acceleration unit, "
                        "m/s^2 (mps2), g or milli-g (mg); default: the column names' unit, else the one the "
                        "data read 1 g at rest in (said). A unit the data contradict is refused.")] = None,
    time_unit: Annotated[Optional[TimeUnit], typer.Option("--time-unit", help="Foreign table: time column unit "
                         "(s, ms, us); default: the column name's, else s unless the sample interval says "
                         "otherwise (said). Checked on the sample interval.")] = None,
    max_gap_s: Annotated[float, typer.Option("--max-gap-s", callback=bounded(0, 3600, lo_open=True), help="Sample gaps longer than this (s) split the "
                         "flight: no window spans them, the filter does not run across them; shorter gaps are "
                         "bridged and counted in each window's missing time.")] = 0.25,
    start_s: Annotated[Optional[float], typer.Option("--start-s", callback=bounded(-1e12, 1e12), help="Score data from this time (s) on.")] = None,
    end_s: Annotated[Optional[float], typer.Option("--end-s", callback=bounded(-1e12, 1e12), help="Score data up to this time (s).")] = None,
    json: JsonOpt = None,
    html: Annotated[Optional[Path], typer.Option("--html", help="Write a self-contained HTML report (figures "
                    "embedded; opens offline and on a phone).", dir_okay=False)] = None,
    no_figures: Annotated[bool, typer.Option("--no-figures", help="With --html: the page without its figures "
                          "(tables and verdicts only); the JSON is the same.")] = False,
    vehicle: VehicleOpt = None,
) -> None:
    """Score the microgravity of a flight: windows under the threshold, the best level held for the
    required duration, noise floor, transients, hypergravity, one-third-octave bands; pass/fail in words."""
    from zgtool.report.result import build_report

    if compare and len(logs) < 2:
        raise ZgtoolError("--compare: needs at least two logs")
    veh = load_vehicle_opt(vehicle)
    check_outputs([*logs, vehicle, *vehicle_inputs(veh)], [("--json", json), ("--html", html)])
    result = build_report(logs, vehicle=veh, threshold_g=threshold_g, lowpass_hz=lowpass_hz,
                          required_s=required_s, time_col=time_col, acc_cols=acc_cols,
                          acc_unit=None if acc_unit is None else acc_unit.value,
                          time_unit=None if time_unit is None else time_unit.value,
                          max_gap_s=max_gap_s, start_s=start_s, end_s=end_s)
    if len(result.flights) > 1:
        _print_comparison(result)
    for flight in result.flights:
        _print_flight(flight)
    write_json_opt(json, result.to_dict())
    if html is not None:
        from zgtool.report.html import write_html

        write_html(result, html, figures=not no_figures)
        console.print(f"HTML report written to {escape(str(html))}")


def _print_flight(a) -> None:
    from zgtool.report.microgravity import claim_level
    from zgtool.report.transients import peak_label

    s = a.score
    table = Table(title=f"Microgravity: {escape(str(a.source))}")
    table.add_column("figure of merit")
    table.add_column("value", justify="right")
    lw = "" if s.longest_window is None else f"  ({s.longest_window[0]:.3f} to {s.longest_window[1]:.3f} s)"
    rows = [("longest window under threshold", f"{s.longest_window_s:.3f} s{lw}"),
            ("threshold", f"{s.threshold_g:.3g} g"),
            (f"best level held {s.required_s:g} s", claim_level(s.best_level_g_for_required_s, s.noise_floor_g)),
            ("total time under threshold", f"{s.total_under_threshold_s:.3f} s in {len(s.windows)} windows"),
            ("accelerometer scored", SENSOR_NAMES[a.accelerometer]),
            ("noise floor", _floor_text(a)),
            ("low-pass", f"{s.lowpass_hz:g} Hz zero-phase" if s.lowpass_hz else "none"),
            ("sample gaps", _gap_text(s))]
    if s.longest_window is not None and s.longest_window_missing_s():
        rows.append(("missing inside the longest window", f"{s.longest_window_missing_s():.3f} s (bridged)"))
    for ax, d in s.per_axis.items():
        rows.append((f"axis {ax} longest window", f"{d['longest_window_s']:.3f} s"))
    for phase in ("boost", "braking"):
        p = s.hypergravity.get(phase)
        if p is not None:
            rows.append((peak_label(phase, s.hypergravity.get("basis")), f"{p['peak_g']:.3g} g at {p['t_s']:.3f} s"))
    for name, tr in (("entry", s.entry), ("exit", s.exit)):
        if tr is not None and tr["settling_time_s"] is not None:
            rows.append((f"{name} settling time", f"{tr['settling_time_s']:.3f} s"))
    for key, value in rows:
        table.add_row(key, value)
    console.print(table)
    for r in s.requirements:
        style = "yellow" if r["passed"] is None else ("green" if r["passed"] else "red")
        console.print(f"[{style}]{escape(r['verdict'])}[/{style}]")
    console.print(requirement_line(a))
    for note in a.notes:
        console.print(f"[yellow]warning:[/yellow] {escape(note)}")


SENSOR_NAMES = {"payload": "payload accelerometer (payload_acc_*)", "imu": "main accelerometer (acc_*)"}


def _floor_text(a) -> str:
    spec = "" if a.noise_floor_vehicle_g is None else \
        f"; {a.noise_floor_vehicle_g:.2g} g (vehicle {'payload' if a.accelerometer == 'payload' else 'IMU'} spec)"
    return f"{a.score.noise_floor_g:.2g} g (log){spec}"


def requirement_line(a) -> str:
    """The seed's requirement in one line (abstract: at least 4 s at 1e-3 g; SPEC 2)."""
    s = a.score
    return (f"{s.required_s:.1f} s required at {s.threshold_g:g} g: held {s.longest_window_s:.2f} s "
            f"(measured, {SENSOR_NAMES[a.accelerometer].split(' (')[0]})")


def _gap_text(s) -> str:
    g = s.gaps
    if not g["count"]:
        return "none"
    split = f"; {len(g['split_at'])} over {g['max_gap_s']:g} s split the flight" if g["split_at"] else ""
    unscored = f"; {len(g['unscored'])} stretch(es) too short to filter left out" if g["unscored"] else ""
    return f"{g['count']}, longest {g['longest_s']:.3f} s, {g['missing_s']:.3f} s missing{split}{unscored}"


def _print_comparison(result) -> None:
    from zgtool.report.compare import LABELS

    cmp = result.comparison
    vals, rep = cmp.values(), cmp.repeatability()
    table = Table(title="Flights side by side (repeatability)")
    table.add_column("figure of merit", no_wrap=True)
    for k in range(len(result.flights)):
        table.add_column(f"#{k + 1}", justify="right")
    for stat in ("median", "range", "IQR"):
        table.add_column(stat, justify="right")
    fmt = lambda v: "-" if v is None else f"{v:.3g}"  # noqa: E731
    for name, values in vals.items():
        r = rep[name]
        table.add_row(LABELS[name], *[fmt(v) for v in values], fmt(r["median"]), fmt(r["range"]), fmt(r["iqr"]))
    console.print(table)
    for k, f in enumerate(result.flights):
        console.print(f"#{k + 1}: {escape(str(f.source))}")
