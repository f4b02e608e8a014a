"""``zgtool tune``: cascaded PID (rate inside angle, per axis) and the 0-g specific-force loop,
tuned on the linearized simulator model."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape
from rich.table import Table

from zgtool.cli.common import JsonOpt, VehicleOpt, console, handle_errors, load_vehicle_opt, write_json_opt
from zgtool.cli.guards import RunFolder, check_outputs, vehicle_inputs
from zgtool.cli.options import bounded


def register(app) -> None:
    app.command("tune")(tune_command)


def _fmt(v) -> str:
    return "inf" if v is None or v == float("inf") else f"{v:.3g}"


def _tables(result) -> tuple[Table, Table]:
    gains = Table(title=f"zgtool tune: gains (servo limit {result.servo_limit_hz:.3f} Hz)")
    perf = Table(title="margins and linear step responses (tau: servo time constant)")
    for col in ("loop", "kp", "ki", "kd", "crossover Hz"):
        gains.add_column(col, justify="right")
    perf.add_column("loop", justify="right", no_wrap=True, min_width=len("vertical_accel"))
    for col in ("PM deg", "GM dB", "disk", "rise s", "OS %", "settle s", "PM at tau x0.7 / x1.3"):
        perf.add_column(col, justify="right")
    for name, rep in result.loops.items():
        d = rep.to_dict()
        sens = rep.tau_sensitivity
        gains.add_row(name, _fmt(rep.gains.kp), _fmt(rep.gains.ki), _fmt(rep.gains.kd), _fmt(d["crossover_hz"]))
        perf.add_row(name, _fmt(d["phase_margin_deg"]), _fmt(d["gain_margin_db"]), _fmt(d["disk_margin"]),
                     _fmt(d["rise_time_s"]), _fmt(d["overshoot_pct"]), _fmt(d["settling_time_s"]),
                     f"{sens['tau_x0.7']['phase_margin_deg']:.0f}/{sens['tau_x1.3']['phase_margin_deg']:.0f}")
    return gains, perf


def _below_nyquist(veh, **cutoffs_hz: float) -> None:
    """A digital filter's cutoff lies below the Nyquist frequency of the rate it runs at (the IMU's)."""
    nyquist_hz = veh.imu.rate_hz / 2
    for name, value in cutoffs_hz.items():
        if value is not None and value >= nyquist_hz:
            raise typer.BadParameter(f"must be below the IMU's Nyquist frequency {nyquist_hz:g} Hz "
                                     f"(imu.rate_hz / 2), got {value:g}", param_hint="--" + name.replace("_", "-"))


@handle_errors(flags={"angle_ratio_max": "--angle-ratio"})
def tune_command(
        vehicle: VehicleOpt = None,
        json: JsonOpt = None,
        plot_dir: Annotated[Path, typer.Option("--plot-dir", file_okay=False,
                                               help="Folder for the Bode and step-response PNGs.")] = Path("reports/tune"),
        no_plots: Annotated[bool, typer.Option("--no-plots", help="Write no figures.")] = False,
        phase_margin_deg: Annotated[float, typer.Option("--phase-margin-deg", help="Minimum phase margin (deg).")] = 45.0,
        gain_margin_db: Annotated[float, typer.Option("--gain-margin-db", callback=bounded(0, 60), help="Minimum gain margin (dB).")] = 6.0,
        rate_crossover_hz: Annotated[Optional[float], typer.Option(
            "--rate-crossover-hz", callback=bounded(0, 1e3, lo_open=True), help="Rate-loop crossover (Hz); default: as high as the servo allows.")] = None,
        angle_ratio: Annotated[float, typer.Option(
            "--angle-ratio", help="Maximum angle crossover / rate crossover (dimensionless).", show_default="1/3")] = 1.0 / 3.0,
        rate_overshoot_pct: Annotated[float, typer.Option("--rate-overshoot-pct", callback=bounded(0, 100),
                                                          help="Maximum rate step overshoot (%).")] = 35.0,
        angle_overshoot_pct: Annotated[float, typer.Option("--angle-overshoot-pct", callback=bounded(0, 100),
                                                           help="Maximum angle step overshoot (%).")] = 20.0,
        derivative_cutoff_hz: Annotated[float, typer.Option("--derivative-cutoff-hz", callback=bounded(0, 1e4, lo_open=True),
                                                            help="PID derivative filter cutoff (Hz).")] = 20.0,
        accel_filter_hz: Annotated[Optional[float], typer.Option(
            "--accel-filter-hz", callback=bounded(0, 1e4, lo_open=True),
            help="Accelerometer low-pass of the 0-g loop (Hz); default: the one whose "
                 "predicted coast g-level is lowest for the vehicle's sensor.")] = None,
) -> None:
    """Tune the cascaded attitude PID (rate loop first, then the angle loop around it, for roll,
    pitch and yaw) and the microgravity specific-force PI on the simulator's model linearized
    about hover; print gains, crossover (Hz), phase/gain/disk margins, step metrics and the
    margins at the servo time constant +-30 %. The JSON is what `simulate --gains` reads.
    Specifications that cannot be met are refused with the limiting reason."""
    from zgtool.tuning.tune import TuneSpec, tune

    veh = load_vehicle_opt(vehicle)
    check_outputs([vehicle, *vehicle_inputs(veh)], [("--json", json)],
                  [RunFolder("--plot-dir", None if no_plots else plot_dir, whole=False)])
    _below_nyquist(veh, derivative_cutoff_hz=derivative_cutoff_hz, accel_filter_hz=accel_filter_hz)
    spec = TuneSpec(phase_margin_deg=phase_margin_deg, gain_margin_db=gain_margin_db,
                    rate_crossover_hz=rate_crossover_hz, angle_ratio_max=angle_ratio,
                    rate_overshoot_pct=rate_overshoot_pct, angle_overshoot_pct=angle_overshoot_pct,
                    derivative_cutoff_hz=derivative_cutoff_hz, accel_filter_hz=accel_filter_hz)
    result = tune(veh, spec)
    for table in _tables(result):
        console.print(table)
    d = result.to_dict()
    console.print(escape(d["coast_yaw_note"]))
    console.print(f"vertical_accel: steady error {d['vertical_accel']['ramp_error_per_mps3_s']:.4f} m/s^2 "
                  "per m/s^3 of drag-change ramp")
    write_json_opt(json, d)
    if not no_plots:
        from zgtool.tuning.plots import write_figures

        paths = write_figures(result, plot_dir, veh)
        console.print(f"wrote {len(paths)} figures to {escape(str(plot_dir))}")
