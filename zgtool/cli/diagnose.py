"""``zgtool diagnose``: which effect is the model missing? Names it, fits it, shows the gap shrink."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, List, Optional

import typer
from rich.markup import escape
from rich.table import Table

from zgtool.cli.common import JsonOpt, VehicleOpt, console, handle_errors, load_vehicle_opt, write_json_opt
from zgtool.cli.guards import check_outputs, vehicle_inputs
from zgtool.cli.options import bounded, vector3


def register(app) -> None:
    app.command("diagnose")(diagnose_command)


@handle_errors
def diagnose_command(
    logs: Annotated[List[Path], typer.Argument(help="Flight log(s), SPEC 4.1 CSV or PX4 ULog. With several, the "
                                               "effect is fitted on the first and the gap measured on the second.",
                                               dir_okay=False, show_default=False)],
    vehicle: VehicleOpt = None,
    json: JsonOpt = None,
    write_vehicle: Annotated[Optional[Path], typer.Option(
        "--write-vehicle", dir_okay=False, help="Write the vehicle TOML with the fitted [effects.NAME] table.")] = None,
    html: Annotated[Optional[Path], typer.Option("--html", dir_okay=False,
                                                 help="Write a self-contained HTML report with figures.")] = None,
    threshold_bic: Annotated[Optional[float], typer.Option(
        "--threshold-bic", callback=bounded(0, 1e6), help="BIC drop (dimensionless) an effect must clear to be named (default: calibrated).")] = None,
    wind: Annotated[Optional[str], typer.Option(
        "--wind", metavar="N,E,D", callback=vector3(100.0, "m/s"),
        help="Mean wind during the flight (m/s, NED), as measured on the field; the replay's "
             "air-relative velocity uses it (lateral drag is observable only with it).")] = None,
) -> None:
    """Force replay (equation error) of the log against the model; nuisances first (command and
    state skew, thrust-curve correction within the stand fit's uncertainty), then every effect of
    the library (rotor_inflow, ground_effect, body_drag, ...) fitted and named only if it clears the information threshold and
    shrinks the physical gap by the stated margin, else "none" with the best candidate and why.
    Prints the ranking, the parameters with 95 % intervals and the gap before/after."""
    from zgtool.diagnosis.select import DETECTION_DELTA_BIC, diagnose_paths

    veh = load_vehicle_opt(vehicle)
    check_outputs([*logs, vehicle, *vehicle_inputs(veh)],
                  [("--json", json), ("--write-vehicle", write_vehicle), ("--html", html)])
    result = diagnose_paths(veh, logs, DETECTION_DELTA_BIC if threshold_bic is None else threshold_bic,
                            wind or (0.0, 0.0, 0.0))
    _print(result)
    write_json_opt(json, result.to_dict())
    if write_vehicle is not None:
        from zgtool.diagnosis.vehicle_toml import write_vehicle as _write

        _write(veh, result.effects_table(), write_vehicle,
               note=f"effects {', '.join(result.effects_table()) or 'none'} fitted on {result.fit_log}")
        console.print(f"wrote {escape(str(write_vehicle))}")
    if html is not None:
        from zgtool.diagnosis.html import write_html

        write_html(result, veh, logs, html)
        console.print(f"wrote {escape(str(html))}")


def _print(result) -> None:
    table = Table(title="zgtool diagnose: candidates ranked by BIC drop (higher is better)")
    for col, just in (("effect", "left"), ("BIC drop", "right"), ("parameters [95 % interval]", "left")):
        table.add_column(col, justify=just)
    for row in result.ranking:
        params = "; ".join(f"{k} = {v['value']:.4g} [{v['interval'][0]:.4g}, {v['interval'][1]:.4g}] {v['unit']}"
                           for k, v in row["parameters"].items())
        mark = " *" if row["effect"] == result.effect else ""
        table.add_row(row["effect"] + mark, f"{row['delta_bic']:.1f}", params)
    console.print(table)
    where = escape("held-out " + str(result.gap_log) if result.held_out else str(result.fit_log))
    console.print(f"effect: [bold]{result.effect}[/bold] (threshold BIC drop {result.threshold_delta_bic:g})")
    _print_steps(result, where)
    dis = Table(title="where the model as given disagrees (residual RMS in noise-model units)")
    chans = sorted({c for row in result.disagreement.values() for c in row})
    dis.add_column("phase")
    for c in chans:
        dis.add_column(c, justify="right")
    for phase, row in result.disagreement.items():
        dis.add_row(phase, *(f"{row[c]:.1f}" if c in row else "-" for c in chans))
    console.print(dis)


def _fmt_traj(v) -> str:
    return "-" if v is None else f"{v:.3g}"


def _print_steps(result, where: str) -> None:
    # Parameters go below the table, one line per step, so the table reads at 80 columns.
    steps = Table(title=f"effects found in turn (gaps on {escape(where)}; each row: the model with this and "
                        "the rows above)")
    for col, just in (("step", "right"), ("effect", "left"), ("BIC drop", "right"),
                      ("physical gap (noise model)", "right"), ("trajectory gap (m/s)", "right")):
        steps.add_column(col, justify=just)
    steps.add_row("0", "model as given", "", f"{result.gap_before:.3g}", _fmt_traj(result.gap_before_trajectory))
    lines = []
    for i, e in enumerate(result.effects, 1):
        steps.add_row(str(i), e["effect"], f"{e['score']:.1f}", f"{e['gap_after']:.3g}",
                      _fmt_traj(e["gap_after_trajectory"]))
        params = "; ".join(f"{k} = {v['value']:.4g} [{v['interval'][0]:.4g}, {v['interval'][1]:.4g}] {v['unit']}"
                           for k, v in e["parameters"].items())
        lines.append(f"  {i} {e['effect']} (final joint fit, 95 % interval): {params}")
    console.print(steps)
    for line in lines:
        console.print(escape(line), highlight=False)
    stop = result.stopped
    why = stop.get("reason", "")
    if "effect" in stop:
        why += f" (best: {stop['effect']}, BIC drop {stop['delta_bic']:.1f}; {stop.get('why', '')})"
    console.print(f"search stopped: {escape(why)}")
    nuis = result.to_dict().get("nuisances", {})
    if nuis:
        console.print(f"nuisances: command skew {nuis.get('command_skew_s', 0.0) * 1e3:.2f} ms, state skew "
                      f"{nuis.get('state_skew_s', 0.0) * 1e3:.2f} ms, thrust-curve correction "
                      f"{[round(c, 2) for c in nuis.get('thrust_correction_coefficients', [])]} (prior sigmas); "
                      f"{nuis.get('bridged_samples', 0)} missing samples bridged")
