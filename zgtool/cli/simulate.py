"""``zgtool simulate``: the 6-DOF mission, Monte Carlo, or replay of a recorded flight."""

from __future__ import annotations

import datetime as _dt
import math
import os
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from zgtool.cli.common import JsonOpt, VehicleOpt, console, handle_errors, load_vehicle_opt, write_json_opt
from zgtool.cli.guards import RunFolder, check_outputs, vehicle_inputs
from zgtool.cli.options import bounded, count, refuse_long, seed as seed_check
from zgtool.io.atomic import check_dir_target

#: Wall seconds per simulated second of one mission on one core (measured: 20 s of flight in
#: 2.6 s on a loaded 2-core machine, so 0.13; 0.05 leaves room for faster machines): it sizes the
#: estimate a Monte Carlo count that would run for hours is refused with.
_WALL_PER_SIM_S = 0.05
#: What each kind of run puts in --out.
RUN_FILES = ("flight.csv", "flight.ulg", "summary.json", "mission.png", "report.html")
MONTE_CARLO_FILES = ("monte_carlo.csv", "monte_carlo.json", "monte_carlo.png")


def register(app) -> None:
    app.command("simulate")(simulate_command)


def _default_out() -> Path:
    return Path("reports") / ("sim-" + _dt.datetime.now().strftime("%Y%m%d-%H%M%S"))


@handle_errors
def simulate_command(
        vehicle: VehicleOpt = None,
        json: JsonOpt = None,
        out: Annotated[Optional[Path], typer.Option("--out", file_okay=False,
                                                    help="Run folder (default reports/sim-<date-time>).")] = None,
        gains: Annotated[Optional[Path], typer.Option("--gains", dir_okay=False,
                                                      help="Gains JSON written by `zgtool tune`.")] = None,
        fault: Annotated[Optional[list[str]], typer.Option(
            "--fault", callback=_fault_times, help="Inject ROTOR:KIND@T_S (KIND stuck, runaway, slow, loss; T_S in s); repeatable.")] = None,
        integrator: Annotated[str, typer.Option("--integrator", help="rk4 or bs3 (fixed step).")] = "rk4",
        dt_s: Annotated[float, typer.Option("--dt-s", callback=bounded(1e-5, 0.05),
                                            help="Integration step (s).")] = 0.004,
        fixed_pitch: Annotated[bool, typer.Option("--fixed-pitch", help="Fly the fixed-pitch variant "
                                                  "(thrust from rotor speed squared, no negative thrust).")] = False,
        seed: Annotated[int, typer.Option("--seed", callback=seed_check,
                                          help="Seed of every random draw (>= 0).")] = 0,
        no_noise: Annotated[bool, typer.Option("--no-noise", help="Ideal sensors.")] = False,
        max_time_s: Annotated[float, typer.Option("--max-time-s", callback=bounded(0, 3600, lo_open=True),
                                                  help="Simulated time limit (s).")] = 60.0,
        monte_carlo: Annotated[int, typer.Option("--monte-carlo", callback=count(10_000_000, 0.0, "missions"),
                                                 help="Fly N dispersed missions.")] = 0,
        dispersions: Annotated[Optional[Path], typer.Option("--dispersions", dir_okay=False,
                                                            help="Dispersion TOML for --monte-carlo.")] = None,
        random_faults: Annotated[bool, typer.Option("--random-faults",
                                                    help="With --monte-carlo: one random fault per run.")] = False,
        replay: Annotated[Optional[Path], typer.Option("--replay", dir_okay=False,
                                                       help="Replay a recorded flight (CSV or ULog).")] = None,
        overwrite: Annotated[bool, typer.Option("--overwrite", help="Replace a non-empty --out folder "
                                                "(atomically: it holds the old run or the new one).")] = False,
        budget: Annotated[bool, typer.Option("--budget", help="Noise budget: fly once more with each contributor "
                                             "off in turn; print each one's share of the coast's residual.")] = False,
) -> None:
    """Fly the microgravity mission in the 6-DOF simulator and write the run folder: flight CSV
    (SPEC 4.1) and ULog, summary JSON (microgravity score, faults, geofence, exit status), and the
    mission figure. --monte-carlo N flies N dispersed missions on all cores."""
    from zgtool.sim.actuators import parse_fault
    from zgtool.tuning.defaults import resolve_gains
    from zgtool.sim.simulator import SimConfig

    veh = load_vehicle_opt(vehicle)
    out = out or _default_out()
    names = ("replay.json", "replay.png") if replay else MONTE_CARLO_FILES if monte_carlo else RUN_FILES
    check_outputs([vehicle, *vehicle_inputs(veh), gains, dispersions, replay], [("--json", json)],
                  [RunFolder("--out", out, names)])
    check_dir_target(out, replace=overwrite)
    if monte_carlo:
        refuse_long("--monte-carlo", monte_carlo, max_time_s * _WALL_PER_SIM_S / (os.cpu_count() or 1),
                    f"missions of {max_time_s:g} s on {os.cpu_count() or 1} cores")
    if replay is not None:
        from zgtool.cli.replay import replay_command

        return replay_command(veh, replay, out, json, overwrite)
    config = SimConfig(dt_s=dt_s, integrator=integrator, fixed_pitch=fixed_pitch,
                       faults=tuple(parse_fault(f) for f in fault or ()), max_time_s=max_time_s,
                       sensor_noise=not no_noise)
    gain_set = resolve_gains(veh, gains)
    if budget:
        return _budget(veh, gain_set, config, seed, json)
    if monte_carlo:
        return _monte_carlo(veh, gain_set, config, monte_carlo, seed, dispersions, random_faults, out, json,
                            overwrite)
    _single(veh, gain_set, config, seed, out, json, overwrite)


