"""Check of the linear design against the nonlinear plant: a small roll step at hover.

The harness integrates the plant with the simulator's compiled RK4 step
(`zgtool.dynamics.plant.rk4_steps`) at the controller period with the simulator's own `AttitudeController`, the mixer, the
static thrust inversion and the servo lag compensator, and one sample of computation delay,
as in the linear model. Left out on purpose: the servo backlash and the whole-microsecond
rounding (both are not part of the linearization; at a 0.02 rad step they are as large as the
servo motion itself and would measure them, not the loop)."""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from zgtool.constants import G0
from zgtool.dynamics.plant import air_density, rk4_steps
from zgtool.dynamics.quaternion import normalize, to_euler
from zgtool.flight.inversion import ServoCompensator, ThrustInverter
from zgtool.dynamics.model import build_model
from zgtool.tuning.linearize import _servo_positions


PRE_SAMPLES = 25


@dataclass(frozen=True)
class StepComparison:
    step_rad: float
    rise_time_s: float           # nonlinear plant, 10-90 %
    overshoot_pct: float
    linear_rise_time_s: float
    linear_overshoot_pct: float

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def _controller(gains, dt, model, inverter, vehicle):
    from zgtool.flight.controller import AttitudeController
    from zgtool.flight.flight_computer import torque_limits

    return AttitudeController(gains, dt, torque_limits(vehicle, model, inverter))


def simulate_roll_step(vehicle, gains, step_rad: float = 0.02, duration_s: float = 3.0, model=None):
    """Time (s) and roll angle (rad) after a roll setpoint step at t = 0, from trimmed hover."""
    model = model if model is not None else build_model(vehicle)
    inverter = ThrustInverter(vehicle, model)
    dt = 1.0 / vehicle.imu.rate_hz
    attitude = _controller(gains, dt, model, inverter, vehicle)
    comp = ServoCompensator(vehicle.servo.time_constant_s, 0.0, dt, vehicle.servo.neutral_us, gains.servo_lead_hz)
    alt = vehicle.mission.park_altitude_m
    ratio = air_density(alt) / model.plant.stand_density
    per_rotor = vehicle.airframe.mass_kg * G0 / 4.0
    hover = _servo_positions(inverter, model, vehicle, ratio, (0.0, 0.0, 0.0), per_rotor)
    x = np.array([0.0, 0.0, -alt, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, *hover, 0.0])
    pv, tt, qt = model.plant.packed
    targets = list(hover)
    inv_tau = 1.0 / vehicle.servo.time_constant_s
    n = int(round(duration_s / dt))
    # PRE_SAMPLES at the trim with a zero setpoint first, so the PIDs' memories (previous error,
    # filters) hold the trim when the step comes, as in flight
    t_out, roll_out = np.empty(n), np.empty(n)
    for j in range(n + PRE_SAMPLES):
        k = j - PRE_SAMPLES
        rpy = to_euler(*x[6:10])
        if k >= 0:
            t_out[k], roll_out[k] = k * dt, rpy[0]
        sp = (step_rad if k >= 0 else 0.0, 0.0, 0.0)
        torque = attitude.step(sp, rpy, x[10:13].tolist())
        u = (*targets, inv_tau, inv_tau, inv_tau, inv_tau, 1.0, 1.0, 1.0, 1.0,
             vehicle.airframe.drag_coefficient, 0.0, 0.0, 0.0)
        rk4_steps(x, np.array(u), pv, tt, qt, dt, 1)    # the simulator's compiled RK4 step
        x[6:10] = normalize(*x[6:10].tolist())
        # the command computed from this sample acts from the next one on (computation delay)
        targets = comp.step(_servo_positions(inverter, model, vehicle, ratio, torque, per_rotor))
    return t_out, roll_out


def compare_roll_step(vehicle, result, step_rad: float = 0.02, duration_s: float = 3.0) -> StepComparison:
    """Nonlinear roll step against the linear closed angle loop of a `tune` result."""
    t, roll = simulate_roll_step(vehicle, result.gains, step_rad, duration_s)
    nl = control.step_info(roll / step_rad, t, SettlingTimeThreshold=0.02)
    lin = control.step_info(control.step_response(result.linear["roll.angle"][1], t).outputs, t)
    return StepComparison(step_rad=step_rad, rise_time_s=float(nl["RiseTime"]), overshoot_pct=float(nl["Overshoot"]),
                          linear_rise_time_s=float(lin["RiseTime"]), linear_overshoot_pct=float(lin["Overshoot"]))
