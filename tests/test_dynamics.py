"""Physics of the plant: conservation laws, free fall, integrator orders."""

from __future__ import annotations

import math

import numpy as np
import pytest

from zgtool.constants import G0
from zgtool.dynamics.integrators import INTEGRATORS, ORDER
from zgtool.dynamics.plant import N_STATE, derivative, specific_force
from zgtool.dynamics.quaternion import from_euler, normalize, rotation_matrix, to_euler
from zgtool.dynamics.model import build_model


@pytest.fixture(scope="module")
def plant(reference_vehicle):
    return build_model(reference_vehicle).plant


def _free_inputs(cut=True):
    # thrust scale 0 (power cut), no drag, no wind, servos frozen
    return (1500.0,) * 4 + (0.0,) * 4 + ((0.0,) * 4 if cut else (1.0,) * 4) + (0.0, 0.0, 0.0, 0.0)


def _no_drag(plant):
    import dataclasses
    return dataclasses.replace(plant, lateral_cda_m2=0.0, drag_area_z_m2=0.0, ground_k_n_per_m=0.0)


def _spin_state(plant):
    x = [0.0] * N_STATE
    x[2] = -500.0
    x[6:10] = normalize(*from_euler(0.2, -0.1, 0.4))
    x[10:13] = [1.5, -0.7, 2.0]
    return x


def _momentum_energy(x, p):
    ixx, iyy, izz = p.ixx, p.iyy, p.izz
    w = x[10:13]
    hb = (ixx * w[0], iyy * w[1], izz * w[2])
    r = rotation_matrix(*x[6:10])
    h_ned = (r[0] * hb[0] + r[1] * hb[1] + r[2] * hb[2], r[3] * hb[0] + r[4] * hb[1] + r[5] * hb[2],
             r[6] * hb[0] + r[7] * hb[1] + r[8] * hb[2])
    energy = 0.5 * (ixx * w[0] ** 2 + iyy * w[1] ** 2 + izz * w[2] ** 2)
    return np.array(h_ned), energy


@pytest.mark.parametrize("name", ["rk4", "bs3"])
def test_torque_free_body_conserves_momentum_and_energy(plant, name):
    # Euler's equations with no torque conserve the inertial angular momentum and the rotational
    # energy exactly; the discrete error must be at the integrator's order: 10 s at 4 ms with
    # |w| ~ 2.6 rad/s gives (w h)^p ~ 1e-5 (bs3) / 1e-7 (rk4) relative per unit time.
    p = _no_drag(plant)
    x = _spin_state(p)
    h0, e0 = _momentum_energy(x, p)
    u = _free_inputs()
    step = INTEGRATORS[name]
    for k in range(2500):
        x = step(derivative, k * 0.004, x, 0.004, u, p)
        x[6:10] = normalize(*x[6:10])
    h1, e1 = _momentum_energy(x, p)
    tol = {"rk4": 1e-6, "bs3": 1e-4}[name]
    assert np.linalg.norm(h1 - h0) / np.linalg.norm(h0) < tol
    assert abs(e1 - e0) / e0 < tol


def test_free_fall_specific_force_is_zero(plant):
    # No thrust, no drag: the accelerometer reads 0 on every axis and the body falls at g0.
    p = _no_drag(plant)
    x = [0.0] * N_STATE
    x[2] = -100.0
    x[6:10] = normalize(*from_euler(0.3, 0.2, -1.0))
    u = _free_inputs()
    assert max(abs(a) for a in specific_force(0.0, x, u, p)) == 0.0
    for k in range(250):
        x = INTEGRATORS["rk4"](derivative, k * 0.004, x, 0.004, u, p)
    r = rotation_matrix(*x[6:10])
    vd = r[6] * x[3] + r[7] * x[4] + r[8] * x[5]
    assert vd == pytest.approx(G0 * 1.0, rel=1e-12)
    assert -x[2] == pytest.approx(100.0 - 0.5 * G0, rel=1e-12)


