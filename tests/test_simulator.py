"""The 6-DOF mission: hover trim, the reference mission, fixed pitch, faults, Monte Carlo."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from zgtool.dynamics.integrators import rk4_step
from zgtool.dynamics.plant import air_density, derivative
from zgtool.sim.actuators import FaultSpec, parse_fault
from zgtool.tuning.defaults import resolve_gains
from zgtool.dynamics.model import build_model
from zgtool.sim.run import fly
from zgtool.sim.simulator import SimConfig, initial_state


@pytest.fixture(scope="module")
def vehicle():
    from zgtool.vehicle import load_vehicle

    return load_vehicle()


@pytest.fixture(scope="module")
def gains(vehicle):
    return resolve_gains(vehicle)


@pytest.fixture(scope="module")
def mission(vehicle, gains):
    return fly(vehicle, gains, SimConfig(), seed=1)


@pytest.fixture(scope="module")
def mission_ideal(vehicle, gains):
    return fly(vehicle, gains, SimConfig(sensor_noise=False), seed=1)


def test_hover_trim_holds(vehicle):
    # Open loop at the trim command from the static inversion: the thrust the plant makes must
    # equal the weight to well under 1 cm/s of drift in 10 s (a < 1e-3 m/s^2, i.e. 0.01 % of g).
    model = build_model(vehicle)
    p = model.plant
    alt = 30.0
    ratio = air_density(alt) / vehicle.thrust_curve.stand_air_density_kg_m3
    trim = float(vehicle.thrust_curve.curve.command_us(vehicle.weight_n / 4.0 / ratio))
    x = initial_state(vehicle)
    x[2] = -alt
    x[13:17] = [trim] * 4
    u = (trim,) * 4 + (1.0 / vehicle.servo.time_constant_s,) * 4 + (1.0,) * 4 + (0.6, 0.0, 0.0, 0.0)
    for k in range(2500):
        x = rk4_step(derivative, k * 0.004, x, 0.004, u, p)
    assert abs(x[5]) < 0.01
    assert abs(x[2] + alt) < 0.05


def test_reference_mission_completes_inside_geofence(mission, vehicle):
    d = mission.to_dict(vehicle)
    assert d["exit_status"] == "completed"
    assert d["geofence"]["inside"]
    modes = [e["event"] for e in d["events"]]
    assert modes[:7] == ["manual", "countdown", "ascent", "microgravity", "braking", "hold", "manual"]
    # the apex lands within 3 m under the planned one (ceiling less margin) and never above it
    apex = d["geofence"]["max_altitude_m"]
    assert vehicle.mission.apex_m - 3.0 < apex <= vehicle.mission.apex_m + 0.2
    # the 0-g parabola lasts close to the vacuum time between apex and braking: > 7 s
    assert mission.score_true.curve_longest_s[mission.score_true.curve_thresholds_g.index(1e-2)] > 7.0


def test_flight_starts_at_rest_on_the_ground(mission_ideal, vehicle):
    # Issue 11 item 7: the vehicle starts in the contact's static sag, so the true specific force
    # is -g0 from the first sample (before: ~0, a free-fall onto the skids). Spooling up to ground
    # idle then lifts the skids out of part of the 1 cm sag: a bump under 0.05 g that has died
    # out long before the ascent, and the ground wait the bias calibration averages sees rest.
    from zgtool.constants import G0

    log = mission_ideal.log
    az = log["true_acc_z_mps2"]
    assert az[0] == pytest.approx(-G0, abs=1e-9 * G0)
    assert log["pos_d_m"][0] == pytest.approx(0.01, rel=0.01)            # sagged, weight on the skids
    wait = log.t_s < vehicle.mission.countdown_s + 1.0
    assert np.max(np.abs(az[wait] + G0)) < 0.05 * G0
    assert abs(np.mean(az[wait] + G0)) < 1e-4                           # was 3.1e-3 m/s^2
    assert np.max(np.abs(az[wait & (log.t_s > 1.0)] + G0)) < 1e-3


def test_microgravity_floor_noise_free(mission_ideal):
    # With ideal sensors what is left is the 1-us PWM steps and the 5-us backlash: the coast
    # stays under 1e-3 g for most of its ~7.7 s (measured 6.9 s; entry and exit transients
    # through the 5 Hz filter take ~0.45 s each, test_microgravity quantifies that).
    assert mission_ideal.score_true.longest_window_s > 6.0


def test_reference_imu_noise_sets_the_floor(vehicle, gains):
    # With the IMU alone (no payload accelerometer, SPEC 3), the reference IMU (0.0039
    # m/s^2/rtHz) over the 5 Hz filter's noise bandwidth puts the measured level's floor above
    # 1e-3 g: the report says the floor, and windows are short.
    imu_only = dataclasses.replace(vehicle, payload_accelerometer=None)
    res = fly(imu_only, gains, SimConfig(), seed=0)
    assert res.score.to_dict()["noise_floor_g"] > vehicle.mission.microgravity_threshold_g
    assert res.score.longest_window_s < 2.0
    # A 4x quieter accelerometer (0.001 m/s^2/rtHz, floor ~3.7e-4 g) gives the full coast.
    quiet = dataclasses.replace(imu_only, imu=dataclasses.replace(vehicle.imu, accel_noise_density_mps2_rthz=0.001))
    res = fly(quiet, gains, SimConfig(), seed=1)
    assert res.score.noise_floor_g < 0.5 * vehicle.mission.microgravity_threshold_g
    assert res.score.longest_window_s > 6.0


def test_score_matches_report(mission, vehicle, tmp_path):
    # `zgtool report` on the written CSV gives the simulator's own numbers (same definition).
    from zgtool.io import read_log
    from zgtool.report.assess import assess_log
    from zgtool.sim.run import write_run

    paths = write_run(mission, vehicle, tmp_path)
    again = assess_log(read_log(paths["csv"]), vehicle).score
    assert again.longest_window_s == pytest.approx(mission.score.longest_window_s, abs=1e-9)
    np.testing.assert_allclose(np.array(again.windows), np.array(mission.score.windows), atol=1e-6)


def test_fixed_pitch_cannot_hold_zero_g(vehicle, gains, mission):
    # Seed Fig. "fp": no negative thrust and a slow motor: drag on the way down cannot be
    # cancelled, so the time under 1e-2 g collapses against the variable-pitch vehicle.
    fp = fly(vehicle, gains, SimConfig(fixed_pitch=True, sensor_noise=False), seed=1)
    i = fp.score_true.curve_thresholds_g.index(1e-2)
    assert fp.score_true.curve_longest_s[i] < 0.6 * mission.score_true.curve_longest_s[i]


@pytest.mark.parametrize("kind", ["stuck", "runaway", "slow", "loss"])
def test_each_fault_is_detected_and_aborts(vehicle, gains, kind):
    t_fault = 18.4   # in the boost (1 s in, after the hover), where every kind matters
    res = fly(vehicle, gains, SimConfig(faults=(FaultSpec(2, kind, t_fault),)), seed=3)
    d = res.to_dict(vehicle)
    f = d["faults"][0]
    assert f["detected_s"] is not None, d["faults"]
    assert 0.0 <= f["detected_s"] - t_fault < 1.0
    assert any(e["event"].startswith(("abort", "terminate")) for e in d["events"])
    assert d["geofence"]["inside"]


def test_parse_fault():
    assert parse_fault("3:slow@12.5") == FaultSpec(3, "slow", 12.5)
    from zgtool.errors import ZgtoolError

    for bad in ("5:stuck@1", "1:melt@2", "1stuck2", "1:stuck@-1"):
        with pytest.raises(ZgtoolError):
            parse_fault(bad)


def test_monte_carlo_small(vehicle, gains):
    from zgtool.sim.montecarlo import load_dispersions, run_monte_carlo, summarize

    df = run_monte_carlo(vehicle, gains, SimConfig(), n=4, seed=7, disp=load_dispersions(), workers=2)
    again = run_monte_carlo(vehicle, gains, SimConfig(), n=4, seed=7, disp=load_dispersions(), workers=1)
    pd_equal = df.drop(columns=[]).equals(again)
    assert pd_equal, "Monte Carlo must not depend on the number of workers"
    s = summarize(df, vehicle.mission.required_duration_s)
    assert s["runs"] == 4 and s["fraction_inside_geofence"] == 1.0


def test_monte_carlo_row_durations_are_the_reports(vehicle, gains):
    # A Monte Carlo row scores only the durations it keeps (zgtool.report.quick); each must be
    # the full score's own number, to the bit: same conditioning, same window arithmetic. Run 0
    # of seed 7 is flown again through `fly` (the full MissionResult) with the same draw.
    from zgtool.sim.montecarlo import fly_jobs, run_job, load_dispersions

    job = run_job(vehicle, gains, SimConfig(), load_dispersions(), 7, 0, False)
    (row,) = fly_jobs([job])
    full = fly(job.build, job.gains, job.config, seed=job.seed, truth=job.truth)
    i = int(np.argmin(np.abs(np.log(np.asarray(full.score_true.curve_thresholds_g) / 1e-2))))
    assert row["longest_window_s"] == full.score.longest_window_s
    assert row["longest_window_true_s"] == full.score_true.longest_window_s
    assert row["longest_window_true_1e-2g_s"] == full.score_true.curve_longest_s[i]
    geo = full.geofence(job.truth)
    assert (row["inside_geofence"], row["max_radius_m"], row["max_altitude_m"]) == \
        (geo["inside"], geo["max_radius_m"], geo["max_altitude_m"])
    assert row["longest_window_true_s"] > 1.0     # a real window, not two zeros agreeing


def test_missions_flown_into_one_log_buffer_are_the_fresh_ones(vehicle, gains):
    # A campaign reuses one LogBuffer: each mission's log must be exactly the one a fresh array
    # gives, whatever the buffer held before (a windy run, then a calm one, then windy again).
    from zgtool.sim.kernel.pack import LogBuffer
    from zgtool.sim.simulator import simulate_mission

    buf = LogBuffer()
    for cfg in (SimConfig(wind_ned_mps=(1.5, 0.0, 0.0)), SimConfig(), SimConfig(gust_sigma_mps=0.3)):
        reused = simulate_mission(vehicle, gains, cfg, np.random.default_rng(3), log_buffer=buf).log
        fresh = simulate_mission(vehicle, gains, cfg, np.random.default_rng(3)).log
        assert reused.t_s.size == fresh.t_s.size
        for name in fresh.channels:
            np.testing.assert_array_equal(reused[name], fresh[name], err_msg=name)


def test_faulted_monte_carlo_stays_inside(vehicle, gains):
    # A small slice of the 200-run faulted Monte Carlo in the closing note: every injected fault
    # (random rotor, kind, time in the flight) is detected, and no run leaves the geofence.
    from zgtool.sim.montecarlo import load_dispersions, run_monte_carlo, summarize

    df = run_monte_carlo(vehicle, gains, SimConfig(), n=8, seed=11, disp=load_dispersions(), random_faults=True)
    s = summarize(df, vehicle.mission.required_duration_s)
    assert s["faulted_runs"] == 8
    assert s["fraction_inside_geofence"] == 1.0
    assert s["faults_detected"] == 8


def test_default_gains_are_what_tune_gives(vehicle):
    # Issue: the simulator's default gains must be `zgtool tune`'s for the vehicle in use.
    from zgtool.tuning.tune import tune_gains

    slow = dataclasses.replace(vehicle, servo=dataclasses.replace(vehicle.servo, time_constant_s=0.15))
    for veh in (vehicle, slow):
        assert resolve_gains(veh).to_dict() == tune_gains(veh).to_dict()
    assert resolve_gains(slow).roll.rate.kp != resolve_gains(vehicle).roll.rate.kp


@pytest.mark.parametrize("args, flag, bound", [
    (["--dt-s", "1e-300"], "--dt-s", "[0.0001, 0.02] s"),
    (["--fault", "2:stuck@inf"], "--fault '2:stuck@inf'", "[0, 86400] s"),
    (["--monte-carlo", "99999999999999999999999"], "--monte-carlo", "[1, 1000000] runs"),
    (["--seed", "-1"], "--seed", "[0, 4294967295]"),
    (["--max-time-s", "nan"], "--max-time-s", "[1, 3600] s"),
])
def test_simulate_options_are_validated(tmp_path, args, flag, bound):
    # Issue 12's fuzz cases that were tracebacks: one line naming the flag and the bound, exit 1.
    from typer.testing import CliRunner

    from zgtool.cli.main import app

    res = CliRunner().invoke(app, ["simulate", "--out", str(tmp_path / "run"), *args])
    err = res.stderr if hasattr(res, "stderr") else res.output
    assert res.exit_code == 1, err
    assert err.startswith(f"zgtool: error: {flag}") and bound in err and err.count("\n") == 1, err
    assert not (tmp_path / "run").exists()


def test_monte_carlo_that_would_run_for_hours_needs_confirmation():
    from zgtool.errors import ParameterError
    from zgtool.sim.montecarlo import CONFIRM_ABOVE_S, check_runs, estimate_wall_s

    n = 50_000   # at the compiled loop's ~0.3 s per 60 s mission, over an hour on 2 workers
    assert estimate_wall_s(n, SimConfig(), 2) > CONFIRM_ABOVE_S
    with pytest.raises(ParameterError, match=r"^n 50000: would run for up to \d+\.\d h .*confirm_long$") as exc:
        check_runs(n, 0, SimConfig(), 2, confirm_long=False)
    assert exc.value.render({"n": "--monte-carlo", "confirm_long": "--yes"}.get).endswith("give --yes")
    check_runs(n, 0, SimConfig(), 2, confirm_long=True)                  # confirmed: accepted
    check_runs(50, 0, SimConfig(), 2, confirm_long=False)                # minutes: no question asked


def test_monte_carlo_progress_off_a_terminal_is_a_line_per_tenth(capsys):
    from zgtool.cli.simulate import _RunProgress

    with _RunProgress(37, "monte carlo") as bar:
        for k in range(1, 38):
            bar.update(k, 37)
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 10
    assert lines[0].startswith("monte carlo: 4/37 runs (10 %)") and "s left" in lines[0]
    assert lines[-1].startswith("monte carlo: 37/37 runs (100 %)")
    with _RunProgress(6, "monte carlo") as bar:                          # fewer runs than tenths
        for k in range(1, 7):
            bar.update(k, 6)
    assert [line.split(" runs")[0] for line in capsys.readouterr().out.splitlines()] == [
        f"monte carlo: {k}/6" for k in range(1, 7)]


_KILLED_PARENT = """
import sys
from zgtool.vehicle import load_vehicle
from zgtool.tuning.defaults import resolve_gains
from zgtool.sim.montecarlo import load_dispersions, run_monte_carlo
from zgtool.sim.simulator import SimConfig
v = load_vehicle()
run_monte_carlo(v, resolve_gains(v), SimConfig(), n=40, seed=1, disp=load_dispersions(), workers=2)
"""


def _children(pid: int) -> list[int]:
    from pathlib import Path

    out = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        out += [int(c) for c in (task / "children").read_text().split()]
    return out


def _alive(pid: int) -> bool:
    from pathlib import Path

    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state not in ("Z", "X")


@pytest.mark.slow
@pytest.mark.skipif(not __import__("pathlib").Path("/proc/self/task").exists(), reason="needs Linux /proc")
def test_monte_carlo_workers_die_with_their_parent():
    # Issue 12: kill -9 of a Monte Carlo left its workers alive and idle indefinitely. Each
    # worker now watches its parent (every 0.5 s) and exits once it is gone.
    import os
    import signal
    import subprocess
    import sys
    import time

    parent = subprocess.Popen([sys.executable, "-c", _KILLED_PARENT], cwd=os.getcwd())
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 120.0
        while len(workers) < 2 and time.monotonic() < deadline and parent.poll() is None:
            time.sleep(0.2)
            workers = _children(parent.pid)
        assert len(workers) >= 2, "the Monte Carlo never started its workers"
        time.sleep(1.0)                          # let them pick up runs
        parent.send_signal(signal.SIGKILL)
        parent.wait()
        deadline = time.monotonic() + 10.0
        while any(_alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not [w for w in workers if _alive(w)], "workers outlived their killed parent"
    finally:
        for w in workers:
            if _alive(w):
                os.kill(w, signal.SIGKILL)


def test_the_thrust_monitor_names_no_second_rotor_after_a_caught_fault(reference_vehicle):
    # Faulted Monte Carlo seed 1, run 101: rotor 1's servo sticks at 26.2 s, in the braking, and
    # the servo detector catches it 0.11 s later. The plant's thrust curve is 5 % off the stand's
    # (the dispersion), and while the vehicle fought the stuck rotor the thrust monitor, whose model
    # is four healthy rotors, read that error as rotor 3's torque and flagged it; it now stands down
    # once a fault is flagged.
    from zgtool.sim.montecarlo import load_dispersions, run_chunk
    from zgtool.tuning.defaults import resolve_gains

    (row,) = run_chunk(reference_vehicle, resolve_gains(reference_vehicle), SimConfig(), load_dispersions(), 1,
                       [101], True)
    assert row["fault"].startswith("1:stuck@26.2") and 26.2 < row["detected_s"] < 26.4
    assert row["false_alarms"] == 0
