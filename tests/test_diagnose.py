"""zgtool diagnose: flights the simulator makes with one effect switched on, diagnosed against the
vehicle without it, must name that effect, bracket its true value and at least halve the gap;
a flight with no hidden effect must give "none".

Flights are simulated once per session (about 2-3 s each) and shared with tests/test_replay.py.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from zgtool.diagnosis.select import DETECTION_DELTA_BIC, Diagnoser, effective_n, lag1
from zgtool.io.flightlog import FlightLog

#: effect -> (the [effects] table flown, the parameter checked, its true value, relative tolerance).
#: Tolerances: a few times the 95 % interval widths seen on these flights (benchmarks/bench_diagnose.py),
#: i.e. what the sensor noise (0.044 m/s^2 accelerometer, 0.02 m/s velocity, 0.3 us servo read-back,
#: 1 sigma) and the model's own floor allow.
CASES = {
    "body_drag": ({"body_drag": {"drag_coefficient_factor": 1.6}}, "drag_coefficient_factor", 1.6, 0.02),
    "rotor_inflow": ({"rotor_inflow": {"climb_slope_n_per_mps": 0.6}}, "climb_slope_n_per_mps", 0.6, 0.05),
    "accel_bias": ({"accel_bias": {"bias_z_mps2": 0.25}}, "bias_z_mps2", 0.25, 0.10),
    "servo_lag": ({"servo_lag": {"time_constant_s": 0.11}}, "time_constant_s", 0.11, 0.02),
    "actuator_delay": ({"actuator_delay": {"delay_s": 0.024}}, "delay_s", 0.024, 0.05),
    "servo_deadband": ({"servo_deadband": {"deadband_us": 12.0}}, "deadband_us", 12.0, 0.05),
}
_FLIGHTS: dict = {}
_RESULTS: dict = {}


def reference():
    from zgtool.vehicle import load_vehicle

    return load_vehicle()


def flight(effects: dict, seed: int) -> FlightLog:
    """One simulated mission of the reference vehicle with ``effects`` switched on (cached)."""
    from zgtool.tuning.defaults import resolve_gains
    from zgtool.sim.simulator import SimConfig, simulate_mission

    key = (json.dumps(effects, sort_keys=True), seed)
    if key not in _FLIGHTS:
        base = reference()
        veh = dataclasses.replace(base, effects=effects)
        out = simulate_mission(veh, resolve_gains(base), SimConfig(), np.random.default_rng(seed))
        _FLIGHTS[key] = out.log
    return _FLIGHTS[key]


def diagnosed(name: str, seed: int = 1):
    key = (name, seed)
    if key not in _RESULTS:
        effects = CASES[name][0] if name in CASES else {}
        _RESULTS[key] = Diagnoser(reference()).fit([flight(effects, seed)]).result_
    return _RESULTS[key]


@pytest.mark.parametrize("name", list(CASES))
def test_names_the_hidden_effect_and_brackets_its_value(name):
    _, param, truth, rel_tol = CASES[name]
    r = diagnosed(name)
    assert r.effect == name, [(row["effect"], round(row["delta_bic"], 1)) for row in r.ranking[:3]]
    p = r.parameters[param]
    lo, hi = p["interval"]
    assert lo <= truth <= hi, (p, truth)
    assert abs(p["value"] - truth) <= rel_tol * truth
    assert r.gap_after <= 0.5 * r.gap_before, (r.gap_before, r.gap_after)
    # found in turn: nothing else clears the threshold once the effect is in the model
    assert [e["effect"] for e in r.effects] == [name], r.stopped
    assert r.stopped["delta_bic"] < DETECTION_DELTA_BIC
    # the winner clears the calibrated threshold and every other candidate scores lower
    assert r.ranking[0]["effect"] == name and r.ranking[0]["delta_bic"] > DETECTION_DELTA_BIC
    assert all(row["delta_bic"] < r.ranking[0]["delta_bic"] for row in r.ranking[1:])


def test_no_hidden_effect_gives_none():
    r = diagnosed("none", seed=2)
    assert r.effect == "none"
    assert r.parameters == {}
    assert r.gap_after == r.gap_before
    assert max(row["delta_bic"] for row in r.ranking) < DETECTION_DELTA_BIC
    # the model as given explains a clean flight down to a few noise floors (1 = noise only)
    assert r.gap_before < 5.0
    log = flight({}, 2)   # without servo read-back the commands go through the servo model
    stripped = FlightLog(log.t_s, {k: v for k, v in log.channels.items() if not k.startswith("servo_pos")},
                         log.mode, source="<no read-back>")
    assert Diagnoser(reference()).fit([stripped]).result_.effect == "none"


def test_sensor_bias_shows_in_the_accelerometer_only():
    """accel_bias moves the accelerometer channel, not the specific force from the velocity."""
    r = diagnosed("accel_bias")
    before = r.rms_before
    assert before["acc_z"] > 0.2          # the 0.25 m/s^2 bias, less the filter edges
    assert before["kin_z"] < 0.1          # kinematic channel: noise floor (~0.05 m/s^2)
    d = diagnosed("body_drag")           # a real force moves both, by the same amount
    assert d.rms_before["kin_z"] > 1.0 and abs(d.rms_before["kin_z"] / d.rms_before["acc_z"] - 1.0) < 0.05


def test_drag_and_inflow_are_told_apart():
    """Look-alikes: both change the vertical force with speed; the w|w| against linear-in-climb
    signatures separate them by far more than the detection threshold."""
    for name, rival in (("body_drag", "rotor_inflow"), ("rotor_inflow", "body_drag")):
        scores = {row["effect"]: row["delta_bic"] for row in diagnosed(name).ranking}
        assert scores[name] - scores[rival] > 3 * DETECTION_DELTA_BIC, scores


def test_held_out_flight():
    """Fitted on one drag flight, the effect closes the gap on another one (other noise seed);
    on a flight without the effect it opens it."""
    veh = reference()
    effects = CASES["body_drag"][0]
    r = Diagnoser(veh).fit([flight(effects, 1), flight(effects, 3)]).result_
    assert r.effect == "body_drag" and r.held_out
    assert r.gap_after <= 0.5 * r.gap_before
    wrong = Diagnoser(veh).fit([flight(effects, 1), flight({}, 2)]).result_
    assert wrong.gap_after > wrong.gap_before


def test_servo_effect_without_read_back_positions():
    """Without servo_pos_us_* the commands go through the servo model into the forces."""
    log = flight(CASES["servo_lag"][0], 1)
    stripped = FlightLog(log.t_s, {k: v for k, v in log.channels.items() if not k.startswith("servo_pos")},
                         log.mode, source="<no read-back>")
    r = Diagnoser(reference()).fit([stripped]).result_
    assert r.effect == "servo_lag"
    assert abs(r.parameters["time_constant_s"]["value"] - 0.11) < 0.005   # 5 % of tau
    assert r.gap_after <= 0.5 * r.gap_before


def test_effective_sample_size_of_ar1(rng):
    """N_eff = N (1 - rho)/(1 + rho) for an AR(1) series (Wilks eq. 5.12); the lag-1 estimate of
    rho has standard error ~ sqrt((1 - rho^2)/N) = 0.006 for N = 20000."""
    n, rho = 20000, 0.8
    e = rng.standard_normal(n)
    x = np.empty(n)
    x[0] = e[0]
    for k in range(1, n):
        x[k] = rho * x[k - 1] + math.sqrt(1 - rho * rho) * e[k]
    assert abs(lag1(x) - rho) < 0.03
    assert abs(effective_n(x) / (n * (1 - rho) / (1 + rho)) - 1.0) < 0.1
    assert abs(lag1(rng.standard_normal(n))) < 4 / math.sqrt(n)


def test_cli_json_and_vehicle(tmp_path):
    from zgtool.cli.main import app
    from zgtool.io import write_log
    from zgtool.vehicle import load_vehicle

    log_path = tmp_path / "flight.csv"
    write_log(flight(CASES["accel_bias"][0], 1), log_path)
    before = log_path.read_bytes()
    out_json, out_veh = tmp_path / "d.json", tmp_path / "fitted.toml"
    out_html = tmp_path / "d.html"
    res = CliRunner().invoke(app, ["diagnose", str(log_path), "--json", str(out_json),
                                   "--write-vehicle", str(out_veh), "--html", str(out_html)])
    assert res.exit_code == 0, res.output
    assert log_path.read_bytes() == before                       # input untouched
    doc = json.loads(out_json.read_text())
    for key in ("effect", "parameters", "gap_before", "gap_after", "ranking"):
        assert key in doc
    assert doc["effect"] == "accel_bias"
    assert [e["effect"] for e in doc["effects"]] == ["accel_bias"] and len(doc["steps"]) == 1
    # sensor-only effect: the re-simulated trajectory gap (m/s) is the same before and after
    assert doc["gap_before_trajectory"] == doc["gap_after_trajectory"] > 0.0
    assert "effects found in turn" in res.output
    assert {row["effect"] for row in doc["ranking"]} >= set(CASES) | {"rotor_speed_droop", "ground_effect"}
    veh = load_vehicle(out_veh)                                   # the written file loads
    assert abs(veh.effects["accel_bias"]["bias_z_mps2"] - 0.25) < 0.025
    assert veh.thrust_curve.curve is not None                     # its stand path still resolves
    page = out_html.read_text()
    assert "accel_bias" in page and "data:image/png;base64," in page and "Effects found in turn" in page
    bad = CliRunner().invoke(app, ["diagnose", str(tmp_path / "missing.csv")])
    assert bad.exit_code == 1


#: Two effects at once: (the [effects] flown, [(effect, parameter, truth, relative tolerance)] in the
#: order they must be found: the larger gap first). Tolerances as in CASES.
PAIRS = {
    "drag+bias": ({"body_drag": {"drag_coefficient_factor": 1.6}, "accel_bias": {"bias_z_mps2": 0.25}},
                  [("body_drag", "drag_coefficient_factor", 1.6, 0.02), ("accel_bias", "bias_z_mps2", 0.25, 0.10)]),
    "lag+inflow": ({"rotor_inflow": {"climb_slope_n_per_mps": 0.6}, "servo_lag": {"time_constant_s": 0.11}},
                   [("servo_lag", "time_constant_s", 0.11, 0.02), ("rotor_inflow", "climb_slope_n_per_mps", 0.6, 0.05)]),
}


@pytest.mark.parametrize("pair", list(PAIRS))
def test_two_effects_found_in_turn(pair):
    effects, truths = PAIRS[pair]
    r = Diagnoser(reference()).fit([flight(effects, 1)]).result_
    assert [e["effect"] for e in r.effects] == [t[0] for t in truths], (r.stopped, r.ranking[:2])
    assert r.effect == truths[0][0]
    for e, (name, param, truth, rel_tol) in zip(r.effects, truths):
        p = e["parameters"][param]
        assert p["interval"][0] <= truth <= p["interval"][1], (name, p)
        assert abs(p["value"] - truth) <= rel_tol * truth, (name, p)
        assert e["score"] > DETECTION_DELTA_BIC
    # every step closes the gap further, the pair at least halves it
    gaps = [r.gap_before] + [s["gap_after"] for s in r.steps]
    assert all(b < a for a, b in zip(gaps, gaps[1:])), gaps
    assert r.gap_after <= 0.5 * r.gap_before
    # and the search stopped because the third-best fell below the threshold
    assert r.stopped["reason"].startswith("best remaining") and r.stopped["delta_bic"] < DETECTION_DELTA_BIC
    # the written [effects] carry both
    assert set(r.effects_table()) == {t[0] for t in truths}


def test_trajectory_gap_shrinks_for_drag():
    """Re-simulated: 1 s open-loop windows from the logged state. With 60 % more drag than the
    model at up to 40 m/s the velocity error is metres per second; with the fitted factor it falls
    to the clean flight's level (~0.13 m/s: position/velocity noise 0.02 m/s and the 1 s window)."""
    r = diagnosed("body_drag")
    assert r.gap_before_trajectory > 1.0
    assert r.gap_after_trajectory < 0.2 * r.gap_before_trajectory
    assert r.gap_after_trajectory < 0.3
    assert "m/s" in r.to_dict()["gap_trajectory_definition"]
    # an accelerometer bias does not act on the body: the re-simulated trajectory cannot change
    b = diagnosed("accel_bias")
    assert b.effect == "accel_bias" and b.gap_after_trajectory == b.gap_before_trajectory


