"""Labelled flights (the foreign-flight folder's ``labels.json``: one hidden effect per flight,
its value and extras) translated into diagnose's parameters, so a label can be checked against
what diagnose fits (its benchmark and its tests read the same translation)."""

from __future__ import annotations

#: The reference servo's time constant (s): servo_lag labels are factors on it.
REFERENCE_SERVO_TAU_S = 0.075
#: Label effects whose value is the parameter as it is, by parameter name.
_AS_GIVEN = {"body_drag": "drag_coefficient_factor", "servo_deadband": "deadband_us", "actuator_delay": "delay_s"}


def label_parameters(label: dict) -> dict[str, float]:
    """The true parameter values a label states, in diagnose's parameters: factors on the
    vehicle file's values (drag: the axial C_d; servo lag: the reference servo's 0.075 s), widths
    and delays as given, the accelerometer bias per axis, and the rotor-speed droop as a fraction
    lost per ``energy_ref_j`` (fraction_per_kj = value / (energy_ref_j / 1000)). Effects whose
    label carries no value in diagnose's terms (ground effect, inflow, none) give {}."""
    effect, value = label["effect"], float(label["value"])
    if effect == "accel_bias":
        return {f"bias_{a}_mps2": b for a, b in zip("xyz", label["extra"]["bias"])}
    if effect == "rotor_speed_droop":
        return {"fraction_per_kj": value / (label["extra"]["energy_ref_j"] / 1000.0)}
    if effect == "servo_lag":
        return {"time_constant_s": REFERENCE_SERVO_TAU_S * value}
    return {_AS_GIVEN[effect]: value} if effect in _AS_GIVEN else {}
