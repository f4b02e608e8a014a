"""Monte Carlo of the mission: parameter and noise dispersions, one seeded stream per run, in
chunks of runs on an engine (zgtool/sim/engines.py: this machine's processes, or Dask)."""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pandas as pd

from zgtool.errors import ParameterError, ZgtoolError, require_in_range
from zgtool.sim.actuators import FAULT_KINDS, FaultSpec
from zgtool.sim.engines import chunk_indices, open_engine
from zgtool.sim.simulator import SEED_MAX, SimConfig

if TYPE_CHECKING:
    from zgtool.control.gains import GainSet
    from zgtool.vehicle import Vehicle

_DISPERSION_KEYS = ("mass_rel_sigma", "drag_coefficient_rel_sigma", "servo_time_constant_rel_sigma",
                    "gust_sigma_mps", "gust_correlation_s", "mean_wind_max_mps", "thrust_curve_rel_sigma",
                    "accel_bias_sigma_mps2")
#: Keys a dispersion file may leave out (no spread): added after files without them were written.
_OPTIONAL_KEYS = ("thrust_curve_rel_sigma", "accel_bias_sigma_mps2")


@dataclass(frozen=True)
class Dispersions:
    mass_rel_sigma: float
    drag_coefficient_rel_sigma: float
    servo_time_constant_rel_sigma: float
    gust_sigma_mps: float
    gust_correlation_s: float
    mean_wind_max_mps: float
    thrust_curve_rel_sigma: float
    accel_bias_sigma_mps2: float
    fault_kinds: tuple[str, ...]
    fault_window_s: tuple[float, float]


def load_dispersions(path: str | Path | None = None) -> Dispersions:
    """The dispersion TOML: one [dispersion] table of sigmas (every key but _OPTIONAL_KEYS, each a
    finite number >= 0)
    and an optional [faults] table; unknown sections and keys are refused (a typo would leave a
    spread silently at its default)."""
    from zgtool.io.structured import read_toml, refuse_unknown_keys

    src = Path(str(resources.files("zgtool.sim") / "dispersions.toml")) if path is None else Path(path)
    doc = read_toml(src, "dispersion file")
    refuse_unknown_keys(f"{src}:", doc, ("dispersion", "faults"))
    table, faults = doc.get("dispersion", {}), doc.get("faults", {})
    for name, value in (("dispersion", table), ("faults", faults)):
        if not isinstance(value, dict):
            raise ZgtoolError(f"{src}: [{name}]: must be a table, got {type(value).__name__}")
    refuse_unknown_keys(f"{src}: [dispersion]", table, _DISPERSION_KEYS)
    refuse_unknown_keys(f"{src}: [faults]", faults, ("kinds", "window_s"))
    values = {key: _sigma(src, key, table.get(key, 0.0 if key in _OPTIONAL_KEYS else None)) for key in _DISPERSION_KEYS}
    kinds = faults.get("kinds", list(FAULT_KINDS))
    if not isinstance(kinds, list) or not kinds or not all(isinstance(k, str) for k in kinds):
        raise ZgtoolError(f"{src}: [faults] kinds: needs a non-empty list of names from {', '.join(FAULT_KINDS)}")
    bad = [k for k in kinds if k not in FAULT_KINDS]
    if bad:
        raise ZgtoolError(f"{src}: [faults] kinds: unknown kind '{bad[0]}'")
    window = faults.get("window_s", [6.0, 28.0])
    if (not isinstance(window, list) or len(window) != 2 or not all(_is_number(w) for w in window)
            or not 0 <= window[0] < window[1] < math.inf):
        raise ZgtoolError(f"{src}: [faults] window_s: needs [start, end] in s with 0 <= start < end")
    return Dispersions(**values, fault_kinds=tuple(kinds), fault_window_s=(float(window[0]), float(window[1])))


def _is_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _sigma(src: Path, key: str, value) -> float:
    # relative sigmas above 1 would draw negative masses even truncated at 3 sigma
    if not _is_number(value) or value < 0 or value > 1e3:
        raise ZgtoolError(f"{src}: [dispersion] {key}: must be a finite number in [0, 1000], got {value!r}")
    return float(value)


