"""``zgtool simulate``: the 6-DOF mission, Monte Carlo, or replay of a recorded flight."""

from __future__ import annotations

import datetime as _dt
import time
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from zgtool.cli.common import JsonOpt, VehicleOpt, console, handle_errors, load_vehicle_opt, write_json_opt
from zgtool.cli.guards import RunFolder, check_outputs, vehicle_inputs
from zgtool.errors import ZgtoolError
from zgtool.io.atomic import check_dir_target

#: What each kind of run puts in --out.
RUN_FILES = ("flight.csv", "flight.ulg", "summary.json", "mission.png", "report.html")
MONTE_CARLO_FILES = ("monte_carlo.csv", "monte_carlo.json", "monte_carlo.png")
#: What --no-figures leaves out.
FIGURE_FILES = ("mission.png", "report.html", "monte_carlo.png")


def _written(names: tuple[str, ...], figures: bool) -> tuple[str, ...]:
    return names if figures else tuple(n for n in names if n not in FIGURE_FILES)


def register(app) -> None:
    app.command("simulate")(simulate_command)


def _default_out() -> Path:
    return Path("reports") / ("sim-" + _dt.datetime.now().strftime("%Y%m%d-%H%M%S"))


@handle_errors(flags={"n": "--monte-carlo", "confirm_long": "--yes"})
def simulate_command(
        vehicle: VehicleOpt = None,
        json: JsonOpt = None,
        out: Annotated[Optional[Path], typer.Option("--out", file_okay=False,
                                                    help="Run folder (default reports/sim-<date-time>).")] = None,
        gains: Annotated[Optional[Path], typer.Option("--gains", dir_okay=False,
                                                      help="Gains JSON written by `zgtool tune`.")] = None,
        fault: Annotated[Optional[list[str]], typer.Option(
            "--fault", help="Inject ROTOR:KIND@T_S (KIND stuck, runaway, slow, loss; T_S in s); repeatable.")] = None,
        integrator: Annotated[str, typer.Option("--integrator", help="rk4 or bs3 (fixed step).")] = "rk4",
        dt_s: Annotated[float, typer.Option("--dt-s", help="Integration step (s).")] = 0.004,
        fixed_pitch: Annotated[bool, typer.Option("--fixed-pitch", help="Fly the fixed-pitch variant "
                                                  "(thrust from rotor speed squared, no negative thrust).")] = False,
        seed: Annotated[int, typer.Option("--seed", help="Seed of every random draw (>= 0).")] = 0,
        no_noise: Annotated[bool, typer.Option("--no-noise", help="Ideal sensors.")] = False,
        max_time_s: Annotated[float, typer.Option("--max-time-s", help="Simulated time limit (s).")] = 60.0,
        monte_carlo: Annotated[int, typer.Option("--monte-carlo", help="Fly N dispersed missions.")] = 0,
        dispersions: Annotated[Optional[Path], typer.Option("--dispersions", dir_okay=False,
                                                            help="Dispersion TOML for --monte-carlo.")] = None,
        random_faults: Annotated[bool, typer.Option("--random-faults",
                                                    help="With --monte-carlo: one random fault per run.")] = False,
        engine: Annotated[str, typer.Option("--engine", help="Where --monte-carlo runs: local (this machine's "
                                            "cores) or dask (pip install 'zgtool[dask]').")] = "local",
        scheduler: Annotated[Optional[str], typer.Option("--scheduler", help="With --engine dask: the address "
                                                         "of a running Dask scheduler (default: a local cluster "
                                                         "started for the run).")] = None,
        replay: Annotated[Optional[Path], typer.Option("--replay", dir_okay=False,
                                                       help="Replay a recorded flight (CSV or ULog).")] = None,
        budget: Annotated[bool, typer.Option("--budget", help="Noise budget: fly once more with each contributor "
                                             "off in turn; print each one's share of the coast's residual. With "
                                             "--monte-carlo: each missed run flown so, naming what rescues it.")] = False,
        yes: Annotated[bool, typer.Option("--yes", help="Run a --monte-carlo estimated to take over an "
                                                        "hour (refused without it, with the estimate).")] = False,
        overwrite: Annotated[bool, typer.Option("--overwrite", help="Replace a non-empty --out folder "
                                                "(atomically: it holds the old run or the new one).")] = False,
        no_figures: Annotated[bool, typer.Option("--no-figures", help="Write no figures (mission.png, "
                                                 "report.html, monte_carlo.png); the CSV and JSON are the same.")] = False,
) -> None:
    """Fly the microgravity mission in the 6-DOF simulator and write the run folder: flight CSV
    (SPEC 4.1) and ULog, summary JSON (microgravity score, faults, geofence, exit status), and the
    mission figure. --monte-carlo N flies N dispersed missions on all cores."""
    from zgtool.sim.actuators import parse_fault
    from zgtool.tuning.defaults import resolve_gains
    from zgtool.sim.simulator import SimConfig

    if budget and monte_carlo and random_faults:
        raise ZgtoolError("--budget with --monte-carlo explains a nominal campaign's misses: "
                          "drop --random-faults (a faulted run misses by its fault)")
    veh = load_vehicle_opt(vehicle)
    out = out or _default_out()
    names = ("replay.json", "replay.png") if replay else _written(MONTE_CARLO_FILES if monte_carlo else RUN_FILES,
                                                                  not no_figures)
    check_outputs([vehicle, *vehicle_inputs(veh), gains, dispersions, replay], [("--json", json)],
                  [RunFolder("--out", out, names)])
    check_dir_target(out, replace=overwrite)
    if replay is not None:
        from zgtool.cli.replay import replay_command

        return replay_command(veh, replay, out, json, overwrite)
    config = SimConfig(dt_s=dt_s, integrator=integrator, fixed_pitch=fixed_pitch,
                       faults=tuple(parse_fault(f) for f in fault or ()), max_time_s=max_time_s,
                       sensor_noise=not no_noise)
    gain_set = resolve_gains(veh, gains)
    if budget and not monte_carlo:
        return _budget(veh, gain_set, config, seed, json)
    if monte_carlo:
        return _monte_carlo(veh, gain_set, config, monte_carlo, seed, dispersions, random_faults, out, json, yes,
                            overwrite, not no_figures, engine=engine, scheduler=scheduler, explain=budget)
    _single(veh, gain_set, config, seed, out, json, overwrite, not no_figures)


