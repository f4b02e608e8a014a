"""The 0-g phase: payload accelerometer, the loop's bandwidth trade, its model estimator, the noise
budget's switches, and the seed's headline on the reference mission."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from zgtool.dynamics.model import build_model
from zgtool.flight.estimator import ZeroGModelEstimator
from zgtool.flight.flight_computer import FlightComputer
from zgtool.report.microgravity import score_flight
from zgtool.sim.actuators import ServoChain
from zgtool.sim.budget import CONTRIBUTORS, run_budget, switched_off
from zgtool.sim.sensors import PayloadSensor, SensorModel
from zgtool.sim.simulator import PAYLOAD_ACC, TRUE_ACC, SimConfig, initial_state, simulate_mission
from zgtool.tuning.defaults import resolve_gains


@pytest.fixture(scope="module")
def imu_only(reference_vehicle):
    return dataclasses.replace(reference_vehicle, payload_accelerometer=None)


def test_payload_reading_sigma_is_its_density_over_the_control_band(reference_vehicle):
    # 1 kHz sensor read as the mean over a 4 ms control step: sigma = d sqrt(250 / 2)
    spec = reference_vehicle.payload_accelerometer
    sensor = PayloadSensor(spec, 1.0 / 250.0, np.random.default_rng(1))
    reads = np.array([sensor.read((0.0, 0.0, -9.8)) for _ in range(20000)])
    expected = spec.accel_noise_density_mps2_rthz * math.sqrt(125.0)
    # 20000 samples: the sample std is within 3 % (5 sigma of its 0.5 % standard error)
    assert np.std(reads, axis=0) == pytest.approx([expected] * 3, rel=0.03)
    assert np.mean(reads[:, 2]) == pytest.approx(-9.8, abs=5 * expected / math.sqrt(20000))


def test_slow_payload_sensor_holds_its_sample(reference_vehicle):
    spec = dataclasses.replace(reference_vehicle.payload_accelerometer, rate_hz=125.0)
    sensor = PayloadSensor(spec, 1.0 / 250.0, np.random.default_rng(2))
    reads = [sensor.read((0.0, 0.0, 0.0))[0] for _ in range(6)]
    assert reads[0] == reads[1] and reads[2] == reads[3] and reads[1] != reads[2]


def test_payload_sensor_leaves_the_imu_draws_unchanged(reference_vehicle, imu_only):
    x = initial_state(reference_vehicle)
    with_payload = SensorModel.for_vehicle(reference_vehicle, (0.0, 0.0, 0.0), np.random.default_rng(3))
    without = SensorModel.for_vehicle(imu_only, (0.0, 0.0, 0.0), np.random.default_rng(3))
    for _ in range(5):
        a, b = with_payload.measure(x, (0.0, 0.0, -9.8)), without.measure(x, (0.0, 0.0, -9.8))
        assert a.accel == b.accel and a.gyro == b.gyro and a.payload_accel is not None and b.payload_accel is None


def _design(vehicle, calm: bool):
    import dataclasses as dc

    from zgtool.tuning import loops
    from zgtool.tuning.linearize import operating_points
    from zgtool.tuning.zero_g import Disturbances, design_zero_g

    hover, _ = operating_points(vehicle)
    period, tau = 1.0 / vehicle.imu.rate_hz, vehicle.servo.time_constant_s
    act = loops.Actuator(tau, tau, 2.0 * math.pi * 8.0, period)
    dist = Disturbances.for_vehicle(vehicle)
    return design_zero_g(vehicle, hover.vertical_gain, act, loops.grid(period), 45.0, 6.0,
                         dist=dc.replace(dist, gust_sigma_mps=0.0) if calm else dist)


def test_zero_g_design_slows_the_loop_for_a_noisy_sensor_in_calm_air(reference_vehicle, imu_only):
    payload, imu = _design(reference_vehicle, calm=True), _design(imu_only, calm=True)
    assert payload.sensor == "payload_accelerometer" and imu.sensor == "imu"
    # 16x the noise density: in calm air the trade gives up integral gain (bandwidth) to pass less of it
    assert imu.chosen.gains.ki < 0.5 * payload.chosen.gains.ki
    assert imu.chosen.sensor_g > max(imu.chosen.quantization_g, imu.chosen.feedforward_g)
    assert payload.chosen.level_g == min(c.level_g for c in payload.candidates)


def test_zero_g_design_meets_the_gusts_with_the_observer(reference_vehicle, imu_only):
    # A calm day's 0.3 m/s gusts at the window's 19.6 m/s edge: the drag they change is the
    # payload sensor's largest term, and the design that meets it is the fastest loop with the
    # disturbance observer; the IMU's noise stays its largest term, but a loop slow enough to
    # pass less of it (under the score's 5 Hz) would let the gusts through, so it is fast too.
    payload, imu = _design(reference_vehicle, calm=False), _design(imu_only, calm=False)
    assert payload.chosen.observer_hz > 0 and imu.chosen.observer_hz > 0
    assert payload.chosen.gust_g > payload.chosen.sensor_g
    assert imu.chosen.sensor_g > imu.chosen.gust_g
    # the observer removes most of the gusts' term the PI alone leaves at the same gains
    same = [c for c in payload.candidates if (c.lead_hz, c.filter_hz, c.gains) ==
            (payload.chosen.lead_hz, payload.chosen.filter_hz, payload.chosen.gains) and c.observer_hz == 0.0]
    assert payload.chosen.gust_g < 0.5 * same[0].gust_g


def test_model_estimator_learns_the_model_errors(rng):
    # a boost (full thrust, drag growing with speed squared) then a coast (thrust following
    # drag): the truth has C_d 20 % high, thrust 4 % low and a 2e-3 m/s^2 bias (1 prior sigma)
    m, dt, sigma, thrust_sigma = 9.0, 0.004, 0.003, 0.2
    est = ZeroGModelEstimator(m, dt, sigma, thrust_sigma)
    truth = (0.20, -0.04, 0.002)
    for k in range(2500):
        speed = k * 0.04 if k < 1000 else 40.0 - (k - 1000) * dt * 9.8
        drag = 0.5 * 1.2 * 0.3 * speed * abs(speed)
        thrust = 280.0 if k < 1000 else drag * (1 + truth[0]) / (1 + truth[1])
        accel = (drag * (1 + truth[0]) - thrust * (1 + truth[1])) / m + truth[2] + sigma * rng.standard_normal()
        est.update(accel, drag, thrust + thrust_sigma * rng.standard_normal())
        if k == 999:
            # the boost (thrust fixed, drag rising) separates the drag and thrust errors
            assert est.drag_error == pytest.approx(truth[0], abs=0.03)
            assert est.thrust_error == pytest.approx(truth[1], abs=0.03)
    # the coast sees their ratio, which is what the feed-forward needs, and the bias near the apex
    assert est.feedforward_n(100.0) == pytest.approx(100.0 * 1.2 / 0.96, rel=0.01)
    assert abs(est.bias_mps2 - truth[2]) < 2.5 * est.sigma()[2]
    assert est.sigma()[2] < 0.75 * 2e-3


@pytest.mark.parametrize("name", CONTRIBUTORS)
def test_each_budget_switch_removes_its_contributor(name, reference_vehicle):
    base = SimConfig(wind_ned_mps=(1.0, 0.5, 0.0), gust_sigma_mps=0.3)
    truth = dataclasses.replace(reference_vehicle, effects={"body_drag": {"drag_coefficient_factor": 1.2,
                                                                          "lateral_drag_factor": 1.0}})
    vehicle, tr, cfg = switched_off(name, reference_vehicle, truth, base)
    model = build_model(tr)
    chain = ServoChain(tr, model, 0.004)
    sensors = SensorModel.for_vehicle(tr, (0.0, 0.0, 0.0), np.random.default_rng(0), cfg.sensor_noise)
    x = initial_state(tr)
    meas = sensors.measure(x, (0.0, 0.0, -9.8))
    removed = {
        "sensor_noise": meas.accel == (0.0, 0.0, -9.8) and meas.payload_accel == (0.0, 0.0, -9.8)
        and meas.pos == tuple(x[:3]),
        "pwm_quantization": not cfg.pwm_quantization,
        "deadband": chain.width == 0.0 and vehicle.servo.deadband_us == 0.0,
        "servo_lag": chain.inv_tau == pytest.approx(1.0 / cfg.dt_s) and vehicle.servo.time_constant_s == cfg.dt_s,
        "drag_model_error": model.effects.drag_factor == 1.0
        and tr.airframe.drag_coefficient == vehicle.airframe.drag_coefficient,
        "mean_wind": cfg.wind_ned_mps == (0.0, 0.0, 0.0),
        "gusts": cfg.gust_sigma_mps == 0.0,
        "integration_step": cfg.dt_s == pytest.approx(base.dt_s / 4.0),
    }
    assert removed[name]
    # and nothing else: every other switch still finds its contributor on
    others = {k for k, v in removed.items() if v and k != name}
    assert not others


def test_without_quantization_the_commands_are_not_whole_microseconds(reference_vehicle):
    gains = resolve_gains(reference_vehicle)
    for quantize in (True, False):
        log = simulate_mission(reference_vehicle, gains, SimConfig(max_time_s=2.0, pwm_quantization=quantize)).log
        cmds = np.concatenate([log[f"servo_cmd_us_{i}"] for i in range(1, 5)])
        whole = np.all(cmds == np.round(cmds))
        assert whole == quantize


def test_flight_computer_reads_the_payload_accelerometer_in_the_coast(reference_vehicle, imu_only):
    from zgtool.flight.flight_computer import zero_g_sensor_sigma

    assert zero_g_sensor_sigma(reference_vehicle) < zero_g_sensor_sigma(imu_only) / 10.0
    fc = FlightComputer(reference_vehicle, build_model(reference_vehicle), resolve_gains(reference_vehicle), 0.004)
    assert fc.model_estimator.r_accel == pytest.approx(zero_g_sensor_sigma(reference_vehicle) ** 2)


def _score(log, cols):
    return score_flight(log.t_s, np.column_stack([log[c] for c in cols]), threshold_g=1e-3, required_s=4.0,
                        noise_floor_g=0.0, mode=log.mode)


@pytest.mark.slow
def test_reference_mission_holds_the_seeds_headline(reference_vehicle):
    from zgtool import simulate

    result = simulate(reference_vehicle, seed=0)
    log = result.log
    true, payload = _score(log, TRUE_ACC), _score(log, PAYLOAD_ACC)
    assert result.outcome.exit_status == "completed"
    assert result.geofence(reference_vehicle)["inside"]
    assert true.longest_window_s >= 4.0
    assert payload.longest_window_s >= 4.0
    assert true.best_level_g_for_required_s <= 5e-4


@pytest.mark.slow
def test_imu_only_budget_names_sensor_noise(imu_only):
    # Without the payload accelerometer the loop feeds the IMU's 400 ug/rtHz into thrust: the
    # best 4 s level is above 1e-3 g and the budget names sensor noise as the largest term.
    budget = run_budget(imu_only, resolve_gains(imu_only))
    assert budget.largest == "sensor_noise"
    assert 1e-3 < budget.best_level_g < 5e-3
    noise = next(line for line in budget.lines if line.contributor == "sensor_noise")
    assert noise.best_level_g < 1e-3


def test_wind_estimator_inverts_the_lateral_drag():
    from zgtool.flight.estimator import WindEstimator

    m, cda, rho = 9.0, 0.12, 1.2
    est = WindEstimator(m, cda, 0.004)
    wind = (1.5, -0.8)
    vel = (0.2, 0.1, -30.0)    # climbing at 30 m/s, level attitude (identity rotation)
    air = (vel[0] - wind[0], vel[1] - wind[1])
    accel = tuple(-0.5 * rho * cda * a * abs(a) / m for a in air)
    for _ in range(500):
        est.update(accel, (1, 0, 0, 0, 1, 0, 0, 0, 1), vel, rho)
    assert est.wind_ne == pytest.approx(wind, abs=1e-9)


def test_drift_velocity_is_capped_by_the_nominal_cone(reference_vehicle):
    from zgtool.flight.drift_plan import drift_room_m, time_to_window_end_s, window_edge_mps

    fc = FlightComputer(reference_vehicle, build_model(reference_vehicle), resolve_gains(reference_vehicle), 0.004)
    fc.wind.samples, fc.wind.wind_ne = 1000, (0.4, 0.0)
    assert fc._drift_velocity((0.0, 0.0, -30.0), 30.0, 35.0, 1.2) == (0.0, 0.0)    # below sqrt(2) sigma: no drift
    fc.wind.wind_ne = (3.0, 4.0)
    climb, rho, pos = 35.0, 1.2, (0.3, 0.4, -30.0)       # 0.5 m downwind already
    vn, ve = fc._drift_velocity(pos, 30.0, climb, rho)
    # drifting at the cap until the required window ends (its margin included), from where it is,
    # it reaches the cone's edge (less the margin) at the window's end altitude
    plan = fc.mission.plan
    t = time_to_window_end_s(30.0, climb, plan.apex_m, window_edge_mps(reference_vehicle),
                             plan.max_total_thrust_n / plan.mass_kg - 9.80665)
    assert 0.5 + math.hypot(vn, ve) * t == pytest.approx(drift_room_m(reference_vehicle, fc.geofence), rel=1e-9)
    assert ve / vn == pytest.approx(4.0 / 3.0)          # along the wind


def test_drift_fraction_minimises_the_apex_airspeed():
    # the apex's airspeed r = (1 - a) W + g_apex - a g_hover with independent gusts of sigma per
    # axis: sampled, its mean square over a grid of a is least where drift_fraction puts a for
    # an estimate whose square is |W|^2 + 2 sigma^2 (its expectation), and a drift below
    # sqrt(2) sigma is no drift
    from zgtool.flight.estimator import drift_fraction

    sigma, rng = 0.3, np.random.default_rng(5)
    g_apex, g_hover = (rng.normal(0.0, sigma, (200_000, 2)) for _ in range(2))
    alphas = np.linspace(0.0, 1.0, 101)
    for w in (0.6, 1.0, 2.0):
        wind = np.array([w, 0.0])
        msq = [np.mean(np.sum(((1 - a) * wind + g_apex - a * g_hover) ** 2, axis=1)) for a in alphas]
        best = alphas[int(np.argmin(msq))]
        assert drift_fraction(math.sqrt(w * w + 2 * sigma * sigma), sigma) == pytest.approx(best, abs=0.02)
    assert drift_fraction(0.42, 0.3) == 0.0 and drift_fraction(2.0, 0.3) == pytest.approx(0.955)


def test_mean_wind_sigma_is_the_spread_of_a_sampled_average():
    # first-order Gauss-Markov gusts (the Monte Carlo's), averaged over a span: the spread of the
    # averages of 4,000 sampled records is the closed form's within 4 % (the sampling error of a
    # standard deviation from n records is 1 / sqrt(2 n), 1.1 %)
    from zgtool.flight.estimator import mean_wind_sigma

    sigma, corr, dt, rng = 0.3, 2.0, 0.01, np.random.default_rng(11)
    a = math.exp(-dt / corr)
    for span in (2.0, 10.0):
        g = rng.normal(0.0, sigma, 4000)
        total = np.zeros_like(g)
        for _ in range(int(round(span / dt))):
            g = a * g + sigma * math.sqrt(1.0 - a * a) * rng.normal(size=g.size)
            total += g
        assert np.std(total * dt / span) == pytest.approx(mean_wind_sigma(sigma, corr, span), rel=0.04)
    assert mean_wind_sigma(sigma, corr, 0.0) == sigma


def test_the_hover_holds_upwind_and_the_drift_counts_from_there(reference_vehicle):
    # 1.5 m/s of steady wind from the north, no gusts: the hover ends upwind (south) of the launch
    # point by HOVER_UPWIND_SHARE of the drift's share of the cone's room at the hover altitude (within 0.15 m: the
    # position loop's lag), and the boost's first drift target has that much more room than from
    # the launch point
    from zgtool.flight.drift_plan import (HOVER_UPWIND_SHARE, cone_room_m, drift_room_m, time_to_window_end_s,
                                          window_edge_mps)
    from zgtool.flight.flight_computer import HOVER_ALTITUDE_M
    from zgtool.flight.mission import MissionMode
    from zgtool.sim.simulator import prepare, simulate_mission_python

    cfg = SimConfig(wind_ned_mps=(1.5, 0.0, 0.0), max_time_s=24.0)
    prep = prepare(reference_vehicle, resolve_gains(reference_vehicle), cfg, np.random.default_rng(0))
    fc, calls = prep.fc, []
    plan = fc._drift_velocity
    fc._drift_velocity = lambda *a: calls.append((a, plan(*a))) or calls[-1][1]
    out = simulate_mission_python(prep, cfg)
    pos, alt, climb, _ = calls[0][0]
    fraction, wn, we, speed = fc._drift_share()
    assert 0.9 < fraction < 1.0
    p = fc.mission.plan
    t_s = time_to_window_end_s(alt, climb, p.apex_m, window_edge_mps(reference_vehicle),
                               p.max_total_thrust_n / p.mass_kg - 9.80665)
    downwind_m = (pos[0] * wn + pos[1] * we) / speed
    assert downwind_m == pytest.approx(-cone_room_m(fc.geofence, HOVER_ALTITUDE_M) * HOVER_UPWIND_SHARE * fraction, abs=0.15)
    assert math.hypot(*calls[0][1]) == pytest.approx((drift_room_m(reference_vehicle, fc.geofence) - downwind_m) / t_s,
                                                     rel=1e-9)
    assert not any("nominal" in e for _, e in fc.geofence_events)
    assert any(mode == MissionMode.MICROGRAVITY for _, mode, *_ in out.events)


def test_coast_tilt_puts_body_z_on_the_airspeed():
    # body axes from the setpoints (ZYX Euler): far from the apex the lateral airspeed left is
    # u_h c^2 / (u_d^2 + c^2); at the apex the body is level; the tilt is capped
    from zgtool.flight.controller import COAST_TILT_MAX_RAD, COAST_TILT_SOFTENING_MPS, coast_tilt

    def body_airspeed(u, yaw):
        roll, pitch = coast_tilt(*u, yaw)
        cr, sr, cp, sp, cy, sy = (f(a) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
        r = np.array([[cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
                      [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
                      [-sp, sr * cp, cr * cp]])
        return r.T @ np.asarray(u), math.acos(r[2, 2])

    c = COAST_TILT_SOFTENING_MPS
    for u, yaw in (((0.6, -0.8, -30.0), 0.3), ((1.0, 0.5, 25.0), -2.0), ((-1.5, 0.0, -12.0), 1.0)):
        ub, tilt = body_airspeed(u, yaw)
        uh, ud = math.hypot(u[0], u[1]), u[2]
        assert math.hypot(ub[0], ub[1]) == pytest.approx(uh * c * c / (ud * ud + c * c), rel=0.02)
    ub, tilt = body_airspeed((1.2, 0.0, 0.0), 0.7)
    assert tilt == pytest.approx(0.0, abs=1e-12) and math.hypot(ub[0], ub[1]) == pytest.approx(1.2)
    assert body_airspeed((30.0, 0.0, -3.0), 0.0)[1] == pytest.approx(COAST_TILT_MAX_RAD)


def test_the_drift_lead_takes_out_the_angle_loops_overshoot(reference_vehicle, monkeypatch):
    # 2 m/s of steady wind, no gusts: the coast drifts at the boost's last drift target within
    # 0.06 m/s (the coast's tilt leaves it no lateral force), where without the lead of the
    # thrust's lateral acceleration the angle loop's lag carried it over 0.2 m/s past
    from zgtool.flight import controller
    from zgtool.flight.mission import MissionMode
    from zgtool.sim.simulator import prepare, simulate_mission_python

    def drift_error():
        cfg = SimConfig(wind_ned_mps=(2.0, 0.0, 0.0), max_time_s=28.0)
        prep = prepare(reference_vehicle, resolve_gains(reference_vehicle), cfg, np.random.default_rng(0))
        fc, targets = prep.fc, []
        plan = fc._drift_velocity
        fc._drift_velocity = lambda *a: targets.append(plan(*a)) or targets[-1]
        out = simulate_mission_python(prep, cfg)
        entered = next(t for t, mode, *_ in out.events if mode == MissionMode.MICROGRAVITY)
        coast = (out.log.t_s > entered + 0.5) & (out.log.t_s < entered + 4.0)
        return float(np.mean(out.log["vel_n_mps"][coast])) - targets[-1][0]

    assert abs(drift_error()) < 0.06
    monkeypatch.setattr(controller, "DRIFT_LEAD_S", 0.0)
    assert drift_error() > 0.2


def test_drift_acceleration_cancels_the_lateral_drag_push():
    # on target, the command is what cancels the push of the air the vehicle lags behind
    from zgtool.flight.controller import drift_acceleration

    c = 0.008
    an, ae = drift_acceleration((1.0, 0.0), (1.0, 0.0), (1.5, 0.5), c, (0.0, 0.0))
    u = np.array([0.5, 0.5])
    assert (an, ae) == pytest.approx(tuple(-c * np.linalg.norm(u) * u))


def test_a_drift_that_would_leave_the_cone_brakes_once_the_window_is_over(reference_vehicle):
    from zgtool.flight.drift_plan import cone_room_m
    from zgtool.flight.flight_computer import Measurements

    fc = FlightComputer(reference_vehicle, build_model(reference_vehicle), resolve_gains(reference_vehicle), 0.004)
    room = cone_room_m(fc.geofence, reference_vehicle.mission.park_altitude_m)

    def leaves(pos_n, vel_n, climb, alt=90.0):
        m = Measurements((0.0,) * 3, (0.0,) * 3, (1.0, 0.0, 0.0, 0.0), (pos_n, 0.0, -alt), (vel_n, 0.0, -climb),
                         (1500.0,) * 4)
        return fc._drift_leaves_cone(m, alt, climb)

    # free fall from 90 m at 27 m/s down to the park altitude takes 1.70 s
    t = (math.sqrt(27.0 ** 2 + 2 * 9.80665 * 60.0) - 27.0) / 9.80665
    assert leaves(room - 0.9 * t, 1.0, -27.0) and not leaves(room - 1.1 * t, 1.0, -27.0)
    # still inside the required window and its margin (g0 (2 + 0.6) s = 25.5 m/s)
    assert not leaves(room + 1.0, 1.0, -23.0)


@pytest.mark.slow
def test_simulate_budget_cli_writes_the_table_as_json(tmp_path):
    import json

    from typer.testing import CliRunner

    from zgtool.cli.main import app

    out = CliRunner().invoke(app, ["simulate", "--budget", "--json", str(tmp_path / "b.json")])
    assert out.exit_code == 0, out.output
    d = json.loads((tmp_path / "b.json").read_text())
    assert [c["contributor"] for c in d["contributors"]] == list(CONTRIBUTORS)
    assert d["largest"] in CONTRIBUTORS and "largest contributor" in out.output
    # the reference mission's residual is what simulate reports as its true best 4 s level
    assert d["best_level_g"] <= 5e-4


def test_the_observer_holds_the_window_in_gusts(reference_vehicle):
    # 0.3 m/s gusts (the Monte Carlo's calm day), no mean wind. Gusts are random, so the claim is
    # over seeds: with the disturbance observer the true level holds 1e-3 g for the required 4 s
    # on at least five of six (measured: five, 5.6-6.8 s; seed 1 holds 3.81 s, its window broken
    # for 70 ms by a vertical gust's peak 1.9 s before the apex, as 2 % of the nominal Monte
    # Carlo's calm-air runs are), the PI alone (the estimator learning in the coast) on at most
    # two (measured: one, 2.8-4.1 s), and the observer lengthens the median window by over 2 s
    # (measured: 6.6 s against 3.6 s).
    from zgtool.sim.run import fly

    gains = resolve_gains(reference_vehicle)
    assert gains.observer_hz > 0.0
    cfg = SimConfig(gust_sigma_mps=0.3)
    on, off = [], []
    for seed in range(6):
        on.append(fly(reference_vehicle, gains, cfg, seed=seed).score_true.longest_window_s)
        off.append(fly(reference_vehicle, dataclasses.replace(gains, observer_hz=0.0), cfg,
                       seed=seed).score_true.longest_window_s)
    assert sum(w >= 4.0 for w in on) >= 5 and sum(w >= 4.0 for w in off) <= 2, (on, off)
    assert np.median(on) - np.median(off) > 2.0, (on, off)


@pytest.mark.parametrize("effect", [{"servo_lag": {"time_constant_s": 0.11}},     # +47 % on 0.075 s
                                    {"actuator_delay": {"delay_s": 0.004}},
                                    {"servo_deadband": {"deadband_us": 14.0}}])
def test_healthy_servos_off_the_vehicle_file_fly_the_mission(reference_vehicle, effect):
    # Servos within the tolerances the flight software is designed for (a slower lag, a sample of
    # delay, a worn backlash) neither trip the fault detector nor lose the coast or the apex.
    from zgtool.sim.run import fly

    truth = dataclasses.replace(reference_vehicle, effects=effect)
    result = fly(reference_vehicle, resolve_gains(reference_vehicle), SimConfig(), seed=0, truth=truth)
    assert result.outcome.exit_status == "completed"
    assert not result.outcome.faults
    assert result.score_true.longest_window_s >= 4.0


def test_the_brakings_ramp_keeps_the_window_to_its_onset(reference_vehicle):
    # the braking's thrust rises on a smoothstep (flat at both ends), and under the score's 5 Hz
    # zero-phase filter the reference mission's 1e-3 g window now ends 0.28 s before the braking
    # starts (a step through the servo lag ended it 0.53 s before; the smoothstep's own 0.22 s
    # plus the filter's spread of the servo's reply)
    from zgtool.flight.mission import BRAKE_RAMP_S, MissionMode, brake_ramp
    from zgtool.sim.run import fly

    h = 1e-6
    assert brake_ramp(-1.0) == 0.0 and brake_ramp(BRAKE_RAMP_S) == 1.0 and brake_ramp(9.0) == 1.0
    assert brake_ramp(0.5 * BRAKE_RAMP_S) == pytest.approx(0.5)
    assert brake_ramp(h) / h < 1e-4 and (1.0 - brake_ramp(BRAKE_RAMP_S - h)) / h < 1e-4
    r = fly(reference_vehicle, resolve_gains(reference_vehicle), SimConfig(), seed=0)
    braking = next(t for t, mode, *_ in r.outcome.events if mode == MissionMode.BRAKING)
    end = max(b for a, b in r.score_true.windows if b - a >= 4.0)
    assert braking - 0.35 < end < braking


def test_the_thrust_curve_and_offset_dispersions_reach_the_plant_only(reference_vehicle):
    # the flight computer's file keeps the stand curve and no offset; the plant's thrust is scaled
    # (through its stand density) and its accelerometer offset drawn, each within 3 sigma
    from zgtool.sim.montecarlo import draw_run, load_dispersions

    disp = load_dispersions()
    scales, offsets = [], []
    for k in range(200):
        build, truth, _ = draw_run(reference_vehicle, disp, SimConfig(), np.random.default_rng(k), False)
        assert build.thrust_curve == reference_vehicle.thrust_curve and "accel_bias" not in build.effects
        scales.append(reference_vehicle.thrust_curve.stand_air_density_kg_m3 / truth.thrust_curve.stand_air_density_kg_m3)
        offsets += list(truth.effects["accel_bias"].values())
    assert np.std(scales) == pytest.approx(disp.thrust_curve_rel_sigma, rel=0.15)      # 200 draws: 5 % spread
    assert np.std(offsets) == pytest.approx(disp.accel_bias_sigma_mps2, rel=0.1)       # 600 draws
    assert max(abs(s - 1.0) for s in scales) <= 3 * disp.thrust_curve_rel_sigma + 1e-12
