"""`zgtool tune`: the tuned loops meet their specifications on the linear model, the tuning is
deterministic, reacts to the servo, refuses what cannot be met, and its JSON is what the
simulator reads."""

from __future__ import annotations

import dataclasses
import json
import math
import time

import control
import numpy as np
import pytest
from typer.testing import CliRunner

from zgtool.cli.main import app
from zgtool.control.gains import load_gains
from zgtool.errors import ZgtoolError
from zgtool.tuning.tune import TuneSpec, tune, tune_gains
from zgtool.tuning import loops
from zgtool.tuning.linearize import operating_points

AXES = ("roll", "pitch", "yaw")


@pytest.fixture(scope="module")
def result(reference_vehicle):
    return tune(reference_vehicle)


def _slow(vehicle, factor=3.0):
    return dataclasses.replace(vehicle, servo=dataclasses.replace(
        vehicle.servo, time_constant_s=factor * vehicle.servo.time_constant_s))


def test_linearized_chain_is_unity_at_hover_and_yaw_vanishes_in_coast(reference_vehicle):
    hover, coast = operating_points(reference_vehicle)
    # the flight computer inverts the same thrust table the plant reads: torque made per torque
    # commanded is 1 up to the table's linear interpolation (0.5 us cells; 1e-3 is 10x that error)
    for g in (hover.roll_gain, hover.pitch_gain, hover.yaw_gain, hover.vertical_gain):
        assert g == pytest.approx(1.0, abs=1e-3)
    # the reaction torque is even in blade pitch: at 0 N thrust its slope dQ/dT is small and the
    # yaw chain delivers under 5 % of the commanded torque (roll/pitch still > 90 %)
    assert abs(coast.yaw_gain) < 0.05
    assert coast.roll_gain > 0.9 and coast.pitch_gain > 0.9
    assert abs(coast.yaw_effectiveness_m) < 0.5 * hover.yaw_effectiveness_m


def test_margins_of_an_integrator_with_delay_match_the_analytic_values():
    # L = k e^{-s d} / s: |L| = 1 at w = k, phase margin 90 deg - k d (rad), gain margin at the
    # phase crossover w_pc = pi / (2 d): GM = w_pc / k (Astrom & Murray, Feedback Systems, ex. 10.3)
    k, d = 10.0, 0.02
    w = np.logspace(-1, 3, 20000)
    m = loops.margins_fr(k * np.exp(-1j * w * d) / (1j * w), w)
    assert m.crossover_radps == pytest.approx(k, rel=1e-3)
    assert m.phase_margin_deg == pytest.approx(90.0 - math.degrees(k * d), abs=0.05)
    assert m.gain_margin_db == pytest.approx(20 * math.log10(math.pi / (2 * d) / k), abs=0.05)


def test_numpy_disk_margin_equals_python_control(reference_vehicle, result):
    L = result.linear["roll.rate"][0]
    w = loops.grid(1.0 / reference_vehicle.imu.rate_hz)
    ours = loops.margins_fr(control.frequency_response(L, w).complex.ravel(), w).disk_margin
    # same formula (Seiler et al. 2020) on the same grid: equal to rounding
    assert ours == pytest.approx(float(control.disk_margins(L, w)[0]), rel=1e-6)


def test_tuned_loops_meet_the_specification(result):
    spec = result.spec
    for name, rep in result.loops.items():
        # the optimizer uses the exact delay, the report a 3rd-order Pade: they agree to < 0.5 deg
        assert rep.phase_margin_deg >= spec.phase_margin_deg - 0.5, name
        assert rep.gain_margin_db >= spec.gain_margin_db, name
        # a disk margin under 0.3 would mean the classical margins hide a near-critical frequency
        assert rep.disk_margin > 0.3, name
        assert rep.settling_time_s <= 3.0 / rep.crossover_hz, name
    for axis in AXES:
        rate, angle = result.loops[f"{axis}.rate"], result.loops[f"{axis}.angle"]
        # rate crossover as high as the servo allows: its corner 1/(2 pi tau), within 1 %
        assert rate.crossover_hz == pytest.approx(result.servo_limit_hz, rel=0.01)
        assert angle.crossover_hz <= rate.crossover_hz / 3.0 * 1.01
        assert rate.overshoot_pct <= spec.rate_overshoot_pct
        assert angle.overshoot_pct <= spec.angle_overshoot_pct
    # a type-1 loop's rise is about 1.8 / w_c for well-damped loops (second-order rule); within 2x
    rr = result.loops["roll.rate"]
    assert 0.5 < rr.rise_time_s * 2 * math.pi * rr.crossover_hz / 1.8 < 2.0


