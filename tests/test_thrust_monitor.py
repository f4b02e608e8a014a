"""Rotor thrust monitor: no flag on a healthy vehicle that tumbles or pushes down, the lossy rotor
named whichever way it pushes."""

from __future__ import annotations

import math

import pytest

from zgtool.dynamics.model import build_model
from zgtool.dynamics.plant import ROTOR_SIGNS, air_density, curve_lookup
from zgtool.safety.thrust_monitor import ThrustMonitor

DT = 0.004


def _feed(vehicle, servo_us, gyro_fn, loss_rotor=None, ticks=200):
    """Feed the monitor ticks of a vehicle at 60 m, servos held, accelerometer and gyro the
    plant's: torque-free tumbling (gyro_fn), or a rotor giving half its thrust. Returns (the rotor
    flagged or None, the monitor)."""
    model = build_model(vehicle)
    mon = ThrustMonitor(vehicle, model, DT)
    ratio = air_density(60.0) / vehicle.thrust_curve.stand_air_density_kg_m3
    thrusts = [curve_lookup(model.plant, s)[0] * ratio for s in servo_us]
    if loss_rotor is not None:
        thrusts[loss_rotor - 1] *= 0.5
    af = vehicle.airframe
    accel_z = -sum(thrusts) / af.mass_kg
    flagged = None
    for k in range(ticks):
        out = mon.step(ratio, servo_us, accel_z, gyro_fn(k * DT, thrusts), 0.0)
        flagged = flagged or out
    return flagged, mon


def test_a_tumbling_healthy_vehicle_is_not_flagged(reference_vehicle):
    # Torque-free rotation about no principal axis (servos at hover, equal thrusts: no torque):
    # Euler's equations make p and q vary at (Iyy - Izz) q r / Ixx ~ 17 rad/s^2 at these rates;
    # without the gyroscopic term that reads as ~5 N m of torque residual (3x the threshold) on
    # no rotor, which a force residual (a drag error) then turns into a flag. What is left is the
    # backward difference's half-tick offset against the term taken at the tick (~1 % of it).
    ix, iy, iz = reference_vehicle.airframe.inertia_kg_m2
    hover = reference_vehicle.weight_n / 4.0
    servo = [float(reference_vehicle.thrust_curve.curve.command_us(hover))] * 4
    state = [5.0, -4.0, 6.0]

    def f(w):
        p, q, r = w
        return [(iy - iz) * q * r / ix, (iz - ix) * r * p / iy, (ix - iy) * p * q / iz]

    def gyro(t, thrusts):
        w = state
        k1 = f(w)
        k2 = f([w[i] + 0.5 * DT * k1[i] for i in range(3)])
        k3 = f([w[i] + 0.5 * DT * k2[i] for i in range(3)])
        k4 = f([w[i] + DT * k3[i] for i in range(3)])
        state[:] = [w[i] + DT / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) for i in range(3)]
        return tuple(w)

    flagged, mon = _feed(reference_vehicle, servo, gyro)
    assert flagged is None
    gyroscopic = math.hypot((iy - iz) * state[1] * state[2], (iz - ix) * state[2] * state[0])
    assert gyroscopic > 2.0 * mon.torque_threshold
    assert math.hypot(mon.residual[0], mon.residual[1]) < 0.1 * mon.torque_threshold


@pytest.mark.parametrize("command_us", [1700.0, 1350.0])
@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
def test_the_lossy_rotor_is_named_whichever_way_it_pushes(reference_vehicle, rotor, command_us):
    # Half the thrust lost on one rotor, servos held (the attitude is left to drift: the gyro
    # integrates the torque the loss leaves). At 1350 us every rotor pushes down (negative pitch):
    # the deficit has the other sign, and so does the torque pattern.
    ix, iy, _ = reference_vehicle.airframe.inertia_kg_m2
    af = reference_vehicle.airframe
    rates = [0.0, 0.0, 0.0]

    def gyro(t, thrusts):
        mx = sum(-ROTOR_SIGNS[i][1] * af.arm_y_m * thrusts[i] for i in range(4))
        my = sum(ROTOR_SIGNS[i][0] * af.arm_x_m * thrusts[i] for i in range(4))
        rates[0] += mx / ix * DT
        rates[1] += my / iy * DT
        return tuple(rates)

    assert _feed(reference_vehicle, [command_us] * 4, gyro, loss_rotor=rotor)[0] == rotor
