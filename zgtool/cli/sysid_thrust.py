"""``zgtool sysid thrust STAND``: fit and invert the static thrust curve of one rotor."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape
from rich.table import Table

from zgtool.cli.common import JsonOpt, VehicleOpt, console, handle_errors, load_vehicle_opt, write_json_opt
from zgtool.cli.guards import check_outputs, vehicle_inputs
from zgtool.cli.options import bounded


class ThrustUnit(str, Enum):
    N = "N"
    gf = "gf"
    kgf = "kgf"


class TorqueUnit(str, Enum):
    Nm = "Nm"
    Nmm = "Nmm"
    kgfcm = "kgfcm"
    ozfin = "ozfin"


def register(sysid_app) -> None:
    sysid_app.command("thrust")(thrust_command)


def _summary(d: dict, title: str) -> Table:
    table = Table(title=title)
    table.add_column("figure")
    table.add_column("value", justify="right")
    lo, hi = d["invertible_range_us"]
    t_lo, t_hi = d["thrust_range_n"]
    rows = [("model (by grouped K-fold CV, one-SE rule)", d["model"]),
            ("thrust rmse (N)", f"{d['rmse_n']:.4g}"),
            ("largest residual (N) at command (us)",
             f"{d['thrust_residuals']['max_abs']:.3g} at {d['thrust_residuals']['max_abs_at_command_us']:.0f}"),
            ("invertible range (us)", f"{lo:.1f} .. {hi:.1f}"),
            ("thrust over that range (N)", f"{t_lo:.3f} .. {t_hi:.3f}"),
            ("stand points (layout)", f"{d['stand']['n_points']} ({d['stand']['layout']})"),
            ("inverse table points", str(d["inverse_points"])),
            ("inverse interpolation error (of thrust range)",
             f"{100 * d['inverse_interpolation_error_of_range']:.2g} %"),
            ("stand data through inverse: max error", f"{100 * d['linearity']['max_abs_error_of_range']:.3g} % of range")]
    if d.get("torque_model"):
        rows.append(("torque model, rmse (N m)", f"{d['torque_model']}, {d['torque_rmse_nm']:.4g}"))
    hyst = d.get("thrust_hysteresis")
    if hyst:
        rows.append(("hysteresis up-down: mean, max |diff| (N)",
                     f"{hyst['mean_up_minus_down']:+.3g}, {hyst['max_abs']:.3g} at {hyst['max_at_command_us']:.0f} us"))
    veh = d.get("vehicle")
    if veh:
        note = "" if veh["hover_inside_range"] else " (hover thrust outside the curve: clipped)"
        rows.append(("hover command per rotor (us)", f"{veh['hover_command_us']:.1f}{note}"))
    for row in rows:
        table.add_row(*row)
    return table


def _cv_table(scores: list[dict]) -> Table:
    table = Table(title="cross-validation (best of each family; all in the JSON)")
    for col in ("candidate", "params", "CV rmse (N)", "chosen"):
        table.add_column(col, justify="left" if col == "candidate" else "right")
    for s in scores:
        if s["family_choice"]:
            rmse = "-" if s["cv_rmse"] is None else f"{s['cv_rmse']:.4g}"
            table.add_row(s["name"], str(s["n_params"]), rmse, "yes" if s["chosen"] else "")
    return table


@handle_errors
def thrust_command(
        stand: Annotated[Path, typer.Argument(help="Stand table (comma, semicolon, tab or whitespace "
                                                   "separated, header row): command_us, thrust_n[, torque_nm, rpm], "
                                                   "or a foreign export (RCbenchmark) named with the column options.",
                                              dir_okay=False)],
        vehicle: VehicleOpt = None,
        json: JsonOpt = None,
        inverse: Annotated[Optional[Path], typer.Option(
            "--inverse", dir_okay=False, help="Write CSV thrust_n,command_us (N, us), strictly increasing over "
                                              "the invertible range.")] = None,
        fit_out: Annotated[Optional[Path], typer.Option(
            "--fit-out", dir_okay=False, help="Write the fit file a vehicle TOML can name as "
                                              "[thrust_curve] fit_json.")] = None,
        plot: Annotated[Optional[Path], typer.Option(
            "--plot", dir_okay=False, help="Figure (PNG): data, fit, residuals, inverse, linearity; default "
                                           "beside --json, else reports/sysid_thrust/STAND.png.")] = None,
        no_plot: Annotated[bool, typer.Option("--no-plot", help="Write no figure.")] = False,
        command_col: Annotated[Optional[str], typer.Option(
            "--command-col", help="Command column (PWM us): header name, or number counted from 1; "
                            "default command_us.")] = None,
        thrust_col: Annotated[Optional[str], typer.Option(
            "--thrust-col", help="Thrust column (unit: --thrust-unit): name, or number counted from 1; "
                           "default thrust_n.")] = None,
        torque_col: Annotated[Optional[str], typer.Option(
            "--torque-col", help="Torque column (unit: --torque-unit): name, or number counted from 1; "
                           "default torque_nm if present.")] = None,
        rpm_col: Annotated[Optional[str], typer.Option("--rpm-col", help="Rotor speed column (rpm): name, or "
                                                                       "number counted from 1.")] = None,
        time_col: Annotated[Optional[str], typer.Option(
            "--time-col", help="Time column (s) of a stepped time series: name, or number counted from 1; "
                         "default t_s or 'Time (s)' if present.")] = None,
        thrust_unit: Annotated[ThrustUnit, typer.Option("--thrust-unit", help="Unit of the thrust column.")] = ThrustUnit.N,
        torque_unit: Annotated[TorqueUnit, typer.Option(
            "--torque-unit", help="Unit of the torque column: N m, N mm, kgf cm, ozf in.")] = TorqueUnit.Nm,
        settle_s: Annotated[float, typer.Option(
            "--settle-s", callback=bounded(0.0, 3600.0), help="Time series: seconds dropped after every command step before averaging.")] = 1.0,
        folds: Annotated[int, typer.Option("--folds", min=2, max=20, help="K of the K-fold cross-validation.")] = 5,
) -> None:
    """Fit the static thrust (and torque) curve of one rotor against servo command, choose the model
    by cross-validation, find its invertible (strictly increasing) range and write the inverse
    thrust -> command that linearizes thrust (seed: "linearized through static inversion")."""
    from zgtool.io.atomic import write_text
    from zgtool.sysid.thrust import identify_thrust
    from zgtool.figures import figure_format, save_figure
    from zgtool.sysid.thrust_plot import thrust_figure

    if no_plot and plot is not None:
        raise typer.BadParameter("--plot and --no-plot contradict each other", param_hint="--plot")
    if not no_plot and plot is None:
        plot = json.with_suffix(".png") if json is not None else Path("reports/sysid_thrust") / f"{stand.stem}.png"
    if not no_plot:
        figure_format(plot)   # an unknown suffix is refused before the fit
    veh = load_vehicle_opt(vehicle)
    check_outputs([stand, vehicle, *vehicle_inputs(veh)],
                  [("--json", json), ("--inverse", inverse), ("--fit-out", fit_out),
                   ("--plot", None if no_plot else plot)])
    ident = identify_thrust(stand, folds=folds, vehicle=veh, command_col=command_col, thrust_col=thrust_col,
                            torque_col=torque_col, rpm_col=rpm_col, time_col=time_col,
                            thrust_unit=thrust_unit.value, torque_unit=torque_unit.value, settle_s=settle_s)
    d = ident.to_dict()
    console.print(_summary(d, f"zgtool sysid thrust: {escape(str(stand))}"))
    console.print(_cv_table(d["cv_scores"]))
    if inverse is not None:
        write_text(inverse, ident.inverse_csv)
    if fit_out is not None:
        ident.fit.to_json(fit_out)
    if not no_plot:
        save_figure(thrust_figure(ident), plot)
    write_json_opt(json, d)
    for label, path in (("inverse", inverse), ("fit file", fit_out), ("figure", None if no_plot else plot),
                        ("json", json)):
        if path is not None:
            console.print(f"wrote {label}: {escape(str(path))}")
