"""`zgtool simulate --replay LOG`: force replay, trajectory replay, fault detector over the log."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from tests.test_diagnose import CASES, flight, reference
from zgtool.diagnosis.replay import replay_summary, signal_metrics


@pytest.fixture(scope="module")
def clean():
    return replay_summary(flight({}, 2), reference())[1]


@pytest.fixture(scope="module")
def dragged():
    return replay_summary(flight(CASES["body_drag"][0], 1), reference())[1]


def test_signal_metrics_analytic():
    y = np.sin(np.linspace(0.0, 20.0, 2001))
    perfect = signal_metrics(y, np.zeros_like(y), 0.1)
    assert perfect["nrmse"] == 0.0 and perfect["vaf_pct"] == 100.0 and perfect["time_in_tolerance"] == 1.0
    # residual of 10 % of the signal: VAF = 1 - 0.01 = 99 %, NRMSE = 0.1 rms(y)/range(y)
    part = signal_metrics(y, 0.1 * y, 0.05)
    assert part["vaf_pct"] == pytest.approx(99.0, abs=1e-9)
    assert part["nrmse"] == pytest.approx(0.1 * np.sqrt(np.mean(y * y)) / np.ptp(y), rel=1e-12)
    # |0.1 sin| <= 0.05 when |sin| <= 1/2: a third of the time for a uniform phase
    assert part["time_in_tolerance"] == pytest.approx(1.0 / 3.0, abs=0.01)


def test_clean_flight_replays_within_noise(clean):
    sig = clean["signals"]
    # vertical specific force: 50 m/s^2 swings explained to the 0.02 m/s^2 noise floor
    assert sig["acc_z"]["all"]["vaf_pct"] > 99.9 and sig["kin_z"]["all"]["vaf_pct"] > 99.9
    for name in ("acc_x", "acc_y", "acc_z", "kin_z"):
        assert sig[name]["all"]["time_in_tolerance"] > 0.95, (name, sig[name]["all"])
    for rotor in range(1, 5):   # servo model vs read-back: 0.3 us noise against a 2 us tolerance
        assert sig[f"servo_{rotor}"]["all"]["time_in_tolerance"] > 0.99
    for phase in ("ascent", "microgravity", "braking", "hold"):
        assert phase in sig["acc_z"]
    tr = clean["trajectory_replay"]
    assert tr["windows"] >= 10 and tr["vel_error_rms_mps"] < 0.5   # 1 s open loop, ~0.02 m/s velocity noise
    assert clean["fault_detector"] == "ran" and clean["faults"] == []
    assert clean["exit_status"] == "replayed"
    # apex planned 2 m under the 121.92 m ceiling (reference mission); position noise is 0.02 m
    assert 110.0 < clean["geofence"]["max_altitude_m"] < 121.92


def test_missing_drag_shows_in_the_fast_phases(clean, dragged):
    sig = dragged["signals"]
    # 60 % more drag at up to 40 m/s: several m/s^2 in ascent and braking, nothing in the hold
    assert sig["kin_z"]["ascent"]["time_in_tolerance"] < 0.5
    assert sig["acc_z"]["hold"]["time_in_tolerance"] > 0.9
    assert dragged["trajectory_replay"]["vel_error_rms_mps"] > 5 * clean["trajectory_replay"]["vel_error_rms_mps"]


def test_fault_detector_over_the_log():
    from zgtool.sim.actuators import FaultSpec
    from zgtool.tuning.defaults import resolve_gains
    from zgtool.sim.simulator import SimConfig, simulate_mission

    veh = reference()
    out = simulate_mission(veh, resolve_gains(veh), SimConfig(faults=(FaultSpec(2, "stuck", 12.0),)),
                           np.random.default_rng(5))
    summary = replay_summary(out.log, veh)[1]
    rotors = {f["rotor"]: f["detected_s"] for f in summary["faults"]}
    assert 2 in rotors
    # a stuck servo departs from its model as soon as the command moves: flagged within 1 s
    assert 12.0 <= rotors[2] <= 13.0


def test_replay_command_writes_the_run(tmp_path):
    from zgtool.cli.replay import replay_command
    from zgtool.io import write_log

    log_path = tmp_path / "flight.csv"
    write_log(flight({}, 2), log_path)
    before = log_path.read_bytes()
    out, js = tmp_path / "run", tmp_path / "replay.json"
    replay_command(dataclasses.replace(reference()), log_path, out, js)
    assert log_path.read_bytes() == before
    doc = json.loads(js.read_text())
    for key in ("faults", "geofence", "exit_status", "signals", "trajectory_replay"):
        assert key in doc
    assert (out / "replay.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