def draw_run(vehicle, disp: Dispersions, base: SimConfig, rng: np.random.Generator, random_fault: bool):
    """One dispersed build: (vehicle file, truth, configuration). Mass and servo time constant
    are measured on each build (scales, `zgtool sysid servo`), so the flight computer's vehicle
    file carries them; the drag coefficient is not measured, so only the truth (the plant) has
    the dispersed value and the 0-g feed-forward meets it as a model error. Likewise the thrust
    curve (the plant's thrust and torque scaled, through its stand density, by a factor the
    flight computer's curve does not have: the model estimator's thrust error) and the IMU
    accelerometer's offset (the ``accel_bias`` effect, which the ground calibration meets). These
    two are drawn after everything else, so the other draws of a run are those of a file without
    them."""
    af, servo = vehicle.airframe, vehicle.servo
    def rel(sigma):
        return 1.0 + sigma * _truncated_normal(rng)
    cd_scale = rel(disp.drag_coefficient_rel_sigma)
    build = dataclasses.replace(
        vehicle, airframe=dataclasses.replace(af, mass_kg=af.mass_kg * rel(disp.mass_rel_sigma)),
        servo=dataclasses.replace(servo, time_constant_s=servo.time_constant_s * rel(disp.servo_time_constant_rel_sigma)))
    truth = dataclasses.replace(build, airframe=dataclasses.replace(
        build.airframe, drag_coefficient=af.drag_coefficient * cd_scale,
        air_brake_drag_coefficient=af.air_brake_drag_coefficient * cd_scale))
    speed = disp.mean_wind_max_mps * float(rng.uniform())
    heading = float(rng.uniform(0, 2 * math.pi))
    faults = base.faults
    if random_fault:
        faults = faults + (FaultSpec(int(rng.integers(1, 5)), str(rng.choice(disp.fault_kinds)),
                                     float(rng.uniform(*disp.fault_window_s))),)
    cfg = dataclasses.replace(base, wind_ned_mps=(speed * math.cos(heading), speed * math.sin(heading), 0.0),
                              gust_sigma_mps=disp.gust_sigma_mps, gust_correlation_s=disp.gust_correlation_s,
                              faults=faults)
    return build, _truth_errors(truth, disp, rng), cfg


def _truncated_normal(rng: np.random.Generator) -> float:
    """A standard normal draw truncated at 3 sigma, so no dispersed value is unphysical."""
    return float(np.clip(rng.standard_normal(), -3, 3))


def _truth_errors(truth, disp: Dispersions, rng: np.random.Generator):
    """The plant's thrust-curve scale and accelerometer offset (draw_run's last draws)."""
    if disp.thrust_curve_rel_sigma > 0.0:
        curve = truth.thrust_curve
        scale = 1.0 + disp.thrust_curve_rel_sigma * _truncated_normal(rng)
        truth = dataclasses.replace(truth, thrust_curve=dataclasses.replace(
            curve, stand_air_density_kg_m3=curve.stand_air_density_kg_m3 / scale))
    if disp.accel_bias_sigma_mps2 > 0.0:
        bias = {f"bias_{a}_mps2": disp.accel_bias_sigma_mps2 * _truncated_normal(rng) for a in "xyz"}
        truth = dataclasses.replace(truth, effects={**truth.effects, "accel_bias": bias})
    return truth


class RunJob(NamedTuple):
    """One dispersed mission, fully drawn: the flight computer's vehicle file (``build``), the
    plant (``truth``), the gains, the configuration, the noise seed and the run's index."""

    build: Vehicle
    truth: Vehicle
    gains: GainSet
    config: SimConfig
    seed: int
    index: int


def fly_jobs(jobs: Sequence[RunJob]) -> list[dict]:
    """The rows of a batch of drawn runs, one per job, in the jobs' order. Each row depends on
    its job alone (a batch may hold any runs, in any grouping)."""
    from zgtool.sim.kernel.pack import LogBuffer

    buffer = LogBuffer()     # each run is scored before the next is flown into it
    return [_one_run(job, buffer) for job in jobs]


