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
    threshold_g: float
    required_s: float

    def to_pandas(self) -> pd.DataFrame:
        return self.runs.copy()

    def plot(self):
        """The campaign's four panels (windows measured/true, 1e-2 g windows, outcomes, faults)
        as a matplotlib Figure (built without pyplot; save it with ``fig.savefig``)."""
        from zgtool.sim.plot import monte_carlo_figure

        return monte_carlo_figure(self.runs, self.summary, self.threshold_g, self.required_s)

    def to_dict(self) -> dict:
        return {**self.summary, "seed": self.seed}


def monte_carlo_result(vehicle, gains, base: SimConfig, n: int, seed: int, disp: Dispersions, *,
                       random_faults: bool = False, workers: int | None = None, progress=None,
                       engine: str = "local", scheduler: str | None = None) -> MonteCarloResult:
    runs = run_monte_carlo(vehicle, gains, base, n, seed, disp, random_faults=random_faults, workers=workers,
                           progress=progress, engine=engine, scheduler=scheduler)
    m = vehicle.mission
    return MonteCarloResult(runs, summarize(runs, m.required_duration_s), seed, m.microgravity_threshold_g,
                            m.required_duration_s)
