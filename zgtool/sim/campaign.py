"""A Monte Carlo campaign as one result object (the library face of ``--monte-carlo N``)."""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

from zgtool.sim.montecarlo import Dispersions, run_monte_carlo, summarize
from zgtool.sim.simulator import SimConfig


@dataclass(frozen=True, eq=False)
class MonteCarloResult:
    """``runs``: one row per dispersed mission (draws, outcome, windows); ``summary``: the
    campaign's figures (what ``monte_carlo.json`` holds)."""

    runs: pd.DataFrame
    summary: dict
    seed: int

    def to_pandas(self) -> pd.DataFrame:
        return self.runs.copy()

    def to_dict(self) -> dict:
        return {**self.summary, "seed": self.seed}


def monte_carlo_result(vehicle, gains, base: SimConfig, n: int, seed: int, disp: Dispersions, *,
                       random_faults: bool = False, workers: int | None = None, progress=None) -> MonteCarloResult:
    runs = run_monte_carlo(vehicle, gains, base, n, seed, disp, random_faults=random_faults, workers=workers,
                           progress=progress)
    return MonteCarloResult(runs, summarize(runs, vehicle.mission.required_duration_s), seed)