def _one_run(job: RunJob, log_buffer) -> dict:
    """One row: the mission flown, its windows scored as `zgtool report` scores them (only the
    durations the row keeps, zgtool.report.quick), its geofence track and its faults."""
    from zgtool.report.assess import scored_accelerometer
    from zgtool.report.quick import curve_threshold_near, longest_windows_s
    from zgtool.sim.run import geofence_extent
    from zgtool.sim.simulator import TRUE_ACC, simulate_mission

    vehicle, cfg = job.truth, job.config
    outcome = simulate_mission(job.build, job.gains, cfg, np.random.default_rng(job.seed), truth=vehicle,
                               log_buffer=log_buffer)
    log, threshold_g = outcome.log, job.build.mission.microgravity_threshold_g
    (measured_s,) = longest_windows_s(log, scored_accelerometer(log, job.build)[0], (threshold_g,))
    true_s, true_1e2_s = longest_windows_s(log, TRUE_ACC, (threshold_g, curve_threshold_near(threshold_g, 1e-2)))
    geo = geofence_extent(outcome, vehicle)
    faults = outcome.faults
    return {
        "run": job.index, "seed": job.seed, "mass_kg": vehicle.airframe.mass_kg,
        "drag_coefficient": vehicle.airframe.drag_coefficient,
        "servo_time_constant_s": vehicle.servo.time_constant_s,
        "wind_mps": math.hypot(*cfg.wind_ned_mps[:2]),
        "longest_window_s": measured_s,
        "longest_window_true_s": true_s,
        "longest_window_true_1e-2g_s": true_1e2_s,
        "inside_geofence": geo["inside"], "max_radius_m": geo["max_radius_m"],
        "max_altitude_m": geo["max_altitude_m"], "exit_status": outcome.exit_status,
        "fault": ";".join(f"{f.rotor}:{f.kind}@{f.injected_s}" for f in faults if not f.false_alarm),
        "detected_s": next((f.detected_s for f in faults if not f.false_alarm), None),
        "false_alarms": sum(1 for f in faults if f.false_alarm),
        "flown_s": log.duration_s,
    }


#: Wall time per simulated second of one mission on one core at the default 0.004 s step, with
#: its scoring (measured on the compiled loop: the 28 s reference mission flies and is scored in
#: about 0.05 s on the 2-core development machine, 0.002 s/s; this leaves 2.5x for a busy
#: machine), used for the up-front estimate; the progress display measures the real rate.
WALL_S_PER_SIM_S = 0.005
#: A Monte Carlo estimated to run longer than this (s) needs confirmation.
CONFIRM_ABOVE_S = 3600.0
#: Most runs one Monte Carlo may ask for, confirmed or not.
RUNS_MAX = 1_000_000


def estimate_wall_s(n: int, base: SimConfig, workers: int) -> float:
    """Up-front estimate (s) of a Monte Carlo's wall time: every run to ``max_time_s``."""
    per_run = WALL_S_PER_SIM_S * base.max_time_s * (SimConfig.dt_s / base.dt_s)
    return n * per_run / max(1, min(workers, n))


def check_runs(n: int, seed: int, base: SimConfig, workers: int, confirm_long: bool) -> None:
    """Refuse a run count outside 1..RUNS_MAX, a bad seed, and (unless confirmed) a Monte Carlo
    whose estimate is over CONFIRM_ABOVE_S, with the estimate in the message."""
    require_in_range("n", n, 1, RUNS_MAX, "runs")
    require_in_range("seed", seed, 0, SEED_MAX)
    wall = estimate_wall_s(n, base, workers)
    if wall > CONFIRM_ABOVE_S and not confirm_long:
        raise ParameterError({"n": n}, f"would run for up to {wall / 3600.0:.1f} h ({n} missions of up to "
                             f"{base.max_time_s:g} s simulated on {min(workers, n)} worker(s), "
                             f"~{WALL_S_PER_SIM_S * base.max_time_s * SimConfig.dt_s / base.dt_s:.1f} s each), "
                             f"more than the {CONFIRM_ABOVE_S / 3600.0:g} h run without confirmation",
                             confirm="confirm_long")


def run_job(vehicle, gains, base: SimConfig, disp: Dispersions, seed: int, index: int, random_faults: bool) -> RunJob:
    """Run ``index``'s arguments; its stream is the index-th child of SeedSequence(seed)."""
    child = np.random.SeedSequence(seed, spawn_key=(index,))
    build, truth, cfg = draw_run(vehicle, disp, base, np.random.default_rng(child.spawn(1)[0]), random_faults)
    return RunJob(build, truth, gains, cfg, int(child.generate_state(1)[0]), index)


def run_chunk(vehicle, gains, base: SimConfig, disp: Dispersions, seed: int, indices: Sequence[int],
              random_faults: bool) -> list[dict]:
    """The rows of runs ``indices`` of the Monte Carlo ``seed``: the unit of work an engine ships.
    Run i draws everything from the i-th child of SeedSequence(seed), so a row does not depend
    on which chunk, worker or engine ran it."""
    return fly_jobs([run_job(vehicle, gains, base, disp, seed, i, random_faults) for i in indices])


