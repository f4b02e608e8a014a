"""zgtool diagnose: on flights of another simulator (the labelled foreign flights) and on zgtool's
own, a flight with one effect must have it named, its parameter near the truth and the physical
gap at least halved; a flight with none must give "none".

Flights and diagnoses are made once per session (tests/conftest.py: ``fly``, ``diagnosed``,
``foreign``); each diagnosis takes a few seconds, so the per-flight tests are marked slow.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from zgtool.diagnosis.noise import noise_bandwidth_hz, thrust_uncertainty_n, white_density
from zgtool.diagnosis.select import DETECTION_DELTA_BIC, GAP_MARGIN, Diagnoser, effective_n, lag1
from zgtool.io.flightlog import FlightLog

#: effect -> (the [effects] table flown, the parameter checked, its true value, relative tolerance).
#: Tolerances: a few times the 95 % interval widths seen on these flights (benchmarks/bench_diagnose.py):
#: what the sensor noise and the model's floor (thrust-curve uncertainty) allow.
CASES = {
    "body_drag": ({"body_drag": {"drag_coefficient_factor": 1.6}}, "drag_coefficient_factor", 1.6, 0.02),
    "rotor_inflow": ({"rotor_inflow": {"climb_slope_n_per_mps": 0.6}}, "climb_slope_n_per_mps", 0.6, 0.1),
    "accel_bias": ({"accel_bias": {"bias_z_mps2": 0.25}}, "bias_z_mps2", 0.25, 0.10),
    # 0.1 s: +33 % on the vehicle file's 0.075 s, at the edge of the +-30 % the tuner holds margins for
    "servo_lag": ({"servo_lag": {"time_constant_s": 0.10}}, "time_constant_s", 0.10, 0.03),
    # 16 ms: an unmodelled 20-24 ms (5-6 control periods) costs the 0-g loop, crossing over at
    # 17 Hz for the gusts, more phase than it has there, and the mission aborts or is cut
    "actuator_delay": ({"actuator_delay": {"delay_s": 0.016}}, "delay_s", 0.016, 0.1),
    # 15 us: on the 0-g loop with the disturbance observer a 12 us band shows in the forces only
    # at 1.4 noise units (the gap halves from about 2 and up; the floor of these flights is 0.8)
    "servo_deadband": ({"servo_deadband": {"deadband_us": 15.0}}, "deadband_us", 15.0, 0.1),
}

#: Foreign labels -> (parameter, plausible interval from the label). Factors, times and widths:
#: the label within 10 % (a model-form error of the other simulator's servo or drag law of that
#: size is what "moderate" flights leave); accelerometer bias within 0.01 m/s^2 per axis (1 mg:
#: the noise model's accelerometer tolerance); rotor-speed droop: the label is a speed fraction
#: lost per `energy_ref_j`, i.e. fraction_per_kj = value / (energy_ref_j / 1000), within 15 %;
#: ground effect: Cheeseman & Bennett's strength 1 within a factor 2; rotor inflow: a climb
#: slope between 0.1 and 2 times T_hover / v_hover of the reference rotor (22 N / 5.2 m/s), the
#: range momentum theory with a blade lift slope allows (Leishman, Principles of Helicopter
#: Aerodynamics, 2nd ed., sec. 3.3).
FACTOR_TOLERANCE = 0.10


def plausible(label: dict) -> dict[str, tuple[float, float]]:
    effect, value = label["effect"], float(label["value"])
    if effect == "accel_bias":
        return {f"bias_{a}_mps2": (b - 0.01, b + 0.01) for a, b in zip("xyz", label["extra"]["bias"])}
    if effect == "rotor_speed_droop":
        per_kj = value / (label["extra"]["energy_ref_j"] / 1000.0)
        return {"fraction_per_kj": (0.85 * per_kj, 1.15 * per_kj)}
    if effect == "ground_effect":
        return {"strength": (0.5, 2.0)}
    if effect == "rotor_inflow":
        return {"climb_slope_n_per_mps": (0.1 * 22.0 / 5.2, 2.0 * 22.0 / 5.2)}
    param = {"body_drag": "drag_coefficient_factor", "servo_lag": None, "servo_deadband": "deadband_us",
             "actuator_delay": "delay_s"}[effect]
    if effect == "servo_lag":   # the label is a factor on the reference servo's time constant
        return {"time_constant_s": (0.075 * value * (1 - FACTOR_TOLERANCE), 0.075 * value * (1 + FACTOR_TOLERANCE))}
    return {param: (value * (1 - FACTOR_TOLERANCE), value * (1 + FACTOR_TOLERANCE))}


FOREIGN = [f"{i:02d}_{name}.csv" for i, name in enumerate(
    ("none", "none", "none", "body_drag", "servo_lag", "servo_deadband", "actuator_delay", "accel_bias",
     "rotor_speed_droop", "ground_effect", "rotor_inflow"))]


@pytest.mark.slow
@pytest.mark.parametrize("name", FOREIGN)
def test_foreign_flight_named_and_gap_halved(foreign, name):
    label, r = foreign(name)
    summary = (r.effect, r.stopped, [(row["effect"], round(row["delta_bic"], 1)) for row in r.ranking[:3]])
    assert r.effect == label["effect"], summary
    if label["effect"] == "none":
        assert r.parameters == {} and r.gap_after == r.gap_before
        assert "why" in r.stopped and r.stopped["effect"] in {row["effect"] for row in r.ranking}
        return
    for param, (lo, hi) in plausible(label).items():
        assert lo <= r.parameters[param]["value"] <= hi, (param, r.parameters[param], (lo, hi))
    # halved, or (an effect seen only near the ground, where the flight spends a few seconds)
    # brought down to the level the clean flights of the same simulator leave
    clean = max(foreign(n)[1].gap_before for n in FOREIGN[:3])
    assert r.gap_after <= max(0.5 * r.gap_before, clean), (r.gap_before, r.gap_after, clean)
    # the first effect found is the flight's; on 10_rotor_inflow the search goes on to add drag and
    # lag, which absorb part of the difference between zgtool's inflow law (one slope, linear in
    # climb) and the other simulator's: a limit of the effect library, not of the selection
    assert r.effects[0]["effect"] == label["effect"]


@pytest.mark.slow
@pytest.mark.parametrize("name", list(CASES))
def test_own_flight_names_the_hidden_effect(diagnosed, name):
    effects, param, truth, rel_tol = CASES[name]
    r = diagnosed(effects)
    assert r.effect == name, (r.stopped, [(row["effect"], round(row["delta_bic"], 1)) for row in r.ranking[:3]])
    assert abs(r.parameters[param]["value"] - truth) <= rel_tol * truth, r.parameters[param]
    assert r.gap_after <= 0.5 * r.gap_before, (r.gap_before, r.gap_after)
    assert r.ranking[0]["delta_bic"] > DETECTION_DELTA_BIC


@pytest.mark.slow
def test_lateral_drag_is_not_observable_on_the_reference_mission(diagnosed):
    """The limit, documented: the reference mission flies straight up and down (lateral ground
    speed well under 1 m/s, no wind in the replay), where 2.5x the lateral drag area adds
    0.5 rho (1.5 x 0.12 m^2) v^2 / 9 kg < 0.015 m/s^2, about the accelerometer channel's floor.
    The fit points the right way, with an interval that holds the truth and is too wide (more
    than +-25 %) for the effect to clear the evidence needed: nothing is named."""
    r = diagnosed({"body_drag": {"lateral_drag_factor": 2.5}})
    assert r.effect == "none", r.stopped
    drag = next(row for row in r.ranking if row["effect"] == "body_drag")["parameters"]["lateral_drag_factor"]
    lo, hi = drag["interval"]
    assert lo <= 2.5 <= hi and hi - lo > 0.5 * 2.5, drag


@pytest.mark.slow
def test_sensor_and_force_evidence_are_separate(diagnosed):
    """accel_bias moves the sensor channel (accelerometer minus kinematics), where force errors
    cancel; a real force (drag) moves the accelerometer channel and never the sensor channel."""
    moved = {name: next(row for row in diagnosed(CASES[name][0]).ranking if row["effect"] == name)["channels_moved"]
             for name in ("accel_bias", "body_drag")}
    assert {"sens_x", "sens_y", "sens_z"} <= set(moved["accel_bias"])
    assert "acc_z" in moved["body_drag"] and not any(c.startswith("sens") for c in moved["body_drag"])
    r = diagnosed(CASES["accel_bias"][0])
    assert r.rms_before["sens_z"] > 0.2 and r.rms_after["sens_z"] < 0.05   # the 0.25 m/s^2 bias, removed


@pytest.mark.slow
def test_held_out_flight(fly):
    """Fitted on one drag flight, the effect halves the gap on another (other noise seed); on a
    flight without the effect it opens it."""
    veh, fit_log = fly(CASES["body_drag"][0], 1)
    r = Diagnoser(veh).fit([fit_log, fly(CASES["body_drag"][0], 3)[1]]).result_
    assert r.effect == "body_drag" and r.held_out
    assert r.gap_after <= 0.5 * r.gap_before, (r.gap_before, r.gap_after)
    wrong = Diagnoser(veh).fit([fit_log, fly({}, 2)[1]]).result_
    assert wrong.gap_after > wrong.gap_before


@pytest.mark.slow
@pytest.mark.parametrize("read_back", [True, False])
def test_own_clean_flight_gives_none(diagnosed, read_back):
    r = diagnosed({}, 2, read_back=read_back)
    assert r.effect == "none", (r.stopped, r.ranking[:2])
    assert r.parameters == {} and r.gap_after == r.gap_before


def _shifted(log, names, shift: int) -> FlightLog:
    """``names`` moved ``shift`` samples later (negative: earlier), the ends held."""
    chans = dict(log.channels)
    for n in names:
        v = chans[n]
        chans[n] = np.concatenate([np.repeat(v[:1], shift), v[:-shift]]) if shift > 0 else \
            np.concatenate([v[-shift:], np.repeat(v[-1:], -shift)])
    return FlightLog(log.t_s, chans, log.mode, source=f"<{names[0]} shifted {shift}>")


@pytest.mark.slow
@pytest.mark.parametrize("names, shift", [(("servo_pos_us_1", "servo_pos_us_2", "servo_pos_us_3", "servo_pos_us_4"),
                                            -1),
                                           (("vel_n_mps", "vel_e_mps", "vel_d_mps", "pos_n_m", "pos_e_m", "pos_d_m"),
                                            1)])
def test_one_sample_skew_is_a_nuisance_not_an_effect(fly, names, shift):
    """SPEC 4.1: loggers skew channels by up to one sample; a clean flight so logged is still "none"
    (before the skew was a nuisance, a read-back advance was named a 1.3 % shorter servo lag)."""
    veh, log = fly({}, 2)
    r = Diagnoser(veh).fit([_shifted(log, names, shift)]).result_
    assert r.effect == "none", (r.stopped, r.ranking[:2])


@pytest.mark.slow
def test_servo_effect_without_read_back_positions(diagnosed):
    """Without servo_pos_us_* the commands go through the servo model into the forces."""
    r = diagnosed(CASES["servo_lag"][0], read_back=False)
    assert r.effect == "servo_lag", r.stopped
    tau = CASES["servo_lag"][2]
    assert abs(r.parameters["time_constant_s"]["value"] - tau) < tau * 0.05
    assert r.gap_after <= 0.5 * r.gap_before


@pytest.mark.slow
def test_two_effects_found_in_turn(diagnosed):
    r = diagnosed({"body_drag": {"drag_coefficient_factor": 1.6}, "accel_bias": {"bias_z_mps2": 0.25}})
    assert [e["effect"] for e in r.effects] == ["body_drag", "accel_bias"], (r.stopped, r.ranking[:2])
    gaps = [r.gap_before] + [s["gap_after"] for s in r.steps]
    assert all(b < a for a, b in zip(gaps, gaps[1:])), gaps


@pytest.mark.slow
def test_ground_effect_in_a_low_hover(diagnosed):
    """The hold parked 0.6 m over the ground (rotor plane 0.72 m: (R/4z)^2 = 1.3 % of thrust)."""
    r = diagnosed({"ground_effect": {"strength": 1.0}}, park_altitude_m=0.6)
    assert r.effect == "ground_effect", r.ranking[:3]
    assert abs(r.parameters["strength"]["value"] - 1.0) < 0.2, r.parameters
    assert diagnosed({}, 2, park_altitude_m=0.6).effect == "none"


def test_missing_samples_are_bridged_and_counted(fly, reference_vehicle):
    """A few NaN rows (a logger dropping samples) are bridged, counted, and change nothing named."""
    from zgtool.diagnosis.replay import prepare

    _, log = fly({}, 2)
    chans = {k: v.copy() for k, v in log.channels.items()}
    for k in ("pos_d_m", "vel_d_mps", "acc_z_mps2", "servo_cmd_us_1"):
        chans[k][1000:1003] = np.nan
        chans[k][3000] = np.nan
    holed = FlightLog(log.t_s, chans, log.mode, source="<holed>")
    data = prepare(holed, reference_vehicle)
    assert data.bridged_samples == 4
    ref = prepare(log, reference_vehicle)
    # the used samples are the same, and the bridged signal differs from the intact one by less
    # than the vertical accelerometer's noise after the low-pass
    assert np.array_equal(data.use, ref.use)
    assert np.max(np.abs(data.acc_meas[:, 2] - ref.acc_meas[:, 2])) < 3 * ref.meas_sigma["acc_z"] + 0.01


def test_log_with_too_little_left_is_refused(fly, reference_vehicle):
    from zgtool.diagnosis.replay import prepare
    from zgtool.errors import ZgtoolError

    _, log = fly({}, 2)
    chans = {k: v.copy() for k, v in log.channels.items()}
    chans["vel_d_mps"][200:] = np.nan    # a 20 s hole cannot be bridged
    with pytest.raises(ZgtoolError, match="airborne samples"):
        prepare(FlightLog(log.t_s, chans, log.mode, source="<holed>"), reference_vehicle)


def test_white_noise_level_from_the_high_band(rng):
    """Low-passed white noise has variance S0 * integral |H|^4 (filtfilt); the high-band median
    estimate of S0 recovers it within 10 % on 20 000 samples, under a large slow signal."""
    from scipy import signal

    fs, sd = 250.0, 0.3
    t = np.arange(20000) / fs
    x = 5.0 * np.sin(2 * np.pi * 0.3 * t) + sd * rng.standard_normal(t.size)
    sos = signal.butter(4, 2.0, fs=fs, output="sos")
    s0 = white_density(x, fs, 10.0)[0]
    assert s0 == pytest.approx(2 * sd ** 2 / fs, rel=0.1)     # one-sided density of white noise
    lp = signal.sosfiltfilt(sos, sd * rng.standard_normal(t.size))
    assert math.sqrt(s0 * noise_bandwidth_hz(sos, fs)) == pytest.approx(np.std(lp[500:-500]), rel=0.1)


def test_thrust_uncertainty_is_larger_where_the_fit_is_wrong():
    cmd = np.linspace(1100.0, 1900.0, 81)
    res = np.where(cmd > 1850.0, 2.0, 0.0) + 0.1 * np.sin(cmd)
    sig = thrust_uncertainty_n(np.array([1500.0, 1890.0]), (cmd, res), 0.4)
    assert sig[1] > 10 * sig[0] and sig[1] > 1.0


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


@pytest.mark.slow
def test_cli_json_and_vehicle(tmp_path, fly):
    from zgtool.cli.main import app
    from zgtool.io import write_log
    from zgtool.vehicle import load_vehicle

    log_path = tmp_path / "flight.csv"
    write_log(fly(CASES["accel_bias"][0], 1)[1], log_path)
    before = log_path.read_bytes()
    out_json, out_veh, out_html = tmp_path / "d.json", tmp_path / "fitted.toml", tmp_path / "d.html"
    res = CliRunner().invoke(app, ["diagnose", str(log_path), "--json", str(out_json), "--write-vehicle", str(out_veh),
                                   "--html", str(out_html)])
    assert res.exit_code == 0, res.output
    assert log_path.read_bytes() == before                       # input untouched
    doc = json.loads(out_json.read_text())
    for key in ("effect", "parameters", "gap_before", "gap_after", "ranking", "nuisances"):
        assert key in doc
    assert doc["effect"] == "accel_bias" and doc["gap_margin"] == GAP_MARGIN
    # sensor-only effect: the re-simulated trajectory gap (m/s) is the same before and after
    assert doc["gap_before_trajectory"] == doc["gap_after_trajectory"] > 0.0
    veh = load_vehicle(out_veh)                                   # the written file loads
    assert abs(veh.effects["accel_bias"]["bias_z_mps2"] - 0.25) < 0.025
    page = out_html.read_text()
    assert "accel_bias" in page and "data:image/png;base64," in page
    assert CliRunner().invoke(app, ["diagnose", str(tmp_path / "missing.csv")]).exit_code == 1


def test_library_names_both_drag_factors():
    from zgtool.diagnosis.candidates import candidate

    names = [p.name for p in candidate("body_drag").parameters]
    assert names == ["drag_coefficient_factor", "lateral_drag_factor"]