def _fault_times(values):
    """The T_S of every ``ROTOR:KIND@T_S`` is a finite time >= 0 (the rest: zgtool.sim.actuators)."""
    for text in values or ():
        t = text.rpartition("@")[2]
        try:
            t_s = float(t)
        except ValueError:
            continue   # parse_fault refuses the form
        if not math.isfinite(t_s) or t_s < 0:
            raise typer.BadParameter(f"'{text}': T_S must be a finite time >= 0 s, got {t}")
    return values


def _progress(total_s: float, label: str):
    return Progress(TextColumn(label), BarColumn(), TextColumn("{task.completed:.0f}/{task.total:.0f}"),
                    TimeElapsedColumn(), console=console, transient=True)


def _single(veh, gain_set, config, seed, out, json, overwrite) -> None:
    from zgtool.io.atomic import atomic_dir
    from zgtool.sim.run import fly, write_run

    with _progress(config.max_time_s, "simulating (s)") as bar:
        task = bar.add_task("sim", total=config.max_time_s)
        result = fly(veh, gain_set, config, seed, progress=lambda t: bar.update(task, completed=t))
    with atomic_dir(out, replace=overwrite) as tmp:
        write_run(result, veh, tmp)
    d = result.to_dict(veh)
    write_json_opt(json, d)
    table = Table(title=f"zgtool simulate: {escape(veh.source)}")
    table.add_column("figure")
    table.add_column("value", justify="right")
    s, st = d["microgravity"], d["microgravity_true"]
    thr = s["threshold_g"]
    table.add_row("exit status", d["exit_status"])
    table.add_row(f"longest window < {thr:g} g, measured accel (s)", f"{s['longest_window_s']:.3f}")
    table.add_row(f"longest window < {thr:g} g, true specific force (s)", f"{st['longest_window_s']:.3f}")
    for label, score in (("measured", s), ("true", st)):
        curve = dict(zip(score["duration_vs_threshold"]["threshold_g"], score["duration_vs_threshold"]["longest_window_s"]))
        if 0.01 in curve:
            table.add_row(f"longest window < 0.01 g, {label} (s)", f"{curve[0.01]:.3f}")
    table.add_row(f"best level held {s['required_s']:g} s, measured / true (g)",
                  f"{s['best_level_claim']} / {st['best_level_claim']}")
    table.add_row("sensor noise floor (g)", f"{s['noise_floor_g']:.2e}")
    table.add_row("inside geofence", "yes" if d["geofence"]["inside"] else "NO")
    table.add_row("max radius / altitude (m)", f"{d['geofence']['max_radius_m']:.2f} / "
                                               f"{d['geofence']['max_altitude_m']:.2f}")
    for f in d["faults"]:
        det = "not detected" if f["detected_s"] is None else f"detected {f['detected_s']:.3f} s"
        table.add_row(f"fault rotor {f['rotor']} {f['kind']}", det)
    console.print(table)
    for req in s.get("requirements", []):
        console.print(f"  {escape(str(req.get('verdict', req)))}")
    console.print(f"wrote {escape(str(out))}/ ({', '.join(RUN_FILES)})")


