"""``zgtool vehicle``: print the vehicle in use with its derived figures."""

from __future__ import annotations

from rich.markup import escape
from rich.table import Table

from zgtool.cli.common import JsonOpt, VehicleOpt, console, handle_errors, load_vehicle_opt, write_json_opt
from zgtool.cli.guards import check_outputs, vehicle_inputs


def register(app) -> None:
    app.command("vehicle")(vehicle_command)


@handle_errors
def vehicle_command(vehicle: VehicleOpt = None, json: JsonOpt = None) -> None:
    """Print the vehicle in use (SI units) and its derived figures: hover thrust per rotor,
    static thrust-to-weight, hover servo command from the stand curve."""
    from zgtool.vehicle.derived import derived_figures, vehicle_to_dict

    veh = load_vehicle_opt(vehicle)
    check_outputs([vehicle, *vehicle_inputs(veh)], [("--json", json)])
    figures = derived_figures(veh)
    table = Table(title=f"Vehicle: {escape(veh.source)}")
    table.add_column("section")
    table.add_column("key")
    table.add_column("value", justify="right")
    for section, values in vehicle_to_dict(veh).items():
        for key, value in (values.items() if isinstance(values, dict) else ()):
            table.add_row(section, key, escape(str(value)))
    for key, value in figures.items():
        table.add_row("derived", key, f"{value:.6g}" if isinstance(value, float) else str(value))
    console.print(table)
    write_json_opt(json, {**vehicle_to_dict(veh), "derived": figures})
