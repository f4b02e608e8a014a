"""Monte Carlo engines: the table depends only on the seed, never on the chunking, the worker count
or the engine (local processes or Dask); the Dask engine's refusals are one line."""

from __future__ import annotations

import socket
import sys

import pandas as pd
import pytest
from typer.testing import CliRunner

from zgtool.cli.main import app
from zgtool.sim.montecarlo import load_dispersions, rows_table, run_chunk, run_monte_carlo
from zgtool.sim.simulator import SimConfig
from zgtool.tuning.defaults import resolve_gains

#: 10 s of simulated flight reaches ~105 m and the coast, and random faults land on both sides of
#: the limit (window 6-20 s): detected, undetected and after-the-end rows, at ~0.4 s per run.
SHORT = SimConfig(max_time_s=10.0)
N, SEED = 4, 3


@pytest.fixture(scope="module")
def campaign(reference_vehicle):
    return reference_vehicle, resolve_gains(reference_vehicle), SHORT, N, SEED, load_dispersions()


@pytest.fixture(scope="module")
def local_table(campaign):
    return run_monte_carlo(*campaign, random_faults=True, workers=2)


def test_chunk_size_does_not_change_the_table(campaign, local_table):
    # Run i draws from the i-th child of SeedSequence(seed) alone, so chunks of 1, 3 and all 4
    # runs give the same rows bit for bit (exact equality, no tolerance: same arithmetic).
    for runs in (1, 3, N):
        df = run_monte_carlo(*campaign, random_faults=True, workers=1, chunk_runs=runs)
        pd.testing.assert_frame_equal(df, local_table, check_exact=True)
    assert list(local_table["run"]) == list(range(N)) and local_table["seed"].nunique() == N
    assert local_table["fault"].str.len().gt(0).all()                 # every run drew a fault
    vehicle, gains, base, _, seed, disp = campaign
    # one chunk of runs 2 and 0, out of order: the same rows as in the campaign, in run order
    rows = rows_table(run_chunk(vehicle, gains, base, disp, seed, [2, 0], True))
    pd.testing.assert_frame_equal(rows, local_table.iloc[[0, 2]].reset_index(drop=True), check_exact=True)


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    import logging

    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                                  silence_logs=logging.ERROR) as c:
        yield c


def test_dask_engine_gives_the_local_table(campaign, local_table, cluster):
    # The same seed on a 2-worker LocalCluster (started here, reached by its address) and on a
    # LocalCluster the engine starts and closes itself: every column equal to the local engine's.
    psutil = pytest.importorskip("psutil")
    df = run_monte_carlo(*campaign, random_faults=True, engine="dask", scheduler=cluster.scheduler_address)
    pd.testing.assert_frame_equal(df, local_table, check_exact=True)
    before = {p.pid for p in psutil.Process().children(recursive=True)}
    done = []
    df = run_monte_carlo(*campaign, random_faults=True, engine="dask", workers=2, chunk_runs=1,
                         progress=lambda k, n: done.append((k, n)))
    pd.testing.assert_frame_equal(df, local_table, check_exact=True)
    assert done == [(k, N) for k in range(1, N + 1)]                  # progress from each future
    left = {p.pid for p in psutil.Process().children(recursive=True) if p.is_running()} - before
    assert not left, "the engine's LocalCluster outlived the campaign"


def test_cli_engine_dask_writes_the_local_table(tmp_path, local_table, cluster):
    out = tmp_path / "mc"
    res = CliRunner().invoke(app, ["simulate", "--monte-carlo", str(N), "--seed", str(SEED), "--max-time-s", "10",
                                   "--random-faults", "--engine", "dask", "--scheduler", cluster.scheduler_address,
                                   "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert (out / "monte_carlo.csv").read_text() == local_table.to_csv(index=False)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _refusal(tmp_path, *args) -> str:
    res = CliRunner().invoke(app, ["simulate", "--monte-carlo", "2", "--max-time-s", "2",
                                   "--out", str(tmp_path / "mc"), *args])
    err = res.stderr if hasattr(res, "stderr") else res.output
    assert res.exit_code == 1 and err.count("\n") == 1 and "Traceback" not in err, err
    assert not (tmp_path / "mc").exists()
    return err


def test_cli_refuses_an_unreachable_scheduler_in_one_line(tmp_path, monkeypatch):
    pytest.importorskip("distributed")
    import zgtool.sim.engines as engines

    monkeypatch.setattr(engines, "CONNECT_TIMEOUT_S", 1.0)            # nothing listens: no need to wait
    addr = f"tcp://127.0.0.1:{_free_port()}"
    err = _refusal(tmp_path, "--engine", "dask", "--scheduler", addr)
    assert err.startswith(f"zgtool: error: --scheduler '{addr}': cannot connect to the Dask scheduler"), err
    err = _refusal(tmp_path, "--engine", "dask", "--scheduler", "nonsense://x")
    assert err.startswith("zgtool: error: --scheduler 'nonsense://x': cannot connect"), err


def test_cli_engine_refusals_name_the_flag(tmp_path, monkeypatch):
    err = _refusal(tmp_path, "--engine", "spark")
    assert err.startswith("zgtool: error: --engine 'spark': unknown engine; one of local, dask"), err
    err = _refusal(tmp_path, "--scheduler", "tcp://127.0.0.1:8786")
    assert "needs engine 'dask'" in err, err
    monkeypatch.setitem(sys.modules, "distributed", None)             # as if dask were not installed
    err = _refusal(tmp_path, "--engine", "dask")
    assert err.startswith("zgtool: error: --engine 'dask': needs dask.distributed") and \
        "pip install 'zgtool[dask]'" in err, err
