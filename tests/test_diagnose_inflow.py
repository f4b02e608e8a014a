"""The momentum-theory rotor inflow law (zgtool.models.inflow) that diagnose fits as rotor_inflow."""

from __future__ import annotations

import math

import pytest

from zgtool.models.inflow import induced_inflow, momentum_thrust

#: The reference rotor (vehicle.toml): 0.66 m diameter at 3600 rpm; sea-level density.
AREA_M2 = math.pi * 0.33 ** 2
TIP_MPS = 3600.0 * math.pi / 30.0 * 0.33
RHO = 1.225
SIGMA_A = 0.55          # solidity ~0.09 times a lift slope ~0.95 x 2 pi


def thrust(static_n: float, climb_mps: float, sigma_a: float = SIGMA_A) -> float:
    return momentum_thrust(static_n, climb_mps, RHO, AREA_M2, TIP_MPS, sigma_a)


@pytest.mark.parametrize("static_n", [-110.0, -5.0, 0.0, 22.0, 119.0])
def test_static_thrust_is_the_stand_curve(static_n):
    """At zero axial speed the law returns the stand's thrust (the pitch term is fitted to it); the
    bisection's 2^-50 of the thrust-coefficient range is ~1e-11 N."""
    assert thrust(static_n, 0.0) == pytest.approx(static_n, abs=1e-8)


def test_climb_costs_thrust_and_descent_gives_it():
    """Blade-element momentum theory: climbing through the disk lowers the blades' angle of attack;
    descending in the windmill-brake state (V_c < -2 v_h) raises it."""
    hover = 22.0
    assert thrust(hover, 5.0) < hover < thrust(hover, -20.0)
    assert thrust(119.0, 20.0) < thrust(119.0, 10.0) < 119.0


def test_reversed_thrust_is_the_rotor_seen_from_the_other_side():
    for static_n, climb in ((60.0, 8.0), (22.0, -3.0), (5.0, -25.0)):
        assert thrust(-static_n, -climb) == pytest.approx(-thrust(static_n, climb), abs=1e-8)


def test_hover_slope_is_the_linearised_law():
    """d C_T / d lambda_c at hover = -(K/2) / (1 + K / (4 lambda_h)), K = sigma a / 4: from C_T = K
    (theta - lambda_c - lambda_i) with d lambda_i = -d lambda_c / 2 + d C_T / (4 lambda_h) on the
    climb branch. A forward difference over 0.01 m/s (the induced-velocity curve has a kink at hover:
    momentum branch above, Leishman's empirical curve below) agrees to 0.5 %."""
    hover, dv = 22.0, 0.01
    k = SIGMA_A / 4.0
    lam_h = math.sqrt(0.5 * hover / (RHO * AREA_M2 * TIP_MPS ** 2))
    expected = 0.5 * k * RHO * AREA_M2 * TIP_MPS / (1.0 + k / (4.0 * lam_h))
    assert -(thrust(hover, dv) - hover) / dv == pytest.approx(expected, rel=5e-3)


def test_induced_inflow_curve_is_continuous_where_its_branches_meet():
    """Momentum theory in climb and in the windmill state, Leishman's empirical curve between them
    (kappa = 1): equal at hover, within 2.6 % at V_c = -2 v_h."""
    lam_h = math.sqrt(0.5 * 0.004)
    assert induced_inflow(0.0, 0.004) == pytest.approx(lam_h, rel=1e-12)
    assert induced_inflow(-1e-9, 0.004) == pytest.approx(lam_h, rel=1e-6)
    below, above = induced_inflow(-2.0 * lam_h + 1e-9, 0.004), induced_inflow(-2.0 * lam_h - 1e-9, 0.004)
    assert abs(below / above - 1.0) < 0.027


def test_no_inflow_law_without_a_blade_slope():
    assert thrust(50.0, 15.0, sigma_a=0.0) == 50.0