def _progress(label: str) -> Progress:
    return Progress(TextColumn(label), BarColumn(), TextColumn("{task.completed:.0f}/{task.total:.0f}"),
                    TimeElapsedColumn(), TextColumn("left"), TimeRemainingColumn(), console=console, transient=True)


class _RunProgress:
    """Progress: a rich bar with the time left on a terminal; otherwise, with ``plain``, one line
    per tenth (``monte carlo: 10/100 runs (10 %), 31 s elapsed, ~279 s left``), else nothing."""

    def __init__(self, total: float, label: str, plain: bool = True):
        self.total, self.label = total, label
        self.bar = _progress(label) if console.is_terminal else None
        self.started = time.monotonic()
        self.next_tenth = 1 if plain else 11

    def __enter__(self):
        if self.bar is not None:
            self.bar.__enter__()
            self.task = self.bar.add_task(self.label, total=self.total)
        return self

    def __exit__(self, *exc):
        return self.bar.__exit__(*exc) if self.bar is not None else None

    def update(self, done: int, total: int) -> None:
        if self.bar is not None:
            self.bar.update(self.task, completed=done)
            return
        tenths = done * 10 // total
        if tenths < self.next_tenth or self.next_tenth > 10:
            return
        self.next_tenth = tenths + 1
        elapsed = time.monotonic() - self.started
        left = elapsed * (total - done) / done
        print(f"{self.label}: {done}/{total} runs ({100 * done // total} %), {elapsed:.0f} s elapsed, "
              f"~{left:.0f} s left", flush=True)


