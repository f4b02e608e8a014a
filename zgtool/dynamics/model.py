"""Build the plant's float parameters from a Vehicle, once per simulation, and the one rule for
which actuator lag, backlash and delay the plant flies and which the flight computer assumes."""

from __future__ import annotations

import math
from dataclasses import dataclass

from zgtool.constants import G0, ISA_RHO0_KG_M3
from zgtool.dynamics.effects import EffectParams, effect_params
from zgtool.dynamics.plant import PlantParams
from zgtool.vehicle.params import Vehicle

#: Fixed-pitch variant: motor time constant of a large brushless motor and propeller (s).
#: Typical figures for 15-30 inch props are 0.05-0.2 s (e.g. Bangura, Lim, Kim & Mahony,
#: "Aerodynamic power control for multirotor aerial vehicles", ICRA 2017, sec. V).
FIXED_PITCH_MOTOR_TAU_S = 0.12
#: Servo position read-back noise (us, 1 sigma): the reference bench sweeps' noise level.
SERVO_READBACK_SIGMA_US = 0.3


@dataclass(frozen=True)
class VehicleModel:
    """Everything the simulator derives from the vehicle: plant floats, effects, curve tables."""

    plant: PlantParams
    effects: EffectParams
    thrust_min_n: float            # per rotor, stand density, over the invertible range
    thrust_max_n: float
    command_lo_us: float
    command_hi_us: float
    fixed_pitch: bool
    max_rotor_speed_radps: float   # fixed pitch only


def build_model(vehicle: Vehicle, fixed_pitch: bool = False, table_points: int = 1601) -> VehicleModel:
    curve = vehicle.thrust_curve.curve
    af, rotor = vehicle.airframe, vehicle.rotor
    lo, hi = curve.invertible_range_us
    cmd_lo, cmd_hi = vehicle.servo.command_range_us
    lo, hi = max(lo, cmd_lo), min(hi, cmd_hi)
    cmd, thrust, torque = curve.table(table_points)
    t_max = float(curve.thrust_n(hi))
    t_min = float(curve.thrust_n(lo))
    eff = effect_params(vehicle.effects)
    mass = af.mass_kg
    hover_per_rotor = mass * G0 / 4.0
    # Hover induced velocity v_h = sqrt(T / (2 rho A)) (momentum theory; Leishman eq. 2.14).
    v_h = math.sqrt(hover_per_rotor / (2.0 * ISA_RHO0_KG_M3 * rotor.disk_area_m2))
    w_max = rotor.speed_radps
    # Fixed pitch: same maximum thrust and torque at the rotor's nominal speed, T = kT w^2.
    kt = t_max / (w_max * w_max)
    kq = float(curve.torque_nm(hi)) / (w_max * w_max)
    # Ground: 1 cm static sag under the full weight, critically damped (a stiff, quiet contact).
    k_ground = mass * G0 / 0.01
    c_ground = 2.0 * math.sqrt(k_ground * mass)
    plant = PlantParams(
        mass_kg=mass, ixx=af.inertia_kg_m2[0], iyy=af.inertia_kg_m2[1], izz=af.inertia_kg_m2[2],
        arm_x_m=af.arm_x_m, arm_y_m=af.arm_y_m, drag_area_z_m2=af.planform_area_m2,
        lateral_cda_m2=af.lateral_drag_area_m2, drag_factor=eff.drag_factor,
        lateral_drag_factor=eff.lateral_drag_factor,
        spin=tuple(float(s) for s in rotor.spin),
        stand_density=vehicle.thrust_curve.stand_air_density_kg_m3, rotor_radius_m=rotor.diameter_m / 2.0,
        table_lo_us=float(cmd[0]), table_step_us=float(cmd[1] - cmd[0]),
        thrust_table=curve.memo(("thrust_tuple", table_points), lambda: tuple(thrust.tolist())),
        torque_table=curve.memo(("torque_tuple", table_points), lambda: tuple(torque.tolist())),
        rotor_speed_radps=w_max, fixed_pitch=fixed_pitch, kt_n_per_radps2=kt, kq_nm_per_radps2=kq,
        inflow_slope_n_per_mps=eff.inflow_slope_n_per_mps, vortex_ring_loss=eff.vortex_ring_loss,
        hover_induced_mps=v_h, ground_effect_strength=eff.ground_effect_strength,
        droop_per_j=eff.droop_per_j, ground_k_n_per_m=k_ground, ground_c_n_s_per_m=c_ground,
    )
    return VehicleModel(plant=plant, effects=eff, thrust_min_n=0.0 if fixed_pitch else t_min,
                        thrust_max_n=t_max, command_lo_us=lo, command_hi_us=hi, fixed_pitch=fixed_pitch,
                        max_rotor_speed_radps=w_max)


@dataclass(frozen=True)
class ActuatorParams:
    """One actuator's first-order lag, backlash (play) width and pure delay, alike on all rotors."""

    time_constant_s: float
    deadband_us: float
    delay_s: float


def actuator_params(vehicle: Vehicle, model: VehicleModel, *, assumed: bool = False) -> ActuatorParams:
    """The actuator the plant flies, or with ``assumed`` the one the flight computer models.

    Fixed pitch: the motor's lag ``FIXED_PITCH_MOTOR_TAU_S``, no backlash. Variable pitch: the
    vehicle file's ``[servo]`` time constant and deadband. The plant's are overridden by
    ``[effects.servo_lag]`` and ``[effects.servo_deadband]`` and delayed by
    ``[effects.actuator_delay]`` (any variant); the flight computer reads the vehicle file only
    (effects are what it does not know), so it assumes no delay.
    """
    eff = model.effects
    delay_s = 0.0 if assumed else eff.actuator_delay_s
    if model.fixed_pitch:
        return ActuatorParams(FIXED_PITCH_MOTOR_TAU_S, 0.0, delay_s)
    tau_s, width_us = vehicle.servo.time_constant_s, vehicle.servo.deadband_us
    if not assumed and eff.servo_time_constant_s is not None:
        tau_s = eff.servo_time_constant_s
    if not assumed and eff.servo_deadband_us is not None:
        width_us = eff.servo_deadband_us
    return ActuatorParams(tau_s, width_us, delay_s)
