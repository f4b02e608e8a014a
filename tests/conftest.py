"""Shared test fixtures. Real data under ../shared is optional: tests that need it skip.

Simulated flights of the reference vehicle (with effects switched on) and their diagnoses are made
once per test session (``fly``, ``diagnosed``) and shared by tests/test_diagnose.py and
tests/test_replay.py; so are the diagnoses of the labelled foreign flights (``foreign``)."""

from __future__ import annotations

from pathlib import Path

import dataclasses
import json

import numpy as np
import pytest
from hypothesis import settings

# Property tests draw their examples from a fixed seed (everything in the suite is seeded), and
# no per-example deadline: a loaded 2-core CI machine must not turn slowness into failures.
settings.register_profile("zgtool", derandomize=True, deadline=None)
settings.load_profile("zgtool")

REPO = Path(__file__).resolve().parents[1]


def _find_shared() -> Path:
    """``shared`` beside the checkout, or beside a folder that holds it (a worktree of it)."""
    for parent in REPO.parents:
        if (parent / "shared" / "SPEC.md").is_file():
            return parent / "shared"
    return REPO.parent / "shared"


SHARED = _find_shared()
DATA = REPO / "data"


@pytest.fixture
def shared_dir() -> Path:
    """``../shared`` beside the checkout; skip the test cleanly when it is absent."""
    if not (SHARED / "SPEC.md").is_file():
        pytest.skip("../shared is not present beside this checkout")
    return SHARED


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261212)


@pytest.fixture(scope="session")
def reference_vehicle():
    from zgtool.vehicle import load_vehicle

    return load_vehicle()


def _without_read_back(log):
    from zgtool.io.flightlog import FlightLog

    return FlightLog(log.t_s, {k: v for k, v in log.channels.items() if not k.startswith("servo_pos")},
                     log.mode, source=f"{log.source} (no read-back)")


@pytest.fixture(scope="session")
def fly(reference_vehicle):
    """``fly(effects, seed, park_altitude_m=None, read_back=True, wind_ned_mps=None)``: one simulated
    mission of the reference vehicle with ``effects`` switched on (its hold parked lower, or flown in
    a mean wind, when given), cached for the session; returns (the vehicle as diagnose sees it,
    without the effects; the log)."""
    from zgtool.sim.simulator import SimConfig, simulate_mission
    from zgtool.tuning.defaults import resolve_gains

    cache = {}

    def _fly(effects: dict, seed: int, park_altitude_m: float | None = None, read_back: bool = True,
             wind_ned_mps: tuple | None = None):
        key = (json.dumps(effects, sort_keys=True), seed, park_altitude_m, wind_ned_mps)
        veh = reference_vehicle
        if park_altitude_m is not None:
            veh = dataclasses.replace(veh, mission=dataclasses.replace(veh.mission, park_altitude_m=park_altitude_m))
        if key not in cache:
            config = SimConfig() if wind_ned_mps is None else SimConfig(wind_ned_mps=tuple(wind_ned_mps))
            out = simulate_mission(dataclasses.replace(veh, effects=effects), resolve_gains(reference_vehicle),
                                   config, np.random.default_rng(seed))
            assert out.exit_status == "completed", out.exit_status
            cache[key] = out.log
        return veh, (cache[key] if read_back else _without_read_back(cache[key]))

    return _fly


@pytest.fixture(scope="session")
def diagnosed(fly):
    """``diagnosed(effects, seed, **fly_options)``: the DiagnoseResult of that flight (diagnosed with
    the wind it was flown in, as a test engineer states the site's measured wind), cached."""
    from zgtool.diagnosis.select import Diagnoser

    cache = {}

    def _diagnosed(effects: dict, seed: int = 1, **options):
        key = (json.dumps(effects, sort_keys=True), seed, json.dumps(options, sort_keys=True))
        if key not in cache:
            veh, log = fly(effects, seed, **options)
            wind = options.get("wind_ned_mps") or (0.0, 0.0, 0.0)
            cache[key] = Diagnoser(veh, wind_ned_mps=wind).fit([log]).result_
        return cache[key]

    return _diagnosed


@pytest.fixture(scope="session")
def foreign(reference_vehicle):
    """``foreign(name)`` -> (label, DiagnoseResult) of a labelled foreign flight
    (``shared/foreign_flights``, an independent simulator of the reference vehicle), cached; the
    names are ``foreign.names``. Skips cleanly when the folder is absent."""
    folder = SHARED / "foreign_flights"
    if not (folder / "labels.json").is_file():
        pytest.skip("shared/foreign_flights is not present beside this checkout")
    from zgtool.diagnosis.select import diagnose_paths

    labels = json.loads((folder / "labels.json").read_text())
    cache = {}

    def _foreign(name: str):
        if name not in cache:
            cache[name] = diagnose_paths(reference_vehicle, [folder / name])
        return labels[name], cache[name]

    _foreign.names = sorted(labels)
    _foreign.folder = folder
    return _foreign
