"""Layered geofence: closed-form unpowered path (vacuum, drag, ISA bound) and the classification."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from zgtool.atmosphere import isa_density
from zgtool.constants import G0
from zgtool.errors import ZgtoolError
from zgtool.safety.geofence import Geofence, fall_time


def _with_drag(vehicle, cd, lateral):
    return dataclasses.replace(vehicle, airframe=dataclasses.replace(
        vehicle.airframe, drag_coefficient=cd, lateral_drag_area_m2=lateral))


def _integrate(vehicle, state, rho_of_alt):
    """Unpowered point mass (n, e, alt, vn, ve, climb) to the ground with scipy (reference only)."""
    air = vehicle.airframe

    def rhs(_, x):
        rho = rho_of_alt(x[2])
        kv = rho * air.drag_coefficient * air.planform_area_m2 / (2 * air.mass_kg)
        ch = rho * air.lateral_drag_area_m2 / (2 * air.mass_kg)
        vh = math.hypot(x[3], x[4])
        return [x[3], x[4], x[5], -ch * vh * x[3], -ch * vh * x[4], -G0 - kv * x[5] * abs(x[5])]

    ground = lambda _, x: x[2]  # noqa: E731
    ground.terminal, ground.direction = True, -1
    sol = solve_ivp(rhs, (0, 200), state, events=ground, rtol=1e-11, atol=1e-11, dense_output=True,
                    method="DOP853")
    t_end = sol.t_events[0][0]
    ts = np.linspace(0, t_end, 20001)
    xs = sol.sol(ts)
    return xs[2].max(), np.hypot(xs[0], xs[1]).max(), t_end


def test_vacuum_apex_and_range_are_the_textbook_values(reference_vehicle):
    fence = Geofence(_with_drag(reference_vehicle, 0.0, 0.0))
    h, w, u = 40.0, 15.0, 3.0
    apex, r_max, t = fence.predict(0.0, 0.0, h, u, 0.0, w)
    assert apex == pytest.approx(h + w ** 2 / (2 * G0), rel=1e-14)  # v^2/(2 g)
    assert t == pytest.approx(w / G0 + math.sqrt(2 * apex / G0), rel=1e-14)
    assert r_max == pytest.approx(u * t, rel=1e-14)
    # Level flight at height h: range u sqrt(2h/g).
    _, r_max, _ = fence.predict(0.0, 0.0, h, u, 0.0, 0.0)
    assert r_max == pytest.approx(u * math.sqrt(2 * h / G0), rel=1e-14)


@pytest.mark.parametrize("state", [
    (3.0, -2.0, 30.0, 4.0, 1.0, 20.0),    # climbing
    (0.0, 5.0, 100.0, -1.0, 2.0, -5.0),   # descending below terminal speed (21.9 m/s)
    (1.0, 0.0, 80.0, 0.5, 0.0, -35.0),    # descending faster than terminal speed
    (0.0, 0.0, 60.0, 0.0, 0.0, 0.0),      # hovering
])
def test_closed_form_equals_numerical_integration_at_constant_density(reference_vehicle, state):
    rho = 1.2
    fence = Geofence(reference_vehicle, density_range_kg_m3=(rho, rho))
    apex, r_max, t = fence.predict(*state)
    ref_apex, ref_r, ref_t = _integrate(reference_vehicle, list(state), lambda _: rho)
    # DOP853 at rtol 1e-11 and a 2e4-point dense sampling of the maximum: agreement to 1e-8.
    assert apex == pytest.approx(ref_apex, rel=1e-8)
    assert t == pytest.approx(ref_t, rel=1e-8)
    assert r_max == pytest.approx(ref_r, rel=1e-8)


def test_prediction_bounds_the_path_through_the_isa_atmosphere(reference_vehicle):
    fence = Geofence(reference_vehicle)
    isa = lambda h: float(isa_density(max(h, 0.0)))  # noqa: E731
    for state in [(2.0, 1.0, 20.0, 3.0, -2.0, 30.0), (5.0, 0.0, 110.0, 2.0, 0.0, -10.0),
                  (0.0, 0.0, 70.0, 4.0, 4.0, 12.0)]:
        apex, r_max, t = fence.predict(*state)
        ref_apex, ref_r, ref_t = _integrate(reference_vehicle, list(state), isa)
        # Over-estimates by construction, and tight: density varies 1.2 % over the band.
        assert ref_apex <= apex <= ref_apex + 0.01 * (ref_apex - state[2]) + 1e-9
        assert ref_r <= r_max <= ref_r * 1.01
        assert ref_t <= t <= ref_t * 1.01


def test_drag_lowers_the_apex_and_shortens_the_drift_but_lengthens_the_fall(reference_vehicle):
    vacuum = Geofence(_with_drag(reference_vehicle, 0.0, 0.0))
    lateral_only = Geofence(_with_drag(reference_vehicle, 0.0, reference_vehicle.airframe.lateral_drag_area_m2))
    drag = Geofence(reference_vehicle)
    climbing = (0.0, 0.0, 50.0, 5.0, 0.0, 25.0)
    level = (10.0, 0.0, 100.0, 8.0, 0.0, 0.0)
    assert drag.predict(*climbing)[0] < vacuum.predict(*climbing)[0]
    for state in (climbing, level):
        assert lateral_only.predict(*state)[1] < vacuum.predict(*state)[1]
    # Vertical drag keeps the vehicle aloft longer (fall from 100 m: 6.1 s against 4.5 s in vacuum),
    # and the small lateral drag area (0.12 m^2) does not make up for it: the drift is longer with
    # drag, so a vacuum prediction is not a safe bound for the horizontal excursion.
    _, r_vac, t_vac = vacuum.predict(*level)
    _, r_drag, t_drag = drag.predict(*level)
    assert t_drag > 1.3 * t_vac and r_drag > r_vac


def test_critical_boundary_in_climb(reference_vehicle):
    fence = Geofence(reference_vehicle)
    h = 60.0
    k = fence.k_climb
    # Climb speed whose apex is exactly the ceiling: invert ln(1 + k w^2/g)/(2k) = ceiling - h.
    w_star = math.sqrt(G0 * math.expm1(2 * k * (fence.ceiling_m - h)) / k)
    below = fence.check((0.0, 0.0, -h), (0.0, 0.0, -w_star * (1 - 1e-9)))
    above = fence.check((0.0, 0.0, -h), (0.0, 0.0, -w_star * (1 + 1e-9)))
    assert below.inside_critical and below.action == "none"
    assert not above.inside_critical and above.inside_geofence and above.action == "terminate"
    assert above.predicted_apex_m == pytest.approx(fence.ceiling_m, abs=1e-6)


def test_critical_boundary_in_level_flight(reference_vehicle):
    fence = Geofence(reference_vehicle)
    h, r0 = 50.0, 1.0
    t = fall_time(h, 0.0, fence.k_fall)
    c = fence.c_horizontal
    # Outward speed that drifts exactly to the fence: ln(1 + c u t)/c = R - r0.
    u_star = math.expm1(c * (fence.radius_m - r0)) / (c * t)
    inside = fence.check((r0, 0.0, -h), (u_star * (1 - 1e-9), 0.0, 0.0))
    outside = fence.check((r0, 0.0, -h), (u_star * (1 + 1e-9), 0.0, 0.0))
    assert inside.inside_critical and not outside.inside_critical
    assert outside.predicted_max_radius_m == pytest.approx(fence.radius_m, abs=1e-6)
    # The same state rotated about the vertical is the same state.
    ang = 2.0
    rot = fence.check((r0 * math.cos(ang), r0 * math.sin(ang), -h),
                      (u_star * (1 + 1e-9) * math.cos(ang), u_star * (1 + 1e-9) * math.sin(ang), 0.0))
    assert rot.predicted_max_radius_m == pytest.approx(outside.predicted_max_radius_m, rel=1e-12)
    # Flying inwards from the same place stays inside: the far end is then the start.
    back = fence.check((r0, 0.0, -h), (-u_star, 0.0, 0.0))
    assert back.inside_critical


def test_nominal_cone_and_actions(reference_vehicle):
    fence = Geofence(reference_vehicle)
    g = reference_vehicle.geofence
    h = 100.0
    edge = g.nominal_cone_base_radius_m + h * math.tan(math.radians(g.nominal_cone_half_angle_deg))
    assert fence.check((edge - 1e-6, 0.0, -h), (0, 0, 0)).action == "none"
    out = fence.check((edge + 1e-6, 0.0, -h), (0, 0, 0))
    assert not out.inside_nominal and out.inside_critical and out.action == "abort"
    gone = fence.check((g.radius_m + 0.1, 0.0, -h), (0, 0, 0))
    assert not gone.inside_geofence and gone.action == "terminate"
    assert fence.check((0.0, 0.0, -(g.ceiling_m + 0.1)), (0, 0, 0)).action == "terminate"
    # On the ground with a little estimator noise below 0: a floor at 0 is the ground, not a fence.
    assert fence.check((0.0, 0.0, 0.05), (0, 0, 0)).action == "none"
    raised = Geofence(dataclasses.replace(reference_vehicle,
                                          geofence=dataclasses.replace(g, floor_m=5.0)))
    assert not raised.check((0.0, 0.0, -3.0), (0, 0, 0)).inside_geofence


def test_margin_shrinks_the_critical_volume(reference_vehicle):
    state = ((20.0, 0.0, -50.0), (0.0, 0.0, 0.0))
    assert Geofence(reference_vehicle).check(*state).inside_critical
    assert not Geofence(reference_vehicle, margin_m=6.0).check(*state).inside_critical
    with pytest.raises(ZgtoolError, match="margin_m"):
        Geofence(reference_vehicle, margin_m=-1.0)


def test_track_summary_orders_the_breaches(reference_vehicle):
    fence = Geofence(reference_vehicle)
    t = np.arange(0, 20, 0.004)
    # Hover at 50 m drifting north at 2 m/s: out of the cone (6.4 m) first, then out of the
    # critical volume (the fall from 50 m drifts 2 m/s x 3.6 s more), then out of the fence.
    pos = np.column_stack([2.0 * t, np.zeros_like(t), np.full_like(t, -50.0)])
    vel = np.column_stack([np.full_like(t, 2.0), np.zeros_like(t), np.zeros_like(t)])
    track = fence.evaluate_track(t, pos, vel)
    assert not track.inside
    assert track.first_nominal_breach_s < track.first_critical_breach_s < track.first_geofence_breach_s
    assert track.first_geofence_breach_s == pytest.approx(25.0 / 2.0, abs=0.004)
    d = track.to_dict()
    assert d["max_radius_m"] == pytest.approx(2.0 * t[-1]) and d["max_altitude_m"] == 50.0
    # the Monte Carlo's short form gives the same three answers, leaving and staying inside
    assert fence.track_extent(pos) == (track.inside, d["max_radius_m"], d["max_altitude_m"])
    assert fence.track_extent(pos[: int(12.0 / 0.004)]) == (True, pytest.approx(2.0 * 12.0, abs=0.01), 50.0)
    with pytest.raises(ZgtoolError, match="row 3"):
        pos[3, 0] = np.nan
        fence.evaluate_track(t, pos, vel)


def _integrate_in_wind(vehicle, state, wind_ne, rho):
    """The unpowered point mass of the critical test in a constant horizontal wind: the horizontal
    drag on the airspeed v - W (its own quadratic law), the vertical as before; scipy, reference only."""
    air = vehicle.airframe
    kv = rho * air.drag_coefficient * air.planform_area_m2 / (2 * air.mass_kg)
    ch = rho * air.lateral_drag_area_m2 / (2 * air.mass_kg)

    def rhs(_, x):
        un, ue = x[3] - wind_ne[0], x[4] - wind_ne[1]
        u = math.hypot(un, ue)
        return [x[3], x[4], x[5], -ch * u * un, -ch * u * ue, -G0 - kv * x[5] * abs(x[5])]

    ground = lambda _, x: x[2]  # noqa: E731
    ground.terminal, ground.direction = True, -1
    sol = solve_ivp(rhs, (0, 200), state, events=ground, rtol=1e-11, atol=1e-11, dense_output=True,
                    method="DOP853")
    t_end = sol.t_events[0][0]
    xs = sol.sol(np.linspace(0, t_end, 20001))
    return np.hypot(xs[0], xs[1]).max(), math.hypot(xs[0, -1], xs[1, -1]), t_end


@pytest.mark.parametrize("state, wind", [
    ((5.0, 0.0, 110.0, 1.2, 0.5, 0.0), (2.0, 0.0)),      # at the apex, drifting slower than the wind
    ((-3.0, 2.0, 40.0, 0.5, -1.0, 30.0), (1.5, 1.0)),    # climbing across the wind
    ((2.0, 2.0, 80.0, 3.0, 3.0, -20.0), (-1.0, 0.5)),    # descending, flying against the wind
])
def test_the_wind_aware_path_bounds_the_integrated_fall(reference_vehicle, state, wind):
    rho = 1.2
    fence = Geofence(reference_vehicle, density_range_kg_m3=(rho, rho))
    _, r_max, t = fence.predict(*state, wind_ne_mps=wind)
    ref_max, ref_land, ref_t = _integrate_in_wind(reference_vehicle, list(state), wind, rho)
    # DOP853 at rtol 1e-11 sampled at 2e4 points: fall time and landing to 1e-8.
    assert t == pytest.approx(ref_t, rel=1e-8)
    # The bound (module doc: the triangle of the path's chord and end tangents) is never inside
    # the path, and its third corner lies off the path by at most the tangent's gap,
    # u0 a* - s(a*) <= c u0^2 a*^2 / 2 with a* <= T/2.
    u0 = math.hypot(state[3] - wind[0], state[4] - wind[1])
    gap = fence.c_horizontal * u0 * u0 * t * t / 8.0
    assert ref_max * (1 - 1e-8) <= r_max <= ref_max + gap + 1e-8
    if state[0] * wind[0] + state[1] * wind[1] > 0 and ref_land == pytest.approx(ref_max, rel=1e-9):
        # drifting away downwind, the landing point is the farthest: the bound is exact
        assert r_max == pytest.approx(ref_land, rel=1e-8)


def test_wind_moves_the_landing_point_by_the_air_mass(reference_vehicle):
    # Hovering with the air mass (v = W): no airspeed, so the fall lands W T downwind, exactly.
    fence = Geofence(reference_vehicle)
    w = (1.5, -0.8)
    _, r_max, t = fence.predict(0.0, 0.0, 100.0, w[0], w[1], 0.0, wind_ne_mps=w)
    assert r_max == pytest.approx(math.hypot(*w) * t, rel=1e-12)
    # Held still in that wind (v = 0), the air's drag on the small lateral area barely moves it
    # over the fall: W T - ln(1 + x)/c = (x - ln(1 + x))/c with x = c W T = 0.06, 3 % of W T.
    _, r_still, _ = fence.predict(0.0, 0.0, 100.0, 0.0, 0.0, 0.0, wind_ne_mps=w)
    x = fence.c_horizontal * math.hypot(*w) * t
    assert r_still == pytest.approx((x - math.log1p(x)) / fence.c_horizontal, rel=1e-9)
    assert r_still < 0.05 * r_max
    # And calm air is the old straight-line prediction, bit for bit.
    assert fence.predict(1.0, 2.0, 50.0, 3.0, -1.0, 4.0, wind_ne_mps=(0.0, 0.0)) == fence.predict(
        1.0, 2.0, 50.0, 3.0, -1.0, 4.0)


def test_the_faulted_monte_carlo_cut_in_the_wind_falls_inside_the_fence(reference_vehicle):
    # Run 125 of the faulted Monte Carlo (seed 1), 1.53 m/s of wind: cut at the critical volume,
    # it falls with the wind and lands inside (23.6 m of the 25 m fence). (Before the 10 s hover
    # moved the faults' times, run 198 was this case: with a calm fall in the critical test it
    # was cut late and drifted to 26.1 m; with the wind estimate in the fall, 24.5 m.)
    from zgtool.sim.montecarlo import load_dispersions, run_chunk
    from zgtool.sim.simulator import SimConfig
    from zgtool.tuning.defaults import resolve_gains

    (row,) = run_chunk(reference_vehicle, resolve_gains(reference_vehicle), SimConfig(), load_dispersions(), 1,
                       [125], True)
    assert row["exit_status"] == "terminated" and row["inside_geofence"], row
    assert row["max_radius_m"] < reference_vehicle.geofence.radius_m


def test_the_quick_critical_test_is_classify_and_its_bounds_hold(reference_vehicle):
    # critical_and_nominal (the compiled loop's test at every step) must give classify's two
    # booleans on any state: surely_critical may skip the prediction only where its bounds (apex,
    # time to the ground, radius: module doc) are above the prediction's own values. Drawn over the
    # mission's envelope and well past it (climbs to 45 m/s, falls to 60 m/s, wind to 8 m/s), with
    # the margins of a real flight computer (1 m) and of none.
    from zgtool.safety.geofence import classify, critical_and_nominal, predict_path, surely_critical

    rng = np.random.default_rng(11)
    decided = 0
    for margin in (0.0, 1.0):
        fence = Geofence(reference_vehicle, margin_m=margin)
        c = fence.constants
        for _ in range(20000):
            pn, pe = rng.uniform(-26.0, 26.0, 2) * rng.uniform(0.0, 1.0)
            pd = -rng.uniform(-1.0, 125.0)
            vn, ve = rng.normal(0.0, 3.0, 2)
            vd = rng.uniform(-45.0, 60.0)
            wn, we = rng.normal(0.0, 2.5, 2) if rng.uniform() < 0.7 else (0.0, 0.0)
            full = classify(c, pn, pe, pd, vn, ve, vd, wn, we)
            assert critical_and_nominal(c, pn, pe, pd, vn, ve, vd, wn, we) == (full[1], full[2])
            if full[0] and surely_critical(c, full[3], full[4], vn, ve, vd, wn, we):
                decided += 1
                apex, r_max, _ = predict_path(pn, pe, full[4], vn, ve, -vd, *c[7:10], c[6], wn, we)
                assert apex <= c[1] - margin and r_max <= c[0] - margin
    # the bounds decide a good share of these states (the prediction is skipped there)
    assert decided > 4000
