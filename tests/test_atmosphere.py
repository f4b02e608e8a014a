"""One ISA law: the Python function (floats and arrays) and the plant kernel's compilation agree."""

import numpy as np
import pytest

from zgtool.atmosphere import NEAR_STEP_M, density_ratio, isa_density, isa_density_near, isa_formula
from zgtool.dynamics.plant import air_density, air_density_k


def test_sea_level_density_is_the_standard_value():
    # U.S. Standard Atmosphere 1976: rho0 = 1.2250 kg/m^3 at h = 0.
    assert isa_density(0.0) == pytest.approx(1.2250, abs=5e-5)


@pytest.mark.parametrize("altitude_m", [0.0, 30.0, 121.92, 1500.0, 11000.0])
def test_python_array_and_compiled_forms_agree(altitude_m):
    # Same formula compiled twice: numba's pow may differ from CPython's in the last ulp.
    ref = isa_density(altitude_m)
    assert air_density(altitude_m) == ref
    assert air_density_k(altitude_m) == pytest.approx(ref, rel=4e-16)
    assert float(isa_density(np.array([altitude_m]))[0]) == pytest.approx(ref, rel=4e-16)


def test_density_ratio_at_the_stand_density_is_one_at_sea_level():
    assert density_ratio(isa_density(0.0), 0.0) == 1.0
    # Near sea level d(ln rho)/dh = -(g0/(R T0) - L/T0) = -1/10.4 km (differentiating the ISA law).
    assert density_ratio(isa_density(0.0), 100.0) == pytest.approx(np.exp(-100.0 / 10400.0), rel=1e-3)



def _law_extended(altitude_m):
    """The ISA law in extended precision (x86's 80-bit long double: 64-bit mantissa)."""
    from zgtool.constants import G0, ISA_LAPSE_K_PER_M, ISA_P0_PA, ISA_T0_K, R_AIR_J_KG_K

    ld = np.longdouble
    temp = ld(ISA_T0_K) - ld(ISA_LAPSE_K_PER_M) * ld(altitude_m)
    return ld(ISA_P0_PA) * (temp / ld(ISA_T0_K)) ** (ld(G0) / (ld(R_AIR_J_KG_K) * ld(ISA_LAPSE_K_PER_M))) / (
        ld(R_AIR_J_KG_K) * temp)


@pytest.mark.skipif(np.finfo(np.longdouble).eps > 1e-18, reason="needs an extended-precision long double")
def test_the_density_stepped_from_a_nearby_altitude_is_the_law_to_rounding():
    # isa_density_near's binomial series to e^3: within NEAR_STEP_M its truncation (< 5e-19 of
    # rho) is below the double's rounding. Against the law in extended precision, from a correctly
    # rounded density, what is left is two roundings (4e-16); the law itself evaluated in doubles
    # is only good to 1.2e-15 (pow multiplies its base's rounding by the exponent, 5.3).
    rng = np.random.default_rng(7)
    worst_stepped = worst_law = 0.0
    for altitude_m in rng.uniform(-50.0, 3000.0, 4000):
        new_m = altitude_m + rng.uniform(-NEAR_STEP_M, NEAR_STEP_M)
        truth = _law_extended(new_m)
        stepped = isa_density_near(float(_law_extended(altitude_m)), altitude_m, new_m)
        worst_stepped = max(worst_stepped, abs(float(np.longdouble(stepped) / truth - 1)))
        worst_law = max(worst_law, abs(float(np.longdouble(isa_formula(new_m)) / truth - 1)))
    assert worst_stepped < 4e-16
    assert worst_law < 1.5e-15
    # and the truncation is a real limit: 1 km away the series is off (the plant then uses the law)
    assert abs(isa_density_near(isa_formula(0.0), 0.0, 1000.0) / isa_formula(1000.0) - 1.0) > 1e-7
