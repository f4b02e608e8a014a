"""The Monte Carlo's misses explained by the noise budget's switches.

A run misses when its true specific force does not stay under the vehicle's threshold for the
required duration. Each miss is flown again with every contributor of the budget
(zgtool.sim.budget.CONTRIBUTORS) switched off in turn, alone, on the same dispersed build and
the same noise seed; the contributors whose removal alone gives the required window are the
ones that explain it. A miss no single switch rescues is left to their interaction (it says so:
``rescued_by`` is empty). Switching one source of randomness off also shifts the draws of the
others that follow it in the run's stream (as in the budget): read a rescue as "without it, this
run held", not as a decomposition.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from zgtool.report.quick import longest_windows_s
from zgtool.sim.budget import CONTRIBUTORS, switched_off
from zgtool.sim.montecarlo import Dispersions, run_job
from zgtool.sim.simulator import TRUE_ACC, SimConfig, simulate_mission


@dataclass(frozen=True)
class MissExplanation:
    """One missed run: its index and mean wind, its true longest window (s), and the longest
    window without each contributor (s)."""

    run: int
    wind_mps: float
    longest_window_true_s: float
    without_s: dict[str, float]
    required_s: float

    @property
    def rescued_by(self) -> tuple[str, ...]:
        return tuple(name for name, s in self.without_s.items() if s >= self.required_s)

    def to_dict(self) -> dict:
        return {"run": self.run, "wind_mps": self.wind_mps, "longest_window_true_s": self.longest_window_true_s,
                "longest_window_true_without_s": dict(self.without_s), "rescued_by": list(self.rescued_by)}


def _true_window_s(build, truth, gains, config: SimConfig, seed: int, threshold_g: float) -> float:
    log = simulate_mission(build, gains, config, np.random.default_rng(seed), truth=truth).log
    return float(longest_windows_s(log, TRUE_ACC, (threshold_g,))[0])


def explain_miss(vehicle, gains, base: SimConfig, disp: Dispersions, seed: int, index: int,
                 contributors: Sequence[str] = CONTRIBUTORS) -> MissExplanation:
    """Run ``index`` of the nominal campaign (no random faults) flown with each contributor off."""
    job = run_job(vehicle, gains, base, disp, seed, index, False)
    threshold = vehicle.mission.microgravity_threshold_g
    longest = _true_window_s(job.build, job.truth, job.gains, job.config, job.seed, threshold)
    without = {}
    for name in contributors:
        build, truth, config = switched_off(name, job.build, job.truth, job.config)
        without[name] = _true_window_s(build, truth, job.gains, config, job.seed, threshold)
    wind = float(np.hypot(*job.config.wind_ned_mps[:2]))
    return MissExplanation(index, wind, longest, without, vehicle.mission.required_duration_s)


def explain_misses(vehicle, gains, base: SimConfig, disp: Dispersions, seed: int, runs: Sequence[int],
                   progress: Callable[[int], None] | None = None) -> tuple[MissExplanation, ...]:
    """``explain_miss`` for each of ``runs`` (the indices a campaign's table names as misses)."""
    out = []
    for k, index in enumerate(runs):
        out.append(explain_miss(vehicle, gains, base, disp, seed, int(index)))
        if progress is not None:
            progress(k + 1)
    return tuple(out)


def tally(explanations: Sequence[MissExplanation]) -> dict[str, int]:
    """How many misses each contributor rescues alone, and how many no single one does."""
    counts = {name: sum(name in e.rescued_by for e in explanations) for name in CONTRIBUTORS}
    counts["none alone"] = sum(not e.rescued_by for e in explanations)
    return counts


def missed_runs(runs, required_s: float) -> list[int]:
    """Indices of a nominal campaign's table (``run_monte_carlo``) whose true window falls short."""
    short = runs["longest_window_true_s"] < required_s
    return [int(i) for i in runs.loc[short, "run"]]


def misses_summary(explanations: Sequence[MissExplanation]) -> dict:
    """What ``monte_carlo.json`` holds of the misses: each one, and the tally."""
    return {"misses": [e.to_dict() for e in explanations], "misses_rescued_by": tally(explanations)}