def test_resting_on_ground_reads_minus_g(plant):
    # SPEC 1: a vehicle at rest reads acc_z = -9.80665 (the ground carries the weight).
    p = plant
    x = [0.0] * N_STATE
    x[6] = 1.0
    x[2] = p.mass_kg * G0 / p.ground_k_n_per_m   # static sag
    x[13:17] = [1500.0] * 4
    u = (1500.0,) * 4 + (0.0,) * 4 + (0.0,) * 4 + (0.6, 0.0, 0.0, 0.0)
    f = specific_force(0.0, x, u, p)
    assert f[2] == pytest.approx(-G0, rel=1e-12)


def _manoeuvre(p, name, h, t_end=2.0):
    x = _spin_state(p)
    x[3:6] = [3.0, -1.0, -8.0]
    x[13:17] = [1600.0, 1580.0, 1620.0, 1650.0]
    # servos held (the table is piecewise linear in servo position: crossing its knots would
    # make the right-hand side only C0 and cap the observed order)
    u = tuple(x[13:17]) + (1 / 0.075,) * 4 + (1.0,) * 4 + (0.6, 0.0, 0.0, 0.0)
    for k in range(int(round(t_end / h))):
        x = INTEGRATORS[name](derivative, k * h, x, h, u, p)
    return np.array(x[:13])


@pytest.mark.parametrize("name", ["rk4", "bs3"])
def test_integrator_order(plant, name):
    # Smooth manoeuvre (unequal rotor thrusts turning and accelerating the body, gyroscopic
    # coupling, quadratic drag; no ground): the global error falls as h^p. Reference: RK4 at h/16.
    import dataclasses
    p = dataclasses.replace(plant, ground_k_n_per_m=0.0)
    ref = _manoeuvre(p, "rk4", 0.004 / 16)
    errors = [np.linalg.norm(_manoeuvre(p, name, h) - ref) for h in (0.016, 0.008, 0.004)]
    observed = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    assert observed[-1] == pytest.approx(ORDER[name], abs=0.35)


def test_euler_round_trip():
    for angles in [(0.1, -0.2, 0.3), (-1.0, 0.5, 3.0), (0.0, 0.0, -2.0)]:
        assert to_euler(*from_euler(*angles)) == pytest.approx(angles, abs=1e-12)


@pytest.mark.parametrize("name", ["rk4", "bs3"])
def test_compiled_steppers_match_the_reference_tableaux(plant, name):
    # The simulator's inner loop runs the compiled steppers (plant.STEPPERS); they must be the
    # same schemes as zgtool.dynamics.integrators, whose orders the test above measures.
    from zgtool.dynamics.plant import STEPPERS

    x = _spin_state(plant)
    x[3:6] = [3.0, -1.0, -8.0]
    x[13:17] = [1600.0, 1580.0, 1620.0, 1650.0]
    u = (1700.0, 1550.0, 1650.0, 1600.0) + (1 / 0.075,) * 4 + (1.0,) * 4 + (0.6, 1.0, -0.5, 0.2)
    ref = np.array(x)
    for k in range(5):
        ref = np.asarray(INTEGRATORS[name](derivative, k * 0.004, ref, 0.004, u, plant))
    fast = STEPPERS[name](np.array(x), np.array(u), *plant.packed, 0.004, 5)
    np.testing.assert_allclose(fast, ref, rtol=1e-12, atol=1e-9)


def test_a_step_kernel_writes_through_to_its_callers_arrays():
    # zgtool.jit: a step kernel counts no references; called from a counting function, on views of
    # that function's own array (a strided slice too), it must write the caller's memory, and the
    # caller's array must stay alive and whole after many calls.
    from numba import njit

    from zgtool.jit import step_kernel

    @step_kernel
    def scale_in_place(v, k):
        for i in range(v.shape[0]):
            for j in range(v.shape[1]):
                v[i, j] *= k
        return v.shape[0] * 1000 + v.strides[1]

    @njit
    def caller(a, k, times):
        out = 0
        for _ in range(times):
            out = scale_in_place(a[:, ::2], k)
        return out

    a = np.arange(12.0).reshape(3, 4)
    assert caller(a, 2.0, 1) == 3 * 1000 + 16
    np.testing.assert_array_equal(a, [[0, 1, 4, 3], [8, 5, 12, 7], [16, 9, 20, 11]])
    assert caller(a, 1.0, 100_000) == 3016
    np.testing.assert_array_equal(a, [[0, 1, 4, 3], [8, 5, 12, 7], [16, 9, 20, 11]])
