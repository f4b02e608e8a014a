"""Physical effects beyond the base model (SPEC section 5 names), each one term with one or two
parameters. A vehicle file switches them on in ``[effects.NAME]``; the simulator's plant reads
them through ``EffectParams``; ``zgtool diagnose`` fits them.

Formulas and sources:
- rotor_inflow: blade-element momentum theory at constant rotor speed and pitch: thrust falls
  linearly with the axial climb speed V_c through the disk, dT/dV_c = -(sigma a / 4) rho A Omega R
  (times an induced-velocity relief factor), and rises in descent (Leishman, Principles of
  Helicopter Aerodynamics, 2nd ed., sec. 3.3, eqs. 3.52-3.60). In descent near the hover induced
  velocity the vortex-ring state costs thrust; modelled as an empirical Gaussian dip centred at
  V_d = v_h with width v_h/2 (shape after Johnson, "Model for vortex ring state influence on
  rotorcraft flight dynamics", NASA TP-2005-213477, fig. 5).
- ground_effect: Cheeseman & Bennett (ARC R&M 3021, 1955): T_IGE/T_OGE = 1 / (1 - k (R/4z)^2).
- body_drag: the axial drag coefficient and the lateral drag area, each scaled by its own factor
  (SPEC 5: either may be wrong alone).
- rotor_speed_droop: the governor cannot hold speed as the battery sags; speed falls linearly with
  the energy drawn, Omega/Omega_0 = 1 - c E; thrust and torque scale with (Omega/Omega_0)^2
  (blade-element theory, T ~ rho A (Omega R)^2 C_T; Leishman eq. 2.7).
- servo_lag, servo_deadband, actuator_delay: the true actuator differs from the vehicle file.
- accel_bias: a constant offset of the accelerometer (sensor only: does not act on the body).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

from zgtool.errors import ZgtoolError

#: effect name -> {parameter name: (default when the effect is named without it, unit, description)}
EFFECT_PARAMETERS: dict[str, dict[str, tuple[float, str, str]]] = {
    "rotor_inflow": {
        "climb_slope_n_per_mps": (3.0, "N/(m/s)", "thrust lost per rotor per m/s of climb through the disk"),
        "vortex_ring_loss": (0.0, "1", "fraction of thrust lost at the vortex-ring peak (descent at v_h)"),
    },
    "ground_effect": {"strength": (1.0, "1", "k in 1/(1 - k (R/4z)^2); 1 is Cheeseman-Bennett")},
    "body_drag": {
        "drag_coefficient_factor": (1.0, "1", "true axial drag coefficient C_d over the vehicle file's"),
        "lateral_drag_factor": (1.0, "1", "true lateral drag area over the vehicle file's"),
    },
    "rotor_speed_droop": {"fraction_per_kj": (0.0, "1/kJ", "relative rotor-speed loss per kJ drawn")},
    "servo_lag": {"time_constant_s": (0.075, "s", "true servo time constant")},
    "servo_deadband": {"deadband_us": (5.0, "us", "true servo backlash width")},
    "actuator_delay": {"delay_s": (0.0, "s", "pure delay between command and servo")},
    "accel_bias": {
        "bias_x_mps2": (0.0, "m/s^2", "accelerometer offset, body x"),
        "bias_y_mps2": (0.0, "m/s^2", "accelerometer offset, body y"),
        "bias_z_mps2": (0.0, "m/s^2", "accelerometer offset, body z"),
    },
}


@dataclass(frozen=True)
class EffectParams:
    """Flat, float-only view of the effects the plant and sensors need (absent: neutral)."""

    inflow_slope_n_per_mps: float = 0.0
    vortex_ring_loss: float = 0.0
    ground_effect_strength: float = 0.0
    drag_factor: float = 1.0
    lateral_drag_factor: float = 1.0
    droop_per_j: float = 0.0
    servo_time_constant_s: float | None = None
    servo_deadband_us: float | None = None
    actuator_delay_s: float = 0.0
    accel_bias_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)


def effect_value(effects: Mapping[str, Mapping[str, float]], name: str, param: str) -> float:
    given = effects[name]
    return float(given.get(param, EFFECT_PARAMETERS[name][param][0]))


def effect_params(effects: Mapping[str, Mapping[str, float]]) -> EffectParams:
    """Validate the vehicle's ``[effects]`` and flatten them for the plant."""
    for name, given in effects.items():
        if name not in EFFECT_PARAMETERS:
            raise ZgtoolError(f"[effects.{name}]: unknown effect")
        for key in given:
            if key not in EFFECT_PARAMETERS[name]:
                known = ", ".join(EFFECT_PARAMETERS[name])
                raise ZgtoolError(f"[effects.{name}] {key}: unknown parameter; known: {known}")
    kw = {}
    if "rotor_inflow" in effects:
        kw["inflow_slope_n_per_mps"] = effect_value(effects, "rotor_inflow", "climb_slope_n_per_mps")
        kw["vortex_ring_loss"] = effect_value(effects, "rotor_inflow", "vortex_ring_loss")
    if "ground_effect" in effects:
        kw["ground_effect_strength"] = effect_value(effects, "ground_effect", "strength")
    if "body_drag" in effects:
        kw["drag_factor"] = effect_value(effects, "body_drag", "drag_coefficient_factor")
        kw["lateral_drag_factor"] = effect_value(effects, "body_drag", "lateral_drag_factor")
    if "rotor_speed_droop" in effects:
        kw["droop_per_j"] = effect_value(effects, "rotor_speed_droop", "fraction_per_kj") / 1000.0
    if "servo_lag" in effects:
        kw["servo_time_constant_s"] = effect_value(effects, "servo_lag", "time_constant_s")
    if "servo_deadband" in effects:
        kw["servo_deadband_us"] = effect_value(effects, "servo_deadband", "deadband_us")
    if "actuator_delay" in effects:
        kw["actuator_delay_s"] = effect_value(effects, "actuator_delay", "delay_s")
    if "accel_bias" in effects:
        kw["accel_bias_mps2"] = tuple(effect_value(effects, "accel_bias", f"bias_{a}_mps2") for a in "xyz")
    out = EffectParams(**kw)
    if out.drag_factor < 0 or out.lateral_drag_factor < 0 or out.droop_per_j < 0 or out.actuator_delay_s < 0:
        raise ZgtoolError("[effects]: drag factor, droop and delay must be >= 0")
    if out.servo_time_constant_s is not None and out.servo_time_constant_s <= 0:
        raise ZgtoolError("[effects.servo_lag] time_constant_s: must be > 0")
    return out