def _monte_carlo(veh, gain_set, config, n, seed, dispersions, random_faults, out, json, overwrite) -> None:
    from zgtool.io.atomic import atomic_dir
    from zgtool.sim.montecarlo import load_dispersions, run_monte_carlo, summarize, write_monte_carlo

    disp = load_dispersions(dispersions)
    with _progress(n, "missions") as bar:
        task = bar.add_task("mc", total=n)
        df = run_monte_carlo(veh, gain_set, config, n, seed, disp, random_faults,
                             progress=lambda k: bar.update(task, completed=k))
    summary = summarize(df, veh.mission.required_duration_s)
    with atomic_dir(out, replace=overwrite) as tmp:
        write_monte_carlo(df, summary, veh, tmp)
    write_json_opt(json, summary)
    table = Table(title=f"Monte Carlo: {n} missions, seed {seed}")
    table.add_column("figure")
    table.add_column("value", justify="right")
    lw = summary["longest_window_s"]
    table.add_row("longest window, median \\[p05, p95] (s)", f"{lw['median']:.2f} [{lw['p05']:.2f}, {lw['p95']:.2f}]")
    table.add_row("true longest window, median (s)", f"{summary['longest_window_true_s']['median']:.2f}")
    c = summary["longest_window_true_1e-2g_s"]
    table.add_row("true longest window < 0.01 g, median \\[p05] (s)", f"{c['median']:.2f} [{c['p05']:.2f}]")
    table.add_row("fraction inside geofence", f"{summary['fraction_inside_geofence']:.3f}")
    table.add_row("max radius / altitude (m)", f"{summary['max_radius_m']:.2f} / {summary['max_altitude_m']:.2f}")
    table.add_row("exit status", ", ".join(f"{k} {v}" for k, v in summary["exit_status"].items()))
    if summary["faulted_runs"]:
        table.add_row("faults detected", f"{summary['faults_detected']} / {summary['faulted_runs']}")
    table.add_row("false alarms", str(summary["false_alarms"]))
    console.print(table)
    console.print(f"wrote {escape(str(out))}/ ({', '.join(MONTE_CARLO_FILES)})")


def _budget(veh, gain_set, config, seed, json) -> None:
    from zgtool.sim.budget import CONTRIBUTORS, run_budget

    with _progress(len(CONTRIBUTORS), "missions") as bar:
        task = bar.add_task("budget", total=len(CONTRIBUTORS))
        result = run_budget(veh, gain_set, config, seed, progress=lambda k: bar.update(task, completed=k))
    d = result.to_dict()
    write_json_opt(json, d)
    table = Table(title=f"noise budget of the coast (true specific force), seed {seed}")
    for col in ("switched off", "coast rms (g)", f"best {result.required_s:g} s level (g)", "share of variance"):
        table.add_column(col, justify="left" if col == "switched off" else "right")
    table.add_row("nothing (the mission)", f"{result.rms_g:.2e}", _level(result.best_level_g), "")
    for line in result.lines:
        table.add_row(line.contributor, f"{line.rms_g:.2e}", _level(line.best_level_g), f"{100 * line.share:.0f} %")
    console.print(table)
    console.print(f"largest contributor: {escape(str(result.largest))}")


def _level(value) -> str:
    return "-" if value is None else f"{value:.2e}"
