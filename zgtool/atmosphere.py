"""ISA troposphere (valid to 11 km, far above any mission here): the one density law of zgtool.

``isa_density`` takes floats or arrays; the plant's kernels compile ``isa_formula`` itself with
numba (``zgtool.dynamics.plant.air_density_k``): one formula, two compilations, tested equal."""

from __future__ import annotations

import numpy as np

from zgtool.constants import G0, ISA_LAPSE_K_PER_M, ISA_P0_PA, ISA_T0_K, R_AIR_J_KG_K

# Exponent g0/(R L) of the troposphere pressure law, U.S. Standard Atmosphere 1976, eq. 33a.
_EXPONENT = G0 / (R_AIR_J_KG_K * ISA_LAPSE_K_PER_M)


def isa_formula(altitude_m):
    """rho = p / (R T), T = T0 - L h, p = p0 (T/T0)^(g0/(R L))  (U.S. Standard Atmosphere 1976)."""
    temp = ISA_T0_K - ISA_LAPSE_K_PER_M * altitude_m
    return ISA_P0_PA * (temp / ISA_T0_K) ** _EXPONENT / (R_AIR_J_KG_K * temp)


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
