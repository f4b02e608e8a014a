"""Linearization of the simulator's own code about an operating point (no second model).

The loop gain from a commanded body torque (N m) to the torque the plant makes goes through the
flight computer's mixer (`zgtool.control.mixer.mix`), its static thrust inversion
(`zgtool.flight.inversion.ThrustInverter.position`) and the plant's rotor loads
(`zgtool.dynamics.plant.forces_moments`). All three are evaluated here as they are and
differentiated by central finite differences about the servo positions of the operating point:
hover (each rotor at `thrust_curve.curve.command_us(weight / 4)`) or the microgravity coast
(collective near 0 N). The servo lag, the computation delay and the filters are linear already
and are modelled in `zgtool.tuning.loops`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from zgtool.constants import G0
from zgtool.dynamics.plant import air_density, forces_moments
from zgtool.flight.inversion import ThrustInverter
from zgtool.flight.flight_computer import rotor_positions
from zgtool.dynamics.model import build_model

#: Finite-difference steps: torque (N m) and specific force (m/s^2). The plant's thrust table is
#: linear between grid points 0.5 us apart; steps of this size move the servos by a few us, so
#: the central difference spans several cells and measures the curve's slope, not one cell's.
TORQUE_STEP_NM = 0.2
ACCEL_STEP_MPS2 = 0.2


@dataclass(frozen=True)
class OperatingPoint:
    """Loop gains of the actuator chain about one operating point (dimensionless: 1 = the
    flight computer's inversion matches the plant)."""

    name: str
    altitude_m: float
    thrust_per_rotor_n: float
    servo_us: float
    roll_gain: float        # torque made / torque commanded, body x
    pitch_gain: float
    yaw_gain: float         # 0 where the flight computer leaves yaw uncontrolled
    yaw_effectiveness_m: float   # dQ/dT of the reaction torque at this collective
    vertical_gain: float    # -(body-z specific force change) / (commanded thrust per unit mass)

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def _servo_positions(inverter, model, vehicle, ratio, torque, per_rotor_n, mode="hold"):
    """Flight computer path (zgtool.flight.flight_computer.rotor_positions) in ``mode``: torque (N m)
    and collective per rotor (N) -> servo positions (us)."""
    return rotor_positions(vehicle, model, inverter, per_rotor_n, torque, ratio, mode)[0]


def _loads(model, altitude_m, servo_us):
    x = [0.0, 0.0, -altitude_m, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, *servo_us, 0.0]
    u = (*servo_us, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0)
    force, moment, _, _, _ = forces_moments(0.0, x, u, model.plant)
    return force, moment


def linearize(vehicle, name: str, thrust_per_rotor_n: float, altitude_m: float, model=None,
              inverter=None, mode: str = "hold") -> OperatingPoint:
    """Finite-difference loop gains of mixer -> inversion -> rotor loads at one collective."""
    model = model if model is not None else build_model(vehicle)
    inverter = inverter if inverter is not None else ThrustInverter(vehicle, model)
    ratio = air_density(altitude_m) / vehicle.thrust_curve.stand_air_density_kg_m3
    per_rotor = thrust_per_rotor_n * ratio
    mass = vehicle.airframe.mass_kg

    def response(torque, accel):
        pos = _servo_positions(inverter, model, vehicle, ratio, torque, per_rotor + mass * accel / 4.0, mode)
        return _loads(model, altitude_m, pos)

    gains = []
    for axis in range(3):
        plus = [0.0, 0.0, 0.0]
        minus = [0.0, 0.0, 0.0]
        plus[axis], minus[axis] = TORQUE_STEP_NM, -TORQUE_STEP_NM
        dm = response(plus, 0.0)[1][axis] - response(minus, 0.0)[1][axis]
        gains.append(dm / (2.0 * TORQUE_STEP_NM))
    dfz = response([0.0] * 3, ACCEL_STEP_MPS2)[0][2] - response([0.0] * 3, -ACCEL_STEP_MPS2)[0][2]
    servo = inverter.position(thrust_per_rotor_n)
    return OperatingPoint(name=name, altitude_m=altitude_m, thrust_per_rotor_n=thrust_per_rotor_n,
                          servo_us=servo, roll_gain=gains[0], pitch_gain=gains[1], yaw_gain=gains[2],
                          yaw_effectiveness_m=inverter.yaw_effectiveness(thrust_per_rotor_n),
                          vertical_gain=-dfz / (2.0 * ACCEL_STEP_MPS2 * mass))


def operating_points(vehicle, model=None) -> tuple[OperatingPoint, OperatingPoint]:
    """Hover at the park altitude (weight / 4 per rotor) and the coast near the apex (0 N)."""
    model = model if model is not None else build_model(vehicle)
    inverter = ThrustInverter(vehicle, model)
    weight = vehicle.airframe.mass_kg * G0
    hover = linearize(vehicle, "hover", weight / 4.0, vehicle.mission.park_altitude_m, model, inverter)
    coast = linearize(vehicle, "coast", 0.0, vehicle.mission.apex_m, model, inverter, mode="microgravity")
    if not (math.isfinite(hover.roll_gain) and hover.roll_gain > 0 and hover.pitch_gain > 0 and hover.yaw_gain > 0):
        from zgtool.errors import ZgtoolError
        raise ZgtoolError(f"vehicle: torque loop gains at hover are not positive "
                          f"(roll {hover.roll_gain:.3g}, pitch {hover.pitch_gain:.3g}, yaw {hover.yaw_gain:.3g}): "
                          "check [rotor] spin and the thrust curve's slope")
    return hover, coast
