"""zgtool size: the seed's 1-D bang-coast-bang sizing (Eqs. 1-4.2, corrected 4.2)."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from zgtool.constants import G0
from zgtool.errors import ZgtoolError
from zgtool.sizing import (ConstantDensity, ConstantThrust, InfeasibleMission, MomentumThrust, VerticalModel,
                           climb_thrust_n, infinite_thrust_limit_s, newton_bracketed, parse_sweep, run_sweep,
                           size_vehicle, solve_trajectory, static_thrust_n, vacuum_limit_s)
from zgtool.sizing.model import froude_efficiency, hover_induced_velocity_mps, inflow_ratio
from zgtool.sizing.result import check_coast

P_W, D_M, RHO = 2000.0, 0.66, 1.225


def _eq41_efficiency(power_w, diameter_m, rho, climb_speed):
    """Seed Eq. (4.1) solved for eta as printed, by bracketing (independent of the closed form)."""
    def f(eta):
        return eta * (2 * power_w / (math.pi * rho * diameter_m ** 2 * (1 - eta))) ** (1 / 3) - climb_speed
    return brentq(f, 1e-300, 1 - 1e-15, xtol=1e-300, rtol=1e-15, maxiter=500)


# --- thrust: Eqs. (4), (4.1), corrected (4.2) ---------------------------------------------------

@pytest.mark.parametrize("climb_speed", [0.01, 0.5, 5.0, 13.0, 40.0, 300.0])
def test_closed_form_thrust_equals_seed_eq4_with_eq41(climb_speed):
    eta = _eq41_efficiency(P_W, D_M, RHO, climb_speed)
    seed = eta * P_W / climb_speed                      # seed Eq. (4)
    # Both are double-precision solutions of the same relation: agree to ~1e-12.
    assert climb_thrust_n(P_W, D_M, RHO, climb_speed) == pytest.approx(seed, rel=1e-11)
    assert froude_efficiency(P_W, D_M, RHO, climb_speed) == pytest.approx(eta, rel=1e-11)


def test_corrected_eq42_is_the_zero_speed_limit_of_eq4():
    t0 = static_thrust_n(P_W, D_M, RHO)
    v_h = hover_induced_velocity_mps(P_W, D_M, RHO)
    gaps = []
    for c in (1e-3, 1e-4, 1e-5):
        eta = _eq41_efficiency(P_W, D_M, RHO, c * v_h)
        gaps.append(eta * P_W / (c * v_h) / t0 - 1.0)
    # x = 1 + c/3 + O(c^2) (from x^3 - c x^2 = 1), so T/T(0) - 1 = -c/3: the gap vanishes linearly.
    for c, gap in zip((1e-3, 1e-4, 1e-5), gaps):
        assert gap == pytest.approx(-c / 3, rel=2e-3)
    assert climb_thrust_n(P_W, D_M, RHO, 0.0) == t0


def test_static_thrust_obeys_hover_momentum_theory():
    # Hover momentum theory (Leishman ch. 2): T = 2 rho A v_h^2 and P = T v_h.
    t0, v_h = static_thrust_n(P_W, D_M, RHO), hover_induced_velocity_mps(P_W, D_M, RHO)
    area = math.pi * D_M ** 2 / 4
    assert t0 == pytest.approx(2 * RHO * area * v_h ** 2, rel=1e-14)
    assert t0 * v_h == pytest.approx(P_W, rel=1e-14)
    # T(0) ~ P^(2/3) D^(2/3) rho^(1/3): 8x the power gives 4x the thrust (the printed Eq. 4.2 gives 64x).
    assert static_thrust_n(8 * P_W, D_M, RHO) == pytest.approx(4 * t0, rel=1e-14)


def test_inflow_ratio_solves_its_cubic_without_cancellation():
    for c in np.logspace(-8, 6, 57):
        x = inflow_ratio(float(c))
        # Backward error of the root of x^3 - c x^2 - 1: a few ulps of the largest term.
        assert abs(x ** 3 - c * x ** 2 - 1.0) <= 1e-14 * (x ** 3 + c * x ** 2 + 1.0)
    for c in (30.0, 100.0, 1000.0):
        # Large climb ratio: x = c + 1/c^2 - 2/c^5 + 7/c^8 + O(c^-11) from (c + d)^2 d = 1; the small part is
        # what a cancelling formula would lose (resolution of x is ~1e-16 c).
        assert inflow_ratio(c) - c == pytest.approx(1 / c ** 2 - 2 / c ** 5 + 7 / c ** 8, abs=4e-16 * c + 100 / c ** 11)


def test_braking_thrust_is_static_in_descent():
    law = MomentumThrust(P_W, D_M, rotors=4, efficiency_factor=0.7)
    t0 = 4 * 0.7 * static_thrust_n(P_W, D_M, RHO)
    assert law.available_n(RHO, 0.0) == pytest.approx(t0, rel=1e-15)
    assert law.available_n(RHO, -35.0) == pytest.approx(t0, rel=1e-15)
    assert law.available_n(RHO, 35.0) < t0


# --- trajectory against closed forms -----------------------------------------------------------

def _model(thrust, cd=0.0, cd_brake=0.0, mass=9.0, area=0.5, rho=1.2):
    return VerticalModel(mass_kg=mass, area_m2=area, drag_coefficient=cd, brake_drag_coefficient=cd_brake,
                         thrust=ConstantThrust(thrust), density=ConstantDensity(rho))


MISSION = dict(launch_altitude_m=0.0, launch_speed_mps=3.0, apex_m=119.92, park_altitude_m=30.0)


def test_no_drag_constant_thrust_matches_closed_form():
    m, thrust = 9.0, 250.0
    traj = solve_trajectory(_model(thrust, mass=m), **MISSION)
    a = thrust / m - G0
    h0, v0, apex, park = 0.0, 3.0, 119.92, 30.0
    # h + v^2/(2g) = apex with h, v of constant acceleration: (a/2)(1+a/g) t^2 + v0 (1+a/g) t + E0 - apex = 0.
    qa, qb, qc = 0.5 * a * (1 + a / G0), v0 * (1 + a / G0), h0 + v0 ** 2 / (2 * G0) - apex
    t_b = (-qb + math.sqrt(qb ** 2 - 4 * qa * qc)) / (2 * qa)
    t_apex = t_b + (v0 + a * t_b) / G0
    # Fall Delta then stop with deceleration a: g D^2/2 + (g D)^2/(2a) = apex - park.
    delta = math.sqrt(2 * (apex - park) / (G0 * (1 + G0 / a)))
    # RK4 is exact on quadratic h(t); what is left is the Newton tolerance (1e-9 m).
    assert traj.boost_end_s == pytest.approx(t_b, rel=1e-9)
    assert traj.brake_start_s == pytest.approx(t_apex + delta, rel=1e-9)
    assert traj.stop_s == pytest.approx(t_apex + delta + G0 * delta / a, rel=1e-9)
    assert traj.stop_altitude_m == pytest.approx(park, abs=1e-8)


def test_quadratic_drag_constant_thrust_matches_closed_form():
    m, thrust, rho, area, cd, cdb = 9.0, 250.0, 1.2, 0.5, 0.6, 1.5
    traj = solve_trajectory(_model(thrust, cd, cdb, m, area, rho), **MISSION)
    apex, park, v0 = 119.92, 30.0, 3.0
    k, kb, f = 0.5 * rho * area * cd, 0.5 * rho * area * cdb, thrust - m * G0
    vt = math.sqrt(f / k)
    # m v' = F - k v^2: h(v) = -(m/2k) ln((F - k v^2)/(F - k v0^2)), t(v) = m/(k vt) [artanh(v/vt)]_v0^v.
    def height(v):
        return -(m / (2 * k)) * math.log((f - k * v * v) / (f - k * v0 * v0))
    v_b = brentq(lambda v: height(v) + v * v / (2 * G0) - apex, v0, vt * (1 - 1e-15), xtol=1e-14, rtol=1e-15)
    t_b = m / (k * vt) * (math.atanh(v_b / vt) - math.atanh(v0 / vt))
    t_apex = t_b + v_b / G0
    # Brake, v < 0: m v' = F + kb v^2; h_stop - h_s = (m/2kb) ln(F/(F + kb v_s^2)).
    def stop_alt(d):
        v_s = -G0 * d
        return apex - 0.5 * G0 * d * d + (m / (2 * kb)) * math.log(f / (f + kb * v_s * v_s))
    delta = brentq(lambda d: stop_alt(d) - park, 0.0, 10.0, xtol=1e-14, rtol=1e-15)
    # RK4 at 0.01 s on these smooth solutions: global error ~1e-9 s; 1e-6 relative has margin.
    assert traj.boost_end_s == pytest.approx(t_b, rel=1e-6)
    assert traj.boost_end_state[1] == pytest.approx(v_b, rel=1e-6)
    assert traj.brake_start_s == pytest.approx(t_apex + delta, rel=1e-6)
    assert traj.brake_start_s - traj.boost_end_s == pytest.approx(v_b / G0 + delta, rel=1e-6)


def test_rk4_is_fourth_order(reference_vehicle):
    model = VerticalModel.from_vehicle(reference_vehicle)
    mission = dict(launch_altitude_m=0.0, launch_speed_mps=0.0, apex_m=119.92, park_altitude_m=30.0)
    mg = {dt: (lambda tr: tr.brake_start_s - tr.boost_end_s)(solve_trajectory(model, step_s=dt, **mission))
          for dt in (0.08, 0.04, 0.005)}
    ratio = abs(mg[0.08] - mg[0.005]) / abs(mg[0.04] - mg[0.005])
    assert 12 < ratio < 20      # 2^4 = 16 for a fourth-order method (reference at dt/8 adds < 1/16^2)


def test_brake_start_matches_backward_integration_from_park(reference_vehicle):
    """Independent check of the shooting Newton: integrate the braking law backward from rest at
    the park altitude until it meets the 0-g parabola through the apex."""
    model = VerticalModel.from_vehicle(reference_vehicle)
    traj = solve_trajectory(model, launch_altitude_m=0.0, launch_speed_mps=0.0, apex_m=119.92,
                            park_altitude_m=30.0)
    def rhs(x):
        return np.array([x[1], model.brake_accel(x[0], x[1])])
    def step(x, dt):
        k1 = rhs(x)
        k2 = rhs(x + dt / 2 * k1)
        k3 = rhs(x + dt / 2 * k2)
        k4 = rhs(x + dt * k3)
        return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    def energy(x):
        return x[0] + x[1] ** 2 / (2 * G0) - 119.92
    x, dt = np.array([30.0, 0.0]), -0.002
    while energy(step(x, dt)) < 0:
        x = step(x, dt)
    d = brentq(lambda s: energy(step(x, -s)), 0.0, -dt, xtol=1e-15)
    v_cross = step(x, -d)[1]
    # Both are RK4 solutions of the same law (steps 0.01 and 0.002 s): agree to ~1e-9 s.
    assert traj.brake_start_s == pytest.approx(traj.apex_s - v_cross / G0, abs=1e-7)


# --- Newton ----------------------------------------------------------------------------------

@pytest.mark.parametrize("x0", [-19.0, -5.0, 10.0, 29.0])
def test_newton_converges_where_plain_newton_diverges(x0):
    # Plain Newton on atan diverges from |x - root| > 1.39 (the iterates grow); the bracket saves it.
    root, _ = newton_bracketed(lambda x: (math.atan(x - 1.0), 1.0 / (1.0 + (x - 1.0) ** 2)), -20.0, 30.0, x0,
                               increasing=True, ftol=1e-14)
    assert root == pytest.approx(1.0, abs=1e-13)


def test_transitions_do_not_depend_on_the_starting_guess(reference_vehicle):
    model = VerticalModel.from_vehicle(reference_vehicle)
    mission = dict(launch_altitude_m=0.0, launch_speed_mps=0.0, apex_m=119.92, park_altitude_m=30.0)
    base = solve_trajectory(model, **mission)
    assert base.boost_iterations <= 5 and base.brake_iterations <= 6   # Newton from the default guesses
    for boost_guess, brake_guess in [(0.0, base.apex_s), (1e3, 1e6), (0.5, -1e3)]:
        other = solve_trajectory(model, boost_guess_s=boost_guess, brake_guess_s=brake_guess, **mission)
        # Event tolerances are 1e-9 m; at ~25-40 m/s that is < 1e-10 s.
        assert other.boost_end_s == pytest.approx(base.boost_end_s, abs=1e-9)
        assert other.brake_start_s == pytest.approx(base.brake_start_s, abs=1e-9)


# --- properties of the sizing ---------------------------------------------------------------

def _vary(vehicle, **changes):
    sections = {}
    for key, value in changes.items():
        section, fld = key.split("__")
        sections.setdefault(section, {})[fld] = value
    return dataclasses.replace(vehicle, **{s: dataclasses.replace(getattr(vehicle, s), **v)
                                           for s, v in sections.items()})


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mass=st.floats(2.0, 25.0), power=st.floats(300.0, 4000.0), diameter=st.floats(0.3, 0.9),
       cd=st.floats(0.0, 1.5), cd_brake=st.floats(0.0, 3.0), area=st.floats(0.1, 1.0),
       park=st.floats(0.0, 60.0), launch=st.floats(0.0, 80.0), speed=st.floats(0.0, 15.0))
def test_microgravity_time_never_beats_the_vacuum_bounds(reference_vehicle, mass, power, diameter, cd,
                                                         cd_brake, area, park, launch, speed):
    veh = _vary(reference_vehicle, airframe__mass_kg=mass, airframe__drag_coefficient=cd,
                airframe__air_brake_drag_coefficient=cd_brake, airframe__planform_area_m2=area,
                rotor__max_shaft_power_w=power, rotor__diameter_m=diameter, mission__park_altitude_m=park,
                mission__launch_altitude_m=launch, mission__launch_speed_mps=speed)
    law = MomentumThrust(power, diameter, 4, veh.rotor.thrust_efficiency_factor)
    assume(law.available_n(1.2, 0.0) > 1.3 * veh.weight_n)
    try:
        res = size_vehicle(veh, step_s=0.02)
    except InfeasibleMission:
        assume(False)
    d = res.to_dict()
    apex = veh.mission.apex_m
    assert d["microgravity_time_s"] > 0
    assert d["microgravity_time_s"] < infinite_thrust_limit_s(apex, park, launch) + 1e-9
    if d["boost_end_altitude_m"] >= park:
        assert d["microgravity_time_s"] < vacuum_limit_s(apex, park) + 1e-9
    # The two events hold to the Newton tolerance (1e-9 m).
    assert d["stop_altitude_m"] == pytest.approx(park, abs=1e-7)
    assert d["boost_end_altitude_m"] + d["boost_end_speed_mps"] ** 2 / (2 * G0) == pytest.approx(apex, abs=1e-7)


def test_symmetric_vacuum_limit_can_be_beaten_below_the_park_altitude():
    # Constant 40 g thrust, no drag, launch at 0, park at 30: the boost ends near the ground, so the
    # rise alone lasts almost sqrt(2 apex/g) > sqrt(2 (apex - park)/g).
    traj = solve_trajectory(_model(9.0 * 40 * G0), launch_altitude_m=0.0, launch_speed_mps=0.0,
                            apex_m=119.92, park_altitude_m=30.0)
    mg = traj.brake_start_s - traj.boost_end_s
    assert vacuum_limit_s(119.92, 30.0) < mg < infinite_thrust_limit_s(119.92, 30.0, 0.0)


def _mg(vehicle, **changes):
    return size_vehicle(_vary(vehicle, **changes)).microgravity_time_s


def test_microgravity_time_rises_with_power_and_falls_with_drag(reference_vehicle):
    # Differences here are > 1e-3 s, numerical error ~1e-9 s: strict monotonicity is meaningful.
    by_power = [_mg(reference_vehicle, rotor__max_shaft_power_w=p) for p in (800, 1500, 2000, 3000, 4500)]
    by_drag = [_mg(reference_vehicle, airframe__drag_coefficient=c) for c in (0.0, 0.3, 0.6, 1.2, 2.0)]
    by_brake = [_mg(reference_vehicle, airframe__air_brake_drag_coefficient=c) for c in (0.0, 0.6, 1.5, 3.0)]
    by_mass = [_mg(reference_vehicle, airframe__mass_kg=m) for m in (5.0, 9.0, 15.0, 25.0)]
    assert np.all(np.diff(by_power) > 1e-3)
    assert np.all(np.diff(by_drag) < -1e-3)
    assert np.all(np.diff(by_brake) > 1e-3)     # the seed's air brakes lengthen the 0-g segment
    assert np.all(np.diff(by_mass) < -1e-3)


def test_reference_vehicle_result(reference_vehicle):
    res = size_vehicle(reference_vehicle)
    d = res.to_dict()
    # Regression values of this model, solved at step 0.0025 s (step 0.01 s agrees to 2e-10 s).
    assert d["microgravity_time_s"] == pytest.approx(6.445482978, abs=1e-6)
    assert d["boost_end_s"] == pytest.approx(4.200745734, abs=1e-6)
    assert d["brake_start_s"] == pytest.approx(10.646228711, abs=1e-6)
    assert d["boost_end_altitude_m"] == pytest.approx(88.571345, abs=1e-5)
    # Physical consistency of the same result.
    assert d["apex_m"] == pytest.approx(121.92 - 2.0, abs=1e-12)
    assert d["brake_start_speed_mps"] == pytest.approx(-G0 * (d["brake_start_s"] - d["apex_time_s"]), rel=1e-12)
    assert d["static_thrust_to_weight"] == pytest.approx(
        4 * 0.7 * static_thrust_n(2000.0, 0.66, 1.225) / (9.0 * G0), rel=1e-3)   # ISA rho(0) = 1.2250
    assert d["peak_boost_accel_g"] == pytest.approx(d["static_thrust_to_weight"] - 1.0, rel=1e-12)
    assert d["meets_4s"] and d["meets_5s"] and d["mass_ok"]
    assert d["microgravity_time_s"] < d["vacuum_limit_s"]
    # The late fall is too fast to hold: drag at 38 m/s exceeds the reversed thrust available there.
    assert not d["coast_thrust_ok"] and 5.0 < d["microgravity_time_thrust_limited_s"] < d["microgravity_time_s"]
    json.dumps(d, allow_nan=False)
    assert list(res.to_pandas().columns[:5]) == ["t_s", "altitude_m", "speed_mps", "thrust_n", "phase"]


def test_holdable_coast_ends_where_drag_exceeds_reversed_thrust(reference_vehicle):
    rho = 1.2
    base = VerticalModel.from_vehicle(reference_vehicle)
    model = dataclasses.replace(base, density=ConstantDensity(rho))
    traj = solve_trajectory(model, launch_altitude_m=0.0, launch_speed_mps=0.0, apex_m=119.92,
                            park_altitude_m=30.0)
    check = check_coast(model, traj)
    k = 0.5 * rho * 0.5 * 0.6
    v_star = brentq(lambda v: k * v * v - model.thrust.available_n(rho, v), 1.0, 100.0, xtol=1e-13)
    # Holdable from the boost end (T > D there) until the fall speed reaches v_star; bisection to 1e-15 s.
    assert check.holdable_s == pytest.approx(traj.apex_s + v_star / G0 - traj.boost_end_s, abs=1e-9)


# --- sweeps ----------------------------------------------------------------------------------

def test_sweep_parsing_and_validation(reference_vehicle):
    spec = parse_sweep("mass_kg=5:20:16", reference_vehicle)
    assert (spec.section, spec.field, len(spec.values)) == ("airframe", "mass_kg", 16)
    assert spec.values[1] - spec.values[0] == pytest.approx(1.0, abs=1e-12)
    assert parse_sweep("rotor.max_shaft_power_w=500:3000:11", reference_vehicle).values[-1] == 3000.0
    for bad in ["mass_kg", "mass_kg=5:20", "mass_kg=a:20:3", "mass_kg=5:20:1", "mass_kg=5:5:3",
                "=1:2:3", "nope=1:2:3", "airframe.nope=1:2:3", "ceiling_m=100:110:3", "rotor.blades=2:4:3",
                "mass_kg=5:inf:3"]:
        with pytest.raises(ZgtoolError, match="--sweep"):
            parse_sweep(bad, reference_vehicle)
    with pytest.raises(ZgtoolError, match=r"mass_kg = -1.*must be > 0"):
        run_sweep(reference_vehicle, parse_sweep("mass_kg=-1:20:3", reference_vehicle))


def test_sweep_marks_points_the_vehicle_cannot_fly(reference_vehicle):
    sw = run_sweep(reference_vehicle, parse_sweep("airframe.mass_kg=9:60:2", reference_vehicle), step_s=0.02)
    first, last = sw.rows
    assert first["feasible"] and first["microgravity_time_s"] == pytest.approx(6.4455, abs=1e-3)
    # 60 kg: static thrust 419 N is below the weight 588 N.
    assert not last["feasible"] and "weight" in last["reason"] and last["mass_ok"] is False
    df = sw.to_pandas()
    assert list(df["airframe.mass_kg"]) == [9.0, 60.0]


# --- CLI -------------------------------------------------------------------------------------

def _run(args):
    from typer.testing import CliRunner

    from zgtool.cli.main import app
    return CliRunner().invoke(app, args)


def test_cli_writes_json_profiles_and_plot(tmp_path):
    res = _run(["size", "--out", str(tmp_path / "o"), "--json", str(tmp_path / "r.json"),
                "--profiles", str(tmp_path / "p.csv"), "--step-s", "0.02"])
    assert res.exit_code == 0, res.output
    d = json.loads((tmp_path / "r.json").read_text())
    for key in ("microgravity_time_s", "boost_end_s", "brake_start_s", "apex_m"):
        assert isinstance(d[key], float)
    assert (tmp_path / "p.csv").read_text().splitlines()[0].startswith("t_s,altitude_m,speed_mps,thrust_n,phase")
    assert (tmp_path / "o" / "trajectory.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "the coast cannot be held at 0 g" in res.output


def test_cli_says_when_requirements_are_missed(tmp_path):
    from zgtool.vehicle import reference_vehicle_path

    ref = reference_vehicle_path()
    shutil.copy(ref.parent / "thrust_stand.csv", tmp_path / "thrust_stand.csv")
    text = ref.read_text().replace("mass_kg = 9.0", "mass_kg = 30.0")
    (tmp_path / "heavy.toml").write_text(text)
    res = _run(["size", "--vehicle", str(tmp_path / "heavy.toml"), "--out", str(tmp_path / "o"),
                "--sweep", "rotor.max_shaft_power_w=1000:3000:3", "--step-s", "0.02"])
    assert res.exit_code == 0, res.output
    out = " ".join(res.output.split())
    assert "less than 4 s" in out and "less than 5 s" in out and "over the 25 kg limit" in out
    rows = (tmp_path / "o" / "sweep_rotor.max_shaft_power_w.csv").read_text().splitlines()
    assert len(rows) == 4 and (tmp_path / "o" / "sweep_rotor.max_shaft_power_w.png").is_file()


@pytest.mark.parametrize("spec", ["mass_kg=1:2", "bogus=1:2:3", "mass_kg=-1:20:3"])
def test_cli_refuses_bad_sweeps_with_one_line(tmp_path, spec):
    res = _run(["size", "--out", str(tmp_path / "o"), "--sweep", spec])
    assert res.exit_code == 1
    assert res.stderr.startswith("zgtool: error: --sweep") and res.stderr.count("\n") == 1
    assert not (tmp_path / "o").exists()      # nothing written
