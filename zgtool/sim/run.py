"""`zgtool simulate`'s library side: fly, score with the report's definition, write the run."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from zgtool.report.microgravity import MicrogravityScore
from zgtool.control.gains import GainSet
from zgtool.io import write_log
from zgtool.io.atomic import write_json
from zgtool.flight.mission import MissionMode
from zgtool.io.flightlog import POS, VEL
from zgtool.errors import require_in_range
from zgtool.sim.simulator import SEED_MAX, TRUE_ACC, SimConfig, SimOutcome, StatePoint, simulate_mission

#: A cut vehicle that ends at most this high (m) was cut on the ground: no fall, no impact.
ON_GROUND_M = 0.05


@dataclass(frozen=True)
class MissionOutcome:
    """How a flight ended, in numbers and in words (``describe``): exit status and its reason,
    when and where the mission ended (the motor cut for a terminated flight), and for motors cut
    in the air the highest point after the cut, the ground impact (time, speed) and the landing
    point. Positions are NED from the launch point, on the true (simulated) state."""

    status: str
    reason: str | None
    ended: StatePoint
    apex_after_cut: StatePoint | None
    ground_impact: StatePoint | None

    @classmethod
    def of(cls, outcome: SimOutcome) -> MissionOutcome:
        cut = outcome.motors_cut
        terminated = outcome.exit_status == "terminated" and cut is not None
        fell = terminated and outcome.apex_after_cut is not None and outcome.apex_after_cut.altitude_m > ON_GROUND_M
        return cls(outcome.exit_status, _reason(outcome.events), cut if terminated else outcome.ended,
                   outcome.apex_after_cut if fell else None, outcome.ended if fell else None)

    @property
    def fall_height_m(self) -> float | None:
        """Height fallen from the highest point after the cut to the ground (m)."""
        return None if self.ground_impact is None else self.apex_after_cut.altitude_m - self.ground_impact.altitude_m

    def to_dict(self) -> dict:
        e, g = self.ended, self.ground_impact
        return {"status": self.status, "reason": self.reason, "summary": self.describe(),
                "ended_s": e.t_s, "ended_altitude_m": e.altitude_m, "ended_north_m": e.north_m,
                "ended_east_m": e.east_m,
                "ended_speed_mps": e.speed_mps,
                "apex_after_cut_m": None if g is None else self.apex_after_cut.altitude_m,
                "fall_height_m": self.fall_height_m,
                "ground_impact_s": None if g is None else g.t_s,
                "ground_impact_speed_mps": None if g is None else g.speed_mps,
                "landing_north_m": None if g is None else g.north_m,
                "landing_east_m": None if g is None else g.east_m}

    def describe(self) -> str:
        """One sentence: what happened, when, where."""
        e, g = self.ended, self.ground_impact
        why = f" ({self.reason})" if self.reason else ""
        if self.status == "terminated":
            head = f"terminated{why}: motors cut at {e.t_s:.2f} s, {e.altitude_m:.1f} m up"
        elif self.status == "timeout":
            head = f"time limit reached at {e.t_s:.2f} s, {e.altitude_m:.1f} m up{why}"
        else:
            head = f"{self.status}{why}: handed back to the pilot at {e.t_s:.2f} s, hovering {e.altitude_m:.1f} m up"
        if g is None:
            return f"{head}, {_place(e)}"
        return (f"{head} at {e.speed_mps:.1f} m/s; coasted up to {self.apex_after_cut.altitude_m:.1f} m, fell and "
                f"hit the ground at {g.t_s:.2f} s at {g.speed_mps:.1f} m/s, {_place(g)}")


def _place(p: StatePoint) -> str:
    return f"{np.hypot(p.north_m, p.east_m):.1f} m from the launch point (north {p.north_m:.1f} m, east {p.east_m:.1f} m)"


def _reason(events) -> str | None:
    """Why the mission was aborted or terminated: the reasons of those events, in turn."""
    reasons = []
    for _, text in events:
        head, _, why = str(text).partition(": ")
        if why and head in (MissionMode.ABORT, MissionMode.TERMINATE):
            reasons.append(why)
    return ", then ".join(reasons) or None


@dataclass(frozen=True, eq=False)
class MissionResult:
    outcome: SimOutcome
    score: MicrogravityScore           # on the logged (noisy) accelerometer: what report gives
    score_true: MicrogravityScore      # on the true specific force: what the vehicle achieved
    gains: GainSet
    config: SimConfig
    seed: int
    #: the report's assessment of the logged flight (``score`` is its score), kept for the run
    #: folder's report.html so the flight is not assessed twice
    assessment: object = field(default=None, repr=False)

    @property
    def log(self):
        return self.outcome.log

    def to_pandas(self):
        """The flight as a table (SPEC 4.1 columns, ``true_acc_*``, ``mixer_level``, ``mode``)."""
        return self.outcome.log.to_pandas()

    def plot(self, threshold_g: float = 1e-3):
        """The mission figure (the seed's Fig. "simgz": altitude, level, commands, modes) as a
        matplotlib Figure built without pyplot."""
        from zgtool.sim.plot import mission_figure

        return mission_figure(self.log, threshold_g, fixed_pitch=self.config.fixed_pitch)

    @property
    def mission_outcome(self) -> MissionOutcome:
        """How the flight ended (JSON ``outcome``)."""
        return MissionOutcome.of(self.outcome)

    def geofence(self, vehicle) -> dict:
        """The layered geofence's verdict over the logged track (zgtool.safety.geofence), with the
        critical volume as the flight computer tests it (same margin and drag uncertainty), so
        ``first_critical_breach_s`` is when the flight computer saw the breach."""
        from zgtool.flight.flight_computer import CRITICAL_MARGIN_M, DRAG_UNCERTAINTY
        from zgtool.safety.geofence import Geofence

        log = self.outcome.log
        fence = Geofence(vehicle, margin_m=CRITICAL_MARGIN_M, drag_uncertainty=DRAG_UNCERTAINTY)
        track = fence.evaluate_track(log.t_s, log.stack(POS), log.stack(VEL))
        return {**track.to_dict(), "radius_m": vehicle.geofence.radius_m, "ceiling_m": vehicle.geofence.ceiling_m,
                "events": [{"t_s": t, "event": e} for t, e in self.outcome.geofence_events]}

    def to_dict(self, vehicle) -> dict:
        return {
            "microgravity": self.score.to_dict(),
            "microgravity_true": self.score_true.to_dict(),
            "faults": [f.to_dict() for f in self.outcome.faults],
            "geofence": self.geofence(vehicle),
            "exit_status": self.outcome.exit_status,
            "outcome": self.mission_outcome.to_dict(),
            "events": [{"t_s": t, "event": e} for t, e in self.outcome.events],
            "duration_s": self.log.duration_s,
            "seed": self.seed,
            "config": {"dt_s": self.config.dt_s, "integrator": self.config.integrator,
                       "fixed_pitch": self.config.fixed_pitch,
                       "faults": [str(f) for f in self.config.faults]},
            "gains": {**self.gains.to_dict(), "source": self.gains.source},
            "vehicle": vehicle.source,
        }


def geofence_extent(outcome: SimOutcome, vehicle) -> dict:
    """``inside``, ``max_radius_m`` and ``max_altitude_m`` of MissionResult.geofence, without its
    critical and nominal predictions (a Monte Carlo row keeps only these)."""
    from zgtool.safety.geofence import Geofence

    inside, radius_m, altitude_m = Geofence(vehicle).track_extent(outcome.log.stack(POS))
    return {"inside": inside, "max_radius_m": radius_m, "max_altitude_m": altitude_m}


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
    require_in_range("seed", seed, 0, SEED_MAX)
    from zgtool.report.assess import assess_log

    outcome = simulate_mission(vehicle, gains, config, np.random.default_rng(seed), progress, truth)
    measured = assess_log(outcome.log, vehicle)         # what score_simulated(log, vehicle) gives
    return MissionResult(outcome, measured.score, score_simulated(outcome.log, vehicle, True), gains, config, seed,
                         measured)


def write_run(result: MissionResult, vehicle, out_dir: Path, json_path: Path | None = None,
              figures: bool = True) -> dict[str, Path]:
    """The run folder: flight.csv (SPEC 4.1), flight.ulg, summary.json, mission.png and the
    microgravity report.html (what `zgtool report flight.csv --html` writes). ``figures=False``
    leaves out the two rendered files (mission.png, report.html); the others are the same."""
    out_dir = Path(out_dir)
    paths = {"csv": out_dir / "flight.csv", "ulog": out_dir / "flight.ulg", "json": out_dir / "summary.json"}
    write_log(result.log, paths["csv"])
    write_log(result.log, paths["ulog"])
    summary = result.to_dict(vehicle)
    write_json(paths["json"], summary)
    if json_path is not None:
        write_json(json_path, summary)
    if figures:
        paths.update(_write_figures(result, vehicle, out_dir))
    return paths


def _write_figures(result: MissionResult, vehicle, out_dir: Path) -> dict[str, Path]:
    """mission.png and report.html; matplotlib loads only here."""
    from zgtool.figures import save_figure
    from zgtool.report.assess import assess_log
    from zgtool.report.html import write_html
    from zgtool.report.result import ReportResult
    from zgtool.sim.plot import mission_figure

    paths = {"figure": out_dir / "mission.png", "html": out_dir / "report.html"}
    save_figure(mission_figure(result.log, vehicle.mission.microgravity_threshold_g,
                               f"zgtool simulate ({vehicle.source}): longest window {result.score.longest_window_s:.2f} s "
                               f"measured, {result.score_true.longest_window_s:.2f} s true",
                               fixed_pitch=result.config.fixed_pitch), paths["figure"])
    assessment = result.assessment if result.assessment is not None else assess_log(result.log, vehicle)
    write_html(ReportResult((assessment,)), paths["html"], outcome=result.mission_outcome.describe())
    return paths
