"""``zgtool size``: bang-coast-bang sizing and the optimal 1-D trajectory (seed, Requirement based Sizing)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape
from rich.table import Table

from zgtool.cli.common import JsonOpt, VehicleOpt, console, handle_errors, load_vehicle_opt, write_json_opt
from zgtool.cli.guards import check_outputs, vehicle_inputs
from zgtool.cli.options import bounded, sweep_spec

#: Wall time of one sweep point (one 1-D trajectory solve, s), a generous figure for a shared
#: 2-core machine; it sizes the estimate a huge N is refused with.
_POINT_S = 0.05

_ROWS = (  # (JSON key, label, format)
    ("microgravity_time_s", "microgravity time (s)", ".3f"),
    ("microgravity_time_thrust_limited_s", "  of it holdable with available thrust (s)", ".3f"),
    ("vacuum_limit_s", "vacuum limit 2 sqrt(2(apex-park)/g) (s)", ".3f"),
    ("boost_end_s", "boost end (s)", ".3f"), ("boost_end_altitude_m", "  altitude (m)", ".2f"),
    ("boost_end_speed_mps", "  speed (m/s)", ".2f"), ("apex_time_s", "apex (s)", ".3f"),
    ("apex_m", "  altitude (m)", ".2f"), ("brake_start_s", "brake start (s)", ".3f"),
    ("brake_start_altitude_m", "  altitude (m)", ".2f"), ("brake_start_speed_mps", "  speed (m/s)", ".2f"),
    ("stop_s", "stop at park (s)", ".3f"), ("max_speed_mps", "max speed (m/s)", ".2f"),
    ("peak_boost_accel_g", "peak boost acceleration (g)", ".2f"),
    ("peak_brake_accel_g", "peak brake deceleration (g)", ".2f"),
    ("peak_load_factor_g", "peak load factor (g)", ".2f"),
    ("static_thrust_to_weight", "static thrust / weight (momentum theory x 0.7)", ".2f"),
    ("coast_thrust_needed_max_n", "coast: max thrust to cancel drag (N)", ".1f"),
    ("coast_thrust_available_at_worst_n", "coast: thrust available there (N)", ".1f"),
)


def register(app) -> None:
    app.command("size")(size_command)


def _table(d: dict, title: str) -> Table:
    table = Table(title=title)
    table.add_column("figure")
    table.add_column("value", justify="right")
    for key, label, fmt in _ROWS:
        table.add_row(label, format(d[key], fmt))
    for key in ("meets_4s", "meets_5s", "mass_ok", "coast_thrust_ok"):
        table.add_row(key, "yes" if d[key] else "NO")
    return table


def _sweep_paths(out: Path, name: str) -> tuple[Path, Path]:
    return out / f"sweep_{name}.csv", out / f"sweep_{name}.png"


def _write_sweep(sweep, out: Path, vacuum_limit_s: float) -> list[Path]:
    from zgtool.figures import save_figure
    from zgtool.io.atomic import write_text
    from zgtool.sizing.plot import sweep_figure

    csv_path, png_path = _sweep_paths(out, sweep.spec.name)
    write_text(csv_path, sweep.to_pandas().to_csv(index=False))
    save_figure(sweep_figure(sweep, vacuum_limit_s=vacuum_limit_s), png_path)
    best = sweep.best()
    console.print(f"sweep {escape(sweep.spec.name)}: {len(sweep.rows)} points"
                  + (f", best {best['microgravity_time_s']:.3f} s at {best['value']:g}" if best else ", none feasible"))
    return [csv_path, png_path]


@handle_errors
def size_command(
        vehicle: VehicleOpt = None,
        json: JsonOpt = None,
        out: Annotated[Path, typer.Option("--out", help="Folder for outputs not given a path.",
                                          file_okay=False)] = Path("reports/size"),
        profiles: Annotated[Optional[Path], typer.Option(
            "--profiles", dir_okay=False,
            help="CSV of t_s, altitude_m, speed_mps (vertical, up +), thrust_n (all rotors), phase; "
                 "default OUT/profiles.csv.")] = None,
        plot: Annotated[Optional[Path], typer.Option(
            "--plot", dir_okay=False, help="PNG of altitude, speed and thrust against time; "
                                           "default OUT/trajectory.png.")] = None,
        sweep: Annotated[Optional[str], typer.Option(
            "--sweep", callback=sweep_spec(10_000, _POINT_S), help="Trade study NAME=LO:HI:N in the number's own SI unit, e.g. airframe.mass_kg=5:20:16 "
                            "(N values from LO to HI); writes OUT/sweep_NAME.csv and .png.")] = None,
        step_s: Annotated[float, typer.Option("--step-s", help="RK4 integration step (s).",
                                              callback=bounded(1e-4, 0.1))] = 0.01,
) -> None:
    """Size the vehicle: the optimal bang-coast-bang vertical trajectory of the seed's 1-D model
    (max thrust to the 0-g parabola under the ceiling, coast, max braking to rest at the park
    altitude), its microgravity time (s) against the 4 s and 5 s requirements and the 25 kg limit."""
    from zgtool.figures import figure_format, save_figure
    from zgtool.io.atomic import write_text
    from zgtool.sizing import size
    from zgtool.sizing.plot import trajectory_figure

    veh = load_vehicle_opt(vehicle)
    json = json if json is not None else out / "size.json"
    profiles = profiles if profiles is not None else out / "profiles.csv"
    plot = plot if plot is not None else out / "trajectory.png"
    outputs = [("--json", json), ("--profiles", profiles), ("--plot", plot)]
    if sweep is not None:
        from zgtool.sizing.sweep import parse_sweep

        csv_path, png_path = _sweep_paths(out, parse_sweep(sweep, veh).name)
        outputs += [("--sweep CSV", csv_path), ("--sweep figure", png_path)]
    check_outputs([vehicle, *vehicle_inputs(veh)], outputs)
    figure_format(plot)   # an unknown suffix is refused before any work
    report = size(veh, sweep=sweep, step_s=step_s)
    d = report.result.to_dict()
    console.print(_table(d, f"zgtool size: {escape(veh.source)}"))
    write_text(profiles, report.result.to_pandas().to_csv(index=False))
    save_figure(trajectory_figure(report.result), plot)
    written = [json, profiles, plot]
    if report.sweep is not None:
        written += _write_sweep(report.sweep, out, d["vacuum_limit_s"])
    write_json_opt(json, report.to_dict())
    findings = report.result.findings()
    for line in findings:
        text = escape(line)
        console.print(f"[bold red]{text}[/]" if line.startswith("requirement") else f"[yellow]warning: {text}[/]")
    if not any(f.startswith("requirement") for f in findings):
        console.print(f"requirements met: {d['microgravity_time_s']:.2f} s of microgravity (4 s and 5 s asked), "
                      f"mass {d['mass_kg']:g} kg (limit {d['mass_limit_kg']:g} kg)")
    console.print("wrote " + escape(", ".join(str(p) for p in written)))
