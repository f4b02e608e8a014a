"""`zgtool simulate`'s library side: fly, score with the report's definition, write the run."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from zgtool.report.microgravity import MicrogravityScore
from zgtool.control.gains import GainSet
from zgtool.io import write_log
from zgtool.io.atomic import write_json
from zgtool.io.flightlog import POS, VEL
from zgtool.sim.simulator import TRUE_ACC, SimConfig, SimOutcome, simulate_mission


@dataclass(frozen=True, eq=False)
class MissionResult:
    outcome: SimOutcome
    score: MicrogravityScore           # on the logged (noisy) accelerometer: what report gives
    score_true: MicrogravityScore      # on the true specific force: what the vehicle achieved
    gains: GainSet
    config: SimConfig
    seed: int

    @property
    def log(self):
        return self.outcome.log

    def to_pandas(self):
        """The flight as a table (SPEC 4.1 columns, ``true_acc_*``, ``mixer_level``, ``mode``)."""
        return self.outcome.log.to_pandas()

    def geofence(self, vehicle) -> dict:
        """The layered geofence's verdict over the logged track (zgtool.safety.geofence)."""
        from zgtool.safety.geofence import Geofence

        log = self.outcome.log
        track = Geofence(vehicle).evaluate_track(log.t_s, log.stack(POS), log.stack(VEL))
        return {**track.to_dict(), "radius_m": vehicle.geofence.radius_m, "ceiling_m": vehicle.geofence.ceiling_m,
                "events": [{"t_s": t, "event": e} for t, e in self.outcome.geofence_events]}

    def to_dict(self, vehicle) -> dict:
        return {
            "microgravity": self.score.to_dict(),
            "microgravity_true": self.score_true.to_dict(),
            "faults": list(self.outcome.faults),
            "geofence": self.geofence(vehicle),
            "exit_status": self.outcome.exit_status,
            "events": [{"t_s": t, "event": e} for t, e in self.outcome.events],
            "duration_s": self.log.duration_s,
            "seed": self.seed,
            "config": {"dt_s": self.config.dt_s, "integrator": self.config.integrator,
                       "fixed_pitch": self.config.fixed_pitch,
                       "faults": [f"{f.rotor}:{f.kind}@{f.t_s:g}" for f in self.config.faults]},
            "gains": {**self.gains.to_dict(), "source": self.gains.source},
            "vehicle": vehicle.source,
        }


def score_simulated(log, vehicle, true: bool = False) -> MicrogravityScore:
    """Score a simulated flight exactly as `zgtool report` scores the same log."""
    from zgtool.report.assess import assess_log

    if not true:
        return assess_log(log, vehicle).score
    from zgtool.io.flightlog import FlightLog

    t_log = FlightLog(log.t_s, {a: log[b] for a, b in zip(("acc_x_mps2", "acc_y_mps2", "acc_z_mps2"), TRUE_ACC)},
                      log.mode, source=log.source)
    return assess_log(t_log, vehicle, noise_floor_g=0.0).score


def fly(vehicle, gains: GainSet, config: SimConfig, seed: int = 0, progress=None, truth=None) -> MissionResult:
    """Fly and score; ``truth`` (default ``vehicle``) is what the plant flies, see simulate_mission."""
    outcome = simulate_mission(vehicle, gains, config, np.random.default_rng(seed), progress, truth)
    return MissionResult(outcome, score_simulated(outcome.log, vehicle), score_simulated(outcome.log, vehicle, True),
                         gains, config, seed)


def write_run(result: MissionResult, vehicle, out_dir: Path, json_path: Path | None = None) -> dict[str, Path]:
    """The run folder: flight.csv (SPEC 4.1), flight.ulg, summary.json, mission.png and the
    microgravity report.html (what `zgtool report flight.csv --html` writes)."""
    from zgtool.report.assess import assess_log
    from zgtool.report.html import write_html
    from zgtool.report.result import ReportResult
    from zgtool.figures import save_figure
    from zgtool.sim.plot import mission_figure

    out_dir = Path(out_dir)
    paths = {"csv": out_dir / "flight.csv", "ulog": out_dir / "flight.ulg", "json": out_dir / "summary.json",
             "figure": out_dir / "mission.png", "html": out_dir / "report.html"}
    write_log(result.log, paths["csv"])
    write_log(result.log, paths["ulog"])
    summary = result.to_dict(vehicle)
    write_json(paths["json"], summary)
    if json_path is not None:
        write_json(json_path, summary)
    save_figure(mission_figure(result.log, vehicle.mission.microgravity_threshold_g,
                               f"zgtool simulate ({vehicle.source}): longest window {result.score.longest_window_s:.2f} s "
                               f"measured, {result.score_true.longest_window_s:.2f} s true",
                               fixed_pitch=result.config.fixed_pitch), paths["figure"])
    write_html(ReportResult((assess_log(result.log, vehicle),)), paths["html"])
    return paths