def _single(veh, gain_set, config, seed, out, json, overwrite, figures=True) -> None:
    from zgtool.io.atomic import atomic_dir
    from zgtool.sim.run import fly, write_run

    with _RunProgress(config.max_time_s, "simulating (s)", plain=False) as bar:
        result = fly(veh, gain_set, config, seed, progress=lambda t: bar.update(t, config.max_time_s))
    with atomic_dir(out, replace=overwrite) as tmp:
        write_run(result, veh, tmp, figures=figures)
    write_json_opt(json, result.to_dict(veh))
    console.print(_mission_table(result, veh))
    console.print(f"  outcome: {result.mission_outcome.describe()}", highlight=False)
    for req in result.score.requirements:
        console.print(f"  {escape(str(req.get('verdict', req)))}")
    console.print(f"  {_requirement_line(result, veh)}", highlight=False)
    console.print(f"wrote {escape(str(out))}/ ({', '.join(_written(RUN_FILES, figures))})")


def _requirement_line(result, veh) -> str:
    """The seed's requirement in one line (abstract: at least 4 s at 1e-3 g), true and measured."""
    from zgtool.io.flightlog import PAYLOAD_ACC
    from zgtool.report.assess import scored_accelerometer

    # the sensor the score read, by the report's own rule
    payload = scored_accelerometer(result.log, veh)[0] == PAYLOAD_ACC
    m, sensor = veh.mission, ("payload accelerometer" if payload else "IMU")
    return (f"{m.required_duration_s:.1f} s required at {m.microgravity_threshold_g:g} g: held "
            f"{result.score_true.longest_window_s:.2f} s true / {result.score.longest_window_s:.2f} s measured "
            f"({sensor})")


def _mission_table(result, veh) -> Table:
    table = Table(title=f"zgtool simulate: {escape(veh.source)}")
    table.add_column("figure")
    table.add_column("value", justify="right")
    s, st = result.score, result.score_true
    thr = s.threshold_g
    for label, value in _outcome_rows(result.mission_outcome):
        table.add_row(label, value)
    table.add_row(f"longest window < {thr:g} g, measured accel (s)", f"{s.longest_window_s:.3f}")
    table.add_row(f"longest window < {thr:g} g, true specific force (s)", f"{st.longest_window_s:.3f}")
    for label, score in (("measured", s), ("true", st)):
        curve = dict(zip(score.curve_thresholds_g, score.curve_longest_s))
        if 0.01 in curve:
            table.add_row(f"longest window < 0.01 g, {label} (s)", f"{curve[0.01]:.3f}")
    table.add_row(f"best level held {s.required_s:g} s, measured / true (g)",
                  f"{s.best_level_claim} / {st.best_level_claim}")
    table.add_row("sensor noise floor (g)", f"{s.noise_floor_g:.2e}")
    geo = result.geofence(veh)
    table.add_row("inside geofence", "yes" if geo["inside"] else "NO")
    table.add_row("max radius / altitude (m)", f"{geo['max_radius_m']:.2f} / {geo['max_altitude_m']:.2f}")
    for f in result.outcome.faults:
        det = "not detected" if f.detected_s is None else f"detected {f.detected_s:.3f} s"
        table.add_row(f"fault rotor {f.rotor} {f.kind or 'false alarm'}", det)
    return table


