"""``zgtool sysid servo SWEEP``: first-order lag, backlash width and gain of a servo."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape
from rich.table import Table

from zgtool.cli.common import JsonOpt, VehicleOpt, console, handle_errors, load_vehicle_opt, write_json_opt
from zgtool.cli.guards import check_outputs, vehicle_inputs
from zgtool.cli.options import bounded, count, seed as seed_check

#: Wall time of one bootstrap refit (s), measured on a 2-core machine with a short sweep
#: (benchmarks/bench_sysid_servo.py scale); long sweeps cost more, so the estimate is a floor.
_REFIT_S = 0.1


class TimeUnit(str, Enum):
    s = "s"
    ms = "ms"
    us = "us"


def register(sysid_app) -> None:
    sysid_app.command("servo")(servo_command)


@handle_errors
def servo_command(
    sweep: Annotated[Path, typer.Argument(help="Sweep CSV (t_s, command_us, position_us), a flight log "
                                          "(CSV/ULog with servo_cmd_us_N, servo_pos_us_N) or, with the "
                                          "column options, any delimited table.", dir_okay=False)],
    rotor: Annotated[Optional[int], typer.Option(help="Rotor N of a flight log (1-4; default 1).",
                                                 min=1, max=4)] = None,
    delay: Annotated[bool, typer.Option("--delay", help="Fit a pure delay (s, up to 0.5 s); without "
                                        "it the delay only moves within one sample period.")] = False,
    time_col: Annotated[Optional[str], typer.Option(help="Time column: header name, or number counted "
                                                    "from 1 (column 1 is the first).")] = None,
    command_col: Annotated[Optional[str], typer.Option(help="Command column: header name, or number "
                                                       "counted from 1.")] = None,
    position_col: Annotated[Optional[str], typer.Option(help="Position column: header name, or number "
                                                        "counted from 1.")] = None,
    time_unit: Annotated[TimeUnit, typer.Option(help="Unit of the time column.")] = TimeUnit.s,
    command_scale: Annotated[float, typer.Option(callback=bounded(1e-9, 1e9), help="Microseconds per command unit (e.g. 10.311 "
                                                 "us/deg for Arduino Servo.write).")] = 1.0,
    position_scale: Annotated[float, typer.Option(callback=bounded(-1e9, 1e9), help="Microseconds per position unit (per rate "
                                                  "unit x s with --position-rate).")] = 1.0,
    position_rate: Annotated[bool, typer.Option("--position-rate", help="The position column is a "
                                                "rate (unit/s, e.g. a gyro): integrate it; a drift "
                                                "(us/s) is then fitted too.")] = False,
    start_s: Annotated[Optional[float], typer.Option(callback=bounded(-1e12, 1e12), help="Use data from this time (s) on.")] = None,
    end_s: Annotated[Optional[float], typer.Option(callback=bounded(-1e12, 1e12), help="Use data up to this time (s).")] = None,
    gap_s: Annotated[Optional[float], typer.Option(help="A time step longer than this (s) is a gap "
                                                   "(default: 5 median steps).",
                                                   callback=bounded(0.0, 1e6, lo_open=True))] = None,
    bootstrap: Annotated[int, typer.Option(help="Moving-block bootstrap refits for the standard "
                                           "errors (0: HAC sandwich from the Jacobian).",
                                           callback=count(100_000, _REFIT_S, "bootstrap refits"))] = 0,
    seed: Annotated[int, typer.Option(help="Seed of the bootstrap's random generator (>= 0).",
                                      callback=seed_check)] = 0,
    plot: Annotated[Optional[Path], typer.Option(help="Write the Bode/coherence and time-overlay "
                                                 "figure here (.png, .svg, .pdf).", dir_okay=False)] = None,
    vehicle: VehicleOpt = None,
    json: JsonOpt = None,
) -> None:
    """Identify the pitch servo: gain, time constant tau (s) of 1/(tau s + 1), backlash width
    (us) and the command-to-position offset (us), by a time-domain fit of the backlash-plus-lag
    model started from the Welch frequency response; standard errors, NRMSE, VAF and residual
    whiteness (Ljung-Box)."""
    import numpy as np

    from zgtool.sysid.servo import identify_servo, load_servo_data

    if plot is not None:
        from zgtool.figures import figure_format

        figure_format(plot)   # an unknown suffix is refused before any work
    veh = load_vehicle_opt(vehicle)
    check_outputs([sweep, vehicle, *vehicle_inputs(veh)], [("--json", json), ("--plot", plot)])
    data = load_servo_data(sweep, rotor=rotor, time_col=time_col, command_col=command_col,
                           position_col=position_col, time_unit=time_unit.value,
                           command_scale=command_scale, position_scale=position_scale,
                           position_is_rate=position_rate, start_s=start_s, end_s=end_s)
    est = identify_servo(data, fit_delay=delay, gap_s=gap_s, bootstrap=bootstrap,
                         rng=np.random.default_rng(seed) if bootstrap else None,
                         preferred_center_us=veh.servo.neutral_us)
    fit = est.result_
    _render(fit, veh)
    if plot is not None:
        from zgtool.figures import save_figure
        from zgtool.sysid.servo_plot import servo_figure

        save_figure(servo_figure(est), plot)
        console.print(f"figure: {escape(str(plot))}")
    write_json_opt(json, fit.to_dict())


def _render(fit, veh) -> None:
    vehicle_values = {"time_constant_s": veh.servo.time_constant_s, "deadband_us": veh.servo.deadband_us}
    table = Table(title=f"Servo identification: {escape(str(fit.data_summary['source']))}")
    for col in ("parameter", "value", "std. error", "95 % interval", "vehicle"):
        table.add_column(col, justify="left" if col == "parameter" else "right")
    for row in fit.to_pandas().itertuples():
        ref = vehicle_values.get(row.parameter)
        table.add_row(row.parameter, f"{row.value:.5g}", f"{row.stderr:.2g}",
                      f"{row.ci95_lo:.5g} .. {row.ci95_hi:.5g}", "" if ref is None else f"{ref:g}")
    console.print(table)
    lb = fit.ljung_box
    console.print(f"fit: NRMSE {fit.fit_nrmse:.4f}, VAF {fit.vaf_pct:.3f} %, residual rms "
                  f"{fit.residual_rms_us:.3g} us; Ljung-Box Q({lb['lags']}) = {lb['ljung_box_q']:.1f}, "
                  f"p = {lb['p_value']:.3g} ({'white' if lb['white_at_1pct'] else 'not white'} at 1 %)")
    lin = fit.linear_only
    console.print(f"linear model alone (no backlash): tau {lin['time_constant_s']:.5g} s, gain "
                  f"{lin['gain']:.5g}, NRMSE {lin['fit_nrmse']:.4f}")
    console.print(f"uncertainty: {fit.uncertainty_method}")
