"""One servo model: the streaming forms (the fault detector's onboard model, the simulator's servo
chain and plant) agree with the batch form (``simulate_servo``) on random commands."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from zgtool.dynamics.model import FIXED_PITCH_MOTOR_TAU_S, actuator_params, build_model
from zgtool.dynamics.plant import N_INPUT, rk4_steps
from zgtool.models.servo import backlash, simulate_servo
from zgtool.safety.fault_detector import ServoModel
from zgtool.sim.actuators import ServoChain
from zgtool.sim.simulator import initial_state

WIDTHS_US = (0.0, 0.5, 5.0, 37.0)   # no play, under one command step, the seed's 5 us, wide
NEUTRAL_US = 1500.0


def _commands(rng, n):
    """A random walk (many small reversals, inside and across the band) with rare large steps."""
    walk = np.cumsum(rng.normal(0.0, 3.0, n))
    jumps = np.cumsum(np.where(rng.random(n) < 0.01, rng.normal(0.0, 100.0, n), 0.0))
    u = NEUTRAL_US + walk + jumps
    u[0] = NEUTRAL_US
    return u


@pytest.mark.parametrize("width_us", WIDTHS_US)
def test_fault_detector_model_fed_sample_by_sample_is_simulate_servo(rng, width_us):
    # Uneven steps, a time constant between 0.01 and 0.2 s and a start off the command.
    n = 3000
    t = np.cumsum(rng.uniform(0.002, 0.006, n))
    u = _commands(rng, n)
    tau = rng.uniform(0.01, 0.2)
    x0 = NEUTRAL_US + rng.normal(0.0, 10.0)
    batch = simulate_servo(t, u, tau, width_us, initial_position_us=x0)
    model = ServoModel(tau, width_us, [x0])
    model.reset([x0], [u[0]])
    stream = [x0] + [model.step([u[k - 1]], t[k] - t[k - 1])[0] for k in range(1, n)]
    # Both run the same IEEE-754 operations; only exp may differ by an ulp between the compiled
    # and Python maths libraries. An error d per step decays by (1 - c) per step, c = 1 - e^(-dt/tau)
    # >= 0.01 here, so it stays under d / c, d <= ulp(2000 us) + 1000 us * ulp(c) ~ 5e-13 us:
    # 5e-11 us. 1e-10 us is that bound, far below any read-back noise (0.3 us).
    assert np.max(np.abs(np.asarray(stream) - batch)) < 1e-10


@pytest.mark.parametrize("width_us", WIDTHS_US)
@pytest.mark.parametrize("delay_steps", (0, 3))
def test_servo_chain_and_plant_fed_sample_by_sample_are_simulate_servo(rng, reference_vehicle, width_us,
                                                                      delay_steps):
    dt = 1.0 / reference_vehicle.imu.rate_hz
    tau = 0.075
    model = build_model(reference_vehicle)
    model = dataclasses.replace(model, effects=dataclasses.replace(
        model.effects, servo_time_constant_s=tau, servo_deadband_us=width_us, actuator_delay_s=delay_steps * dt))
    n = 500
    cmd = np.column_stack([_commands(rng, n) for _ in range(4)])
    chain = ServoChain(reference_vehicle, model, dt, initial_us=[NEUTRAL_US] * 4)
    # the plant with its rotors unpowered (thrust scale 0): only the actuator states matter here
    x = np.array(initial_state(reference_vehicle))
    pv, tt, qt = model.plant.packed
    targets, positions = np.empty((n, 4)), np.empty((n + 1, 4))
    positions[0] = x[13:17]
    for k in range(n):
        targets[k], inv_tau, _ = chain.inputs(k * dt, cmd[k].tolist())
        u = np.zeros(N_INPUT)
        u[0:4], u[4:8] = targets[k], inv_tau
        rk4_steps(x, u, pv, tt, qt, dt, 1)
        positions[k + 1] = x[13:17]
    t = np.arange(n + 1) * dt
    z = dt / tau
    # RK4 on x' = (v - x)/tau closes 1 - (1 - z + z^2/2 - z^3/6 + z^4/24) of the gap per step,
    # the exact hold 1 - e^(-z): they differ by at most z^5/120 of the gap (alternating series),
    # an error the lag then forgets at c = 1 - e^(-z) per step.
    c = 1.0 - math.exp(-z)
    for i in range(4):
        # the delayed commands start at rest at the neutral, as the chain's queue does
        held = np.concatenate([np.full(delay_steps, NEUTRAL_US), cmd[:, i]])[:n]
        # the same play_step on the same floats, compiled or not: bit-equal
        assert np.array_equal(targets[:, i], backlash(held, width_us, NEUTRAL_US))
        batch = simulate_servo(t, np.append(cmd[:, i], cmd[-1, i]), tau, width_us, delay_s=delay_steps * dt,
                               initial_position_us=NEUTRAL_US)
        gap = np.ptp(cmd[:, i]) + width_us
        # (+ 1e-9 us for the rounding of ~500 steps of two different sums at 2000 us, ulp 2e-13)
        assert np.max(np.abs(positions[:, i] - batch)) <= gap * z ** 5 / 120.0 / c + 1e-9


def test_actuator_params_plant_flies_effects_flight_computer_assumes_the_vehicle_file(reference_vehicle):
    servo = reference_vehicle.servo
    model = build_model(reference_vehicle)
    overridden = dataclasses.replace(model, effects=dataclasses.replace(
        model.effects, servo_time_constant_s=0.2, servo_deadband_us=11.0, actuator_delay_s=0.01))
    assert dataclasses.astuple(actuator_params(reference_vehicle, overridden)) == (0.2, 11.0, 0.01)
    assert dataclasses.astuple(actuator_params(reference_vehicle, overridden, assumed=True)) == (
        servo.time_constant_s, servo.deadband_us, 0.0)
    # without effects the plant flies the vehicle file's servo too
    assert actuator_params(reference_vehicle, model) == actuator_params(reference_vehicle, model, assumed=True)
    # fixed pitch: the motor's lag, no play, for both; the delay is still the plant's
    fixed = dataclasses.replace(overridden, fixed_pitch=True)
    assert dataclasses.astuple(actuator_params(reference_vehicle, fixed)) == (FIXED_PITCH_MOTOR_TAU_S, 0.0, 0.01)
    assert dataclasses.astuple(actuator_params(reference_vehicle, fixed, assumed=True)) == (
        FIXED_PITCH_MOTOR_TAU_S, 0.0, 0.0)