def run_monte_carlo(vehicle, gains, base: SimConfig, n: int, seed: int, disp: Dispersions,
                    random_faults: bool = False, workers: int | None = None, progress=None,
                    confirm_long: bool = False, engine: str = "local", scheduler: str | None = None,
                    chunk_runs: int | None = None) -> pd.DataFrame:
    """N dispersed missions on ``engine`` ("local": ``workers`` processes, default every core;
    "dask": the Dask cluster at ``scheduler``, else a LocalCluster of ``workers`` processes
    started and closed here). Run i uses the i-th child of SeedSequence(seed) for everything, so
    the table depends neither on the engine, the workers nor the ``chunk_runs`` per chunk
    (default: zgtool.sim.engines.chunk_indices). ``progress(done, n)`` is called after every
    chunk. Local worker processes exit when this process dies."""
    if chunk_runs is not None:
        require_in_range("chunk_runs", chunk_runs, 1, RUNS_MAX, "runs")
    eng = open_engine(engine, workers, scheduler)
    counted = eng.workers is not None   # a running cluster's size is known once connected
    check_runs(n, seed, base, eng.workers or 1, confirm_long or not counted)
    task = functools.partial(_chunk_task, vehicle, gains, base, disp, seed, random_faults)
    rows: list[dict] = []
    with eng:
        if not counted:
            check_runs(n, seed, base, eng.workers, confirm_long)
        for chunk_rows in eng.map(task, chunk_indices(n, eng.workers, chunk_runs)):
            rows.extend(chunk_rows)
            if progress:
                progress(len(rows), n)
    return rows_table(rows)


def rows_table(rows) -> pd.DataFrame:
    """The campaign's table from its rows, in run order. A campaign without a single detection
    has only None in ``detected_s``: the column stays float (NaN), as in any other campaign."""
    table = pd.DataFrame(sorted(rows, key=lambda r: r["run"]))
    return table.astype({"detected_s": float}) if "detected_s" in table else table


def _chunk_task(vehicle, gains, base, disp, seed, random_faults, indices):
    """run_chunk with the campaign's fixed arguments first (a picklable partial of it)."""
    return run_chunk(vehicle, gains, base, disp, seed, indices, random_faults)


def summarize(df: pd.DataFrame, required_s: float) -> dict:
    lw = df["longest_window_s"].to_numpy()
    lwt = df["longest_window_true_s"].to_numpy()
    injected = df["fault"].astype(bool)
    return {
        "runs": int(len(df)),
        "longest_window_s": {"median": float(np.median(lw)), "p05": float(np.percentile(lw, 5)),
                             "p95": float(np.percentile(lw, 95)), "min": float(lw.min()), "max": float(lw.max())},
        "longest_window_true_s": {"median": float(np.median(lwt)), "p05": float(np.percentile(lwt, 5)),
                                  "min": float(lwt.min())},
        "longest_window_true_1e-2g_s": {"median": float(np.median(df["longest_window_true_1e-2g_s"])),
                                        "p05": float(np.percentile(df["longest_window_true_1e-2g_s"], 5)),
                                        "min": float(df["longest_window_true_1e-2g_s"].min())},
        "fraction_meeting_required_true": float(np.mean(lwt >= required_s)),
        "fraction_inside_geofence": float(df["inside_geofence"].mean()),
        "max_radius_m": float(df["max_radius_m"].max()), "max_altitude_m": float(df["max_altitude_m"].max()),
        "exit_status": {k: int(v) for k, v in df["exit_status"].value_counts().items()},
        "faulted_runs": int(injected.sum()),
        "faults_detected": int(df.loc[injected, "detected_s"].notna().sum()),
        "false_alarms": int(df["false_alarms"].sum()),
    }


def write_monte_carlo(df: pd.DataFrame, summary: dict, vehicle, out_dir: Path, figures: bool = True) -> None:
    """monte_carlo.csv, monte_carlo.json and, unless ``figures=False``, monte_carlo.png."""
    from zgtool.io.atomic import atomic_path, write_json

    out_dir = Path(out_dir)
    with atomic_path(out_dir / "monte_carlo.csv") as tmp:
        df.to_csv(tmp, index=False)
    write_json(out_dir / "monte_carlo.json", summary)
    if not figures:
        return
    from zgtool.figures import save_figure
    from zgtool.sim.plot import monte_carlo_figure

    save_figure(monte_carlo_figure(df, summary, vehicle.mission.microgravity_threshold_g,
                                   vehicle.mission.required_duration_s), out_dir / "monte_carlo.png")
