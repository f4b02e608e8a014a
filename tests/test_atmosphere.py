"""One ISA law: the Python function (floats and arrays) and the plant kernel's compilation agree."""

import numpy as np
import pytest

from zgtool.atmosphere import density_ratio, isa_density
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
