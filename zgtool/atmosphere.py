"""ISA troposphere (valid to 11 km, far above any mission here): the one density law of zgtool.

``isa_density`` takes floats or arrays; the plant's kernels compile ``isa_formula`` itself with
numba (``zgtool.dynamics.plant.air_density_k``): one formula, two compilations, tested equal.
``isa_density_near`` is the same law stepped from a nearby known density (the Runge-Kutta
stages of one plant step), equal to it to rounding."""

from __future__ import annotations

import numpy as np

from zgtool.constants import G0, ISA_LAPSE_K_PER_M, ISA_P0_PA, ISA_T0_K, R_AIR_J_KG_K

# Exponent g0/(R L) of the troposphere pressure law, U.S. Standard Atmosphere 1976, eq. 33a.
_EXPONENT = G0 / (R_AIR_J_KG_K * ISA_LAPSE_K_PER_M)


def isa_formula(altitude_m):
    """rho = p / (R T), T = T0 - L h, p = p0 (T/T0)^(g0/(R L))  (U.S. Standard Atmosphere 1976)."""
    temp = ISA_T0_K - ISA_LAPSE_K_PER_M * altitude_m
    return ISA_P0_PA * (temp / ISA_T0_K) ** _EXPONENT / (R_AIR_J_KG_K * temp)


#: Coefficients of (1 - e)^m, m = g0/(R L) - 1 (density goes as T^m), to e^3 (binomial series).
_M = _EXPONENT - 1.0
_C1, _C2, _C3 = -_M, _M * (_M - 1.0) / 2.0, -_M * (_M - 1.0) * (_M - 2.0) / 6.0
#: Within this altitude step the series below is exact to the double's rounding (its doc).
NEAR_STEP_M = 1.0


def isa_density_near(density_kg_m3, altitude_m, new_altitude_m):
    """ISA density at ``new_altitude_m`` from ``density_kg_m3`` at an altitude_m within
    NEAR_STEP_M of it (the caller checks; beyond, use ``isa_formula``).

    In the troposphere rho ~ T^m with T = T0 - L h, so rho'/rho = (1 - e)^m with
    e = L (h' - h) / T(h), written as its binomial series to e^3. Within 1 m |e| < 2.3e-5 and the
    first term left out, m(m-1)(m-2)(m-3)/24 e^4, is below 5e-19 of rho: far under the double's
    half ulp (1.1e-16). Tested against the law in extended precision: within 4e-16 from a correctly
    rounded density, where ``isa_formula`` in doubles is within 1.2e-15 (its pow multiplies the
    base's rounding by m + 1). For the plant's Runge-Kutta stages, centimetres from the step's
    start: a few multiplications in place of a pow."""
    e = ISA_LAPSE_K_PER_M * (new_altitude_m - altitude_m) / (ISA_T0_K - ISA_LAPSE_K_PER_M * altitude_m)
    return density_kg_m3 + density_kg_m3 * (e * (_C1 + e * (_C2 + e * _C3)))


def isa_density(altitude_m):
    """Air density in kg/m^3 at geopotential altitude (m) above mean sea level; float or array."""
    if isinstance(altitude_m, float | int):
        return isa_formula(altitude_m)
    return isa_formula(np.asarray(altitude_m, dtype=float))


def density_ratio(stand_air_density_kg_m3: float, altitude_m: float) -> float:
    """Thrust scale at an altitude: ISA density there over the stand's air density.

    Static rotor thrust at constant speed and pitch scales with density (blade-element theory,
    T = C_T rho A (Omega R)^2; e.g. Leishman, Principles of Helicopter Aerodynamics, 2nd ed., eq. 2.7).
    The ground under the launch point is taken at sea level.
    """
    return float(isa_density(altitude_m)) / stand_air_density_kg_m3
