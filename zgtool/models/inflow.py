"""Rotor thrust against axial speed at fixed blade pitch and rotor speed: blade-element theory
with the momentum-theory induced velocity (the combined blade-element momentum theory).

The static thrust curve (measured on the stand, climb speed 0) fixes the blade pitch term at each
command; in axial flight the same pitch gives less thrust in climb (the inflow through the disk
grows, the blade's angle of attack falls) and more in descent. Uniform inflow, untwisted or
linearly twisted blades (Leishman, Principles of Helicopter Aerodynamics, 2nd ed., ch. 3, blade
element momentum theory for hover and axial flight):

    C_T = K (theta' - lambda_c - lambda_i),   K = sigma C_l_alpha / 4,

with lambda_c = V_c / (Omega R) the climb inflow (V_c along the thrust), theta' = 2 theta_75 / 3
and the induced inflow lambda_i from momentum theory (Leishman ch. 2, axial climb and descent and
the induced velocity curve), lambda_h =
sqrt(C_T / 2), x = lambda_c / lambda_h:

- climb (x >= 0):               lambda_i / lambda_h = -x/2 + sqrt(x^2/4 + 1)
- windmill brake (x <= -2):     lambda_i / lambda_h = -x/2 - sqrt(x^2/4 - 1)
- vortex ring (-2 < x < 0), where momentum theory has no solution: Leishman's empirical curve
  through measured data, kappa + k1 x + k2 x^2 + k3 x^3 + k4 x^4 with k1..k4 = -1.125, -1.372,
  -1.718, -0.655, and kappa = 1, the ideal rotor both momentum branches assume
  (Leishman's 1.15 is the measured induced-power factor; with 1 the curve meets both branches,
  to 2.6 % at x = -2, instead of jumping 15 % at hover).

The pitch term follows from the static state: C_T0 = K (theta' - lambda_i(0, C_T0)). Negative
thrust (reversed pitch) is the same rotor seen from the other side: the induced inflow is odd in
(lambda_c, C_T), so the law holds for either sign of the thrust and of the speed. One parameter,
sigma C_l_alpha (blade solidity times lift-curve slope, ~0.5 for a rotor of solidity 0.1).
"""

from __future__ import annotations

import math

from numba import njit

#: Leishman's vortex-ring polynomial in x = V_c / v_h, kappa = 1 (module docstring).
_VRS = (1.0, -1.125, -1.372, -1.718, -0.655)
#: Bisection steps on C_T in [-1, 1]: 2^-50 is far below any thrust coefficient's resolution.
_STEPS = 50


@njit(cache=True)
def induced_inflow(lam_c: float, c_t: float) -> float:
    """Induced inflow ratio lambda_i at climb inflow ``lam_c`` and thrust coefficient ``c_t`` (signed:
    odd in (lam_c, c_t), reversed thrust is the rotor seen from the other side)."""
    if c_t < 0.0:
        return -induced_inflow(-lam_c, -c_t)
    if c_t <= 0.0:
        return 0.0
    lam_h = math.sqrt(0.5 * c_t)
    x = lam_c / lam_h
    if x >= 0.0:
        return lam_h * (-0.5 * x + math.sqrt(0.25 * x * x + 1.0))
    if x <= -2.0:
        return lam_h * (-0.5 * x - math.sqrt(max(0.25 * x * x - 1.0, 0.0)))
    return lam_h * (_VRS[0] + x * (_VRS[1] + x * (_VRS[2] + x * (_VRS[3] + x * _VRS[4]))))


@njit(cache=True)
def momentum_thrust(static_n: float, climb_mps: float, density: float, area_m2: float, tip_speed_mps: float,
                    solidity_lift_slope: float) -> float:
    """Thrust (N, signed as ``static_n``) of a rotor whose static thrust at this pitch and density is
    ``static_n``, climbing at ``climb_mps`` along body -z (module docstring)."""
    k = 0.25 * solidity_lift_slope
    if k <= 0.0:
        return static_n
    scale = density * area_m2 * tip_speed_mps * tip_speed_mps
    c0 = static_n / scale
    lam_c = climb_mps / tip_speed_mps
    theta = c0 / k + induced_inflow(0.0, c0)
    lo, hi = -1.0, 1.0
    for _ in range(_STEPS):   # C - K (theta - lam_c - lambda_i(C)) increases with C
        mid = 0.5 * (lo + hi)
        if mid - k * (theta - lam_c - induced_inflow(lam_c, mid)) > 0.0:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi) * scale

