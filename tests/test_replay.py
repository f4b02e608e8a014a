"""`zgtool simulate --replay LOG`: force replay, trajectory replay, fault detector over the log."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from zgtool.diagnosis.replay import replay_summary, signal_metrics
from zgtool.io.flightlog import FlightLog

DRAG = {"body_drag": {"drag_coefficient_factor": 1.6}}


@pytest.fixture(scope="module")
def clean(fly, reference_vehicle):
    return replay_summary(fly({}, 2)[1], reference_vehicle)[1]


@pytest.fixture(scope="module")
def dragged(fly, reference_vehicle):
    return replay_summary(fly(DRAG, 1)[1], reference_vehicle)[1]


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
    assert clean["fault_detector"].startswith("ran over") and "no rotor flagged" in clean["fault_detector"]
    assert clean["faults"] == []
    assert clean["exit_status"] == "replayed" and clean["bridged_samples"] == 0
    # the microgravity score of the flight (zgtool.report.assess) reads the payload accelerometer
    # the log carries (SPEC 4.1): 25 ug/rtHz, ~1e-4 g over the 5 Hz band, so the 0-g phase's best
    # level held for the required time shows under 1e-3 g (the seed's requirement)
    mg = clean["microgravity"]
    assert mg is not None and mg["accelerometer"] == "payload", mg
    assert 5e-5 < mg["best_level_g_for_required_s"] < 1e-3, mg
    assert mg["windows"] and mg["threshold_g"] == 1e-3
    # apex planned 2 m under the 121.92 m ceiling (reference mission); position noise is 0.02 m
    assert 110.0 < clean["geofence"]["max_altitude_m"] < 121.92


def test_missing_drag_shows_in_the_fast_phases(clean, dragged):
    sig = dragged["signals"]
    # 60 % more drag at up to 40 m/s: several m/s^2 in the boost and the braking, nothing in the
    # hold. (The ascent phase also holds the 2 s wind-estimating hover at 5 m, where drag is
    # nothing: its share in tolerance mixes both; the braking is all fast flight.)
    assert sig["kin_z"]["braking"]["time_in_tolerance"] < 0.5
    assert sig["kin_z"]["ascent"]["time_in_tolerance"] < 0.9
    assert sig["acc_z"]["hold"]["time_in_tolerance"] > 0.9
    assert dragged["trajectory_replay"]["vel_error_rms_mps"] > 5 * clean["trajectory_replay"]["vel_error_rms_mps"]


def test_fault_detector_over_the_log(reference_vehicle):
    from zgtool.sim.actuators import FaultSpec
    from zgtool.tuning.defaults import resolve_gains
    from zgtool.sim.simulator import SimConfig, simulate_mission

    veh = reference_vehicle
    out = simulate_mission(veh, resolve_gains(veh), SimConfig(faults=(FaultSpec(2, "stuck", 20.0),)),
                           np.random.default_rng(5))
    summary = replay_summary(out.log, veh)[1]
    rotors = {f["rotor"]: f["detected_s"] for f in summary["faults"]}
    assert 2 in rotors
    # a stuck servo departs from its model as soon as the command moves: flagged within 1 s
    assert 20.0 <= rotors[2] <= 21.0
    assert f"rotor 2 flagged at {rotors[2]:.3f} s" in summary["fault_detector"]


def test_replay_tolerates_missing_samples(fly, reference_vehicle, clean):
    """NaN rows (a logger dropping samples) are bridged and counted, not a refusal."""
    log = fly({}, 2)[1]
    chans = {k: v.copy() for k, v in log.channels.items()}
    for k in ("acc_z_mps2", "pos_d_m", "servo_pos_us_3"):
        chans[k][2000:2002] = np.nan
    out = replay_summary(FlightLog(log.t_s, chans, log.mode, source="<holed>"), reference_vehicle)[1]
    assert out["bridged_samples"] == 2
    assert out["faults"] == []
    rms = out["signals"]["acc_z"]["all"]["rmse"]
    assert rms == pytest.approx(clean["signals"]["acc_z"]["all"]["rmse"], rel=0.05)


def test_cli_replay_json_has_a_microgravity_score(tmp_path, fly):
    """`simulate --replay LOG --json` carries the report's score (not null)."""
    from typer.testing import CliRunner

    from zgtool.cli.main import app
    from zgtool.io import write_log

    log_path = tmp_path / "flight.csv"
    write_log(fly({}, 2)[1], log_path)
    js = tmp_path / "r.json"
    res = CliRunner().invoke(app, ["simulate", "--replay", str(log_path), "--out", str(tmp_path / "run"),
                                   "--json", str(js)])
    assert res.exit_code == 0, res.output
    doc = json.loads(js.read_text())
    # scored on the payload accelerometer the flight carries: the 0-g phase holds under 1e-3 g
    assert isinstance(doc["microgravity"], dict) and 5e-5 < doc["microgravity"]["best_level_g_for_required_s"] < 1e-3


def test_replay_command_writes_the_run(tmp_path, fly, reference_vehicle):
    from zgtool.cli.replay import replay_command
    from zgtool.io import write_log

    log_path = tmp_path / "flight.csv"
    write_log(fly({}, 2)[1], log_path)
    before = log_path.read_bytes()
    out, js = tmp_path / "run", tmp_path / "replay.json"
    replay_command(dataclasses.replace(reference_vehicle), log_path, out, js)
    assert log_path.read_bytes() == before
    doc = json.loads(js.read_text())
    for key in ("faults", "geofence", "exit_status", "signals", "trajectory_replay"):
        assert key in doc
    assert (out / "replay.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