def low_hover(effects: dict, seed: int = 1):
    """The reference vehicle with its hold parked 0.6 m over the ground (skids; hubs 0.3 m higher)."""
    from zgtool.tuning.defaults import resolve_gains
    from zgtool.sim.simulator import SimConfig, simulate_mission

    base = reference()
    veh = dataclasses.replace(base, mission=dataclasses.replace(base.mission, park_altitude_m=0.6))
    key = (json.dumps(effects, sort_keys=True), seed, "low hover")
    if key not in _FLIGHTS:
        out = simulate_mission(dataclasses.replace(veh, effects=effects), resolve_gains(base), SimConfig(),
                               np.random.default_rng(seed))
        assert out.exit_status == "completed"
        _FLIGHTS[key] = out.log
    return veh, _FLIGHTS[key]


def test_ground_effect_in_a_low_hover():
    veh, log = low_hover({"ground_effect": {"strength": 1.0}})
    alt = -log["pos_d_m"]
    hold = log.mode == "hold"
    # the flight can show it: seconds of hover within 1 m of the ground, where the hub height
    # z <= 1.3 m gives (R/4z)^2 >= 0.4 % thrust (Cheeseman & Bennett), 0.04 m/s^2 at 1 g
    assert np.sum(hold & (alt < 1.0) & (alt > 0.05)) / log.rate_hz > 2.0
    r = Diagnoser(veh).fit([log]).result_
    assert r.effect == "ground_effect", r.ranking[:3]
    p = r.parameters["strength"]
    assert p["interval"][0] <= 1.0 <= p["interval"][1] and p["interval"][0] > 0.0, p
    assert r.gap_after <= 0.5 * r.gap_before
    veh, clean = low_hover({}, 2)
    assert Diagnoser(veh).fit([clean]).result_.effect == "none"


def test_ground_effect_is_not_observable_on_the_reference_mission():
    """The limit, documented: the reference mission leaves the ground at 5 g and the first sample
    the replay can use (1 s of filter margin after ground contact) is ~20 m up, where the ground
    effect's thrust gain is (0.33/(4*20))^2 ~ 2e-5. Its signature on the used samples is then below
    the accelerometer's noise floor, so no flight of this mission can name it."""
    from zgtool.diagnosis.candidates import Context, candidate
    from zgtool.diagnosis.replay import prepare
    from zgtool.diagnosis.select import noise_floor, residuals

    veh = reference()
    ctx = Context(prepare(flight({"ground_effect": {"strength": 1.0}}, 1), veh), veh)
    d = ctx.data
    assert -d.x_full[d.index[d.use], 2].min() > 10.0
    sig = candidate("ground_effect").predict(ctx, [1.0]).acc[d.use, 2] - ctx.base.acc[d.use, 2]
    floor = noise_floor(residuals(ctx, ctx.base))["acc_z"]
    assert np.sqrt(np.mean(sig ** 2)) < floor, (np.sqrt(np.mean(sig ** 2)), floor)