def test_tuning_is_deterministic_and_fast(reference_vehicle, result):
    t0 = time.perf_counter()
    again = tune_gains(reference_vehicle)
    elapsed = time.perf_counter() - t0
    assert again == result.gains
    assert json.dumps(again.to_dict()) == json.dumps(result.gains.to_dict())
    assert elapsed < 2.0   # the simulator calls this for its default gains


def test_slow_servo_gets_a_lower_crossover(reference_vehicle, result):
    slow = tune(_slow(reference_vehicle))
    for axis in AXES:
        fast_hz = result.loops[f"{axis}.rate"].crossover_hz
        slow_hz = slow.loops[f"{axis}.rate"].crossover_hz
        # the servo limit scales as 1/tau: a third, within 2 %
        assert slow_hz == pytest.approx(fast_hz / 3.0, rel=0.02)
        assert slow.loops[f"{axis}.angle"].crossover_hz < result.loops[f"{axis}.angle"].crossover_hz


def test_tau_sensitivity_is_reported_and_plausible(result):
    s = result.loops["roll.rate"].tau_sensitivity
    # a slower plant servo (compensator still nominal) lowers the crossover, a faster one raises it
    assert s["tau_x1.3"]["crossover_hz"] < result.loops["roll.rate"].crossover_hz < s["tau_x0.7"]["crossover_hz"]


def test_impossible_specifications_are_refused(reference_vehicle, result):
    with pytest.raises(ZgtoolError, match="above what the servo allows"):
        tune(reference_vehicle, TuneSpec(rate_crossover_hz=2.0 * result.servo_limit_hz))
    with pytest.raises(ZgtoolError, match="phase_margin_deg 89"):   # the library names its parameter
        tune(reference_vehicle, TuneSpec(phase_margin_deg=89.0))
    with pytest.raises(ZgtoolError, match="must be in"):
        TuneSpec(phase_margin_deg=95.0)


def test_cli_json_round_trip_and_refusal(tmp_path, result):
    runner = CliRunner()
    out = tmp_path / "tune.json"
    res = runner.invoke(app, ["tune", "--json", str(out), "--plot-dir", str(tmp_path / "fig")])
    assert res.exit_code == 0, res.output
    doc = json.loads(out.read_text())
    for axis in AXES:
        for key in ("phase_margin_deg", "gain_margin_db", "crossover_hz"):
            assert set(doc[axis][key]) == {"rate", "angle"}
        assert set(doc[axis]["rate"]) == {"kp", "ki", "kd"}
    assert load_gains(out) == result.gains
    assert (tmp_path / "fig" / "bode_roll_rate.png").stat().st_size > 10_000
    assert (tmp_path / "fig" / "step_roll.png").stat().st_size > 10_000
    bad = runner.invoke(app, ["tune", "--no-plots", "--phase-margin-deg", "89"])
    assert bad.exit_code == 1
    assert "--phase-margin-deg 89" in (bad.stderr if hasattr(bad, "stderr") else bad.output)  # the CLI its flag


def test_nonlinear_roll_step_agrees_with_the_linear_prediction(reference_vehicle, result):
    from zgtool.tuning.validate import compare_roll_step

    c = compare_roll_step(reference_vehicle, result, step_rad=0.02)
    # in the small (0.02 rad) the plant is linear to well under 1 %; what is left is the discrete
    # controller against its continuous model (Pade delay, continuous filters): the rise time
    # within 20 % (the brief's bound; measured 1.3 %), overshoot within 5 percentage points
    assert c.rise_time_s == pytest.approx(c.linear_rise_time_s, rel=0.2)
    assert abs(c.overshoot_pct - c.linear_overshoot_pct) < 5.0


def test_library_errors_name_parameters_and_the_cli_its_flags():
    # A notebook user sees the parameter's name; the CLI shows its own flag for the same refusal.
    from zgtool.errors import ParameterError

    with pytest.raises(ParameterError, match=r"^phase_margin_deg: must be in \(0, 90\) deg, got 120") as exc:
        TuneSpec(phase_margin_deg=120)
    assert "--" not in str(exc.value) and exc.value.params == {"phase_margin_deg": None}
    for bad in ({"angle_ratio_max": 0.0}, {"gain_margin_db": float("inf")}, {"accel_filter_hz": float("nan")}):
        with pytest.raises(ParameterError, match=f"^{next(iter(bad))}: "):
            TuneSpec(**bad)
    runner = CliRunner()
    for args, flag in ((["--angle-ratio", "0"], "--angle-ratio: "), (["--phase-margin-deg", "120"],
                                                                       "--phase-margin-deg: ")):
        res = runner.invoke(app, ["tune", "--no-plots", *args])
        assert res.exit_code == 1
        err = res.stderr if hasattr(res, "stderr") else res.output
        assert err.startswith(f"zgtool: error: {flag}"), err