def _outcome_rows(o) -> list[tuple[str, str]]:
    """How the flight ended, as table rows (the sentence is printed under the table)."""
    e, g = o.ended, o.ground_impact
    rows = [("exit status", o.status)]
    where = f"{e.t_s:.2f} s, {e.altitude_m:.1f} m up"
    rows.append({"terminated": ("motors cut at", where), "timeout": ("time limit at", where)}.get(
        o.status, ("handed back to the pilot at", where)))
    if g is not None:
        rows.append(("fell from apex after the cut (m)", f"{o.fall_height_m:.1f}"))
        rows.append(("hit the ground at", f"{g.t_s:.2f} s, {g.speed_mps:.1f} m/s"))
    p = g if g is not None else e
    rows.append(("landed at north / east (m)" if g is not None else "ended at north / east (m)",
                 f"{p.north_m:.1f} / {p.east_m:.1f}"))
    return rows


def _monte_carlo(veh, gain_set, config, n, seed, dispersions, random_faults, out, json, confirm_long,
                 overwrite, figures=True, explain=False, **engine) -> None:
    from zgtool.io.atomic import atomic_dir
    from zgtool.sim.montecarlo import load_dispersions, run_monte_carlo, summarize, write_monte_carlo

    disp = load_dispersions(dispersions)
    with _RunProgress(n, "monte carlo") as bar:
        df = run_monte_carlo(veh, gain_set, config, n, seed, disp, random_faults, progress=bar.update,
                             confirm_long=confirm_long, **engine)
    summary = summarize(df, veh.mission.required_duration_s)
    if explain:
        summary.update(_explain_misses(veh, gain_set, config, seed, disp, df))
    with atomic_dir(out, replace=overwrite) as tmp:
        write_monte_carlo(df, summary, veh, tmp, figures=figures)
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
    if explain:
        _print_misses(summary, veh.mission.required_duration_s)
    console.print(f"wrote {escape(str(out))}/ ({', '.join(_written(MONTE_CARLO_FILES, figures))})")


def _explain_misses(veh, gain_set, config, seed, disp, df) -> dict:
    from zgtool.sim.misses import explain_misses, missed_runs, misses_summary

    runs = missed_runs(df, veh.mission.required_duration_s)
    with _RunProgress(max(len(runs), 1), "noise budget of the misses") as bar:
        found = explain_misses(veh, gain_set, config, disp, seed, runs, progress=lambda k: bar.update(k, len(runs)))
    return misses_summary(found)


def _print_misses(summary, required_s: float) -> None:
    misses = summary["misses"]
    table = Table(title=f"the {len(misses)} runs under {required_s:g} s (true), each flown with one contributor off")
    for col in ("run", "wind (m/s)", "window (s)", "held without"):
        table.add_column(col, justify="left" if col == "held without" else "right")
    for m in misses:
        table.add_row(str(m["run"]), f"{m['wind_mps']:.2f}", f"{m['longest_window_true_s']:.2f}",
                      ", ".join(m["rescued_by"]) or "no single one")
    console.print(table)
    tally = ", ".join(f"{name} {k}" for name, k in summary["misses_rescued_by"].items())
    console.print(f"  misses each contributor's removal alone rescues: {escape(tally)}")


def _budget(veh, gain_set, config, seed, json) -> None:
    from zgtool.sim.budget import CONTRIBUTORS, run_budget

    n = len(CONTRIBUTORS)
    with _RunProgress(n, "noise budget: missions") as bar:
        result = run_budget(veh, gain_set, config, seed, progress=lambda k: bar.update(k, n))
    d = result.to_dict()
    write_json_opt(json, d)
    table = Table(title=f"noise budget of the coast (true specific force), seed {seed}")
    for col in ("switched off", "coast rms (g)", f"best {result.required_s:g} s level (g)", "share of variance"):
        table.add_column(col, justify="left" if col == "switched off" else "right")
    table.add_row("nothing (the mission)", f"{result.rms_g:.2e}", _level(result.best_level_g), "")
    for line in result.lines:
        table.add_row(line.contributor, f"{line.rms_g:.2e}", _level(line.best_level_g), f"{100 * line.share:.0f} %")
    console.print(table)
    console.print(f"largest contributor: {result.largest}")


def _level(value) -> str:
    return "-" if value is None else f"{value:.2e}"
