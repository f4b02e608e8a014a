"""The nominal Monte Carlo's misses explained by the noise budget's switches (zgtool.sim.misses)."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from zgtool.cli.main import app
from zgtool.sim.misses import explain_miss, missed_runs, misses_summary
from zgtool.sim.montecarlo import load_dispersions, run_chunk
from zgtool.sim.simulator import SimConfig
from zgtool.tuning.defaults import resolve_gains


def test_a_calm_air_miss_holds_without_the_gusts(reference_vehicle):
    # Run 57 of the nominal campaign, seed 1 (0.37 m/s of mean wind): a vertical gust's peak
    # breaks its window at 3.30 s; flown again on the same build and noise seed without the
    # gusts it holds 6.8 s. The explanation's own window is the campaign row's, to the bit.
    gains, disp = resolve_gains(reference_vehicle), load_dispersions()
    (row,) = run_chunk(reference_vehicle, gains, SimConfig(), disp, 1, [57], False)
    e = explain_miss(reference_vehicle, gains, SimConfig(), disp, 1, 57, contributors=("gusts", "mean_wind"))
    assert e.longest_window_true_s == row["longest_window_true_s"] < 4.0
    assert e.without_s["gusts"] >= 4.0 > e.without_s["mean_wind"]
    assert e.rescued_by == ("gusts",)
    assert misses_summary([e])["misses_rescued_by"]["gusts"] == 1


def test_missed_runs_are_the_rows_short_of_the_required_window():
    import pandas as pd

    runs = pd.DataFrame({"run": [0, 1, 2, 3], "longest_window_true_s": [5.1, 3.99, 4.0, 0.0]})
    assert missed_runs(runs, 4.0) == [1, 3]


def test_simulate_budget_with_monte_carlo_names_what_rescues_each_miss(tmp_path):
    # seed 1's first three runs: run 2 (1.99 m/s of wind, 3.73 s) is the one miss, and without
    # the gusts (or the mean wind) it holds
    out = CliRunner().invoke(app, ["simulate", "--monte-carlo", "3", "--seed", "1", "--budget", "--no-figures",
                                   "--out", str(tmp_path / "mc"), "--json", str(tmp_path / "mc.json")])
    assert out.exit_code == 0, out.output
    d = json.loads((tmp_path / "mc.json").read_text())
    (miss,) = d["misses"]
    assert miss["run"] == 2 and miss["longest_window_true_s"] < 4.0 <= miss["longest_window_true_without_s"]["gusts"]
    assert {"gusts", "mean_wind"} <= set(miss["rescued_by"]) and d["misses_rescued_by"]["gusts"] == 1
    assert "held without" in out.output
    assert json.loads((tmp_path / "mc" / "monte_carlo.json").read_text())["misses"] == d["misses"]
    refused = CliRunner().invoke(app, ["simulate", "--monte-carlo", "4", "--random-faults", "--budget",
                                       "--out", str(tmp_path / "mf")])
    assert refused.exit_code == 1 and "drop --random-faults" in refused.output
    assert len(refused.output.strip().splitlines()) == 1
