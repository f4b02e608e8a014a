"""Figures derived from the vehicle parameters (what ``zgtool vehicle`` prints)."""

from __future__ import annotations

import dataclasses

from zgtool.atmosphere import density_ratio, isa_density
from zgtool.constants import G0
from zgtool.vehicle.params import Vehicle


def derived_figures(vehicle: Vehicle) -> dict:
    curve = vehicle.thrust_curve.curve
    ratio = density_ratio(vehicle.thrust_curve.stand_air_density_kg_m3, vehicle.mission.launch_altitude_m)
    hover_per_rotor = vehicle.weight_n / 4.0
    lo, hi = curve.invertible_range_us
    t_max = float(curve.thrust_n(hi)) * ratio
    t_min = float(curve.thrust_n(lo)) * ratio
    hover_cmd = float(curve.command_us(hover_per_rotor / ratio))
    return {
        "weight_n": vehicle.weight_n,
        "hover_thrust_per_rotor_n": hover_per_rotor,
        "max_thrust_per_rotor_n": t_max,
        "min_thrust_per_rotor_n": t_min,
        "static_thrust_to_weight": 4.0 * t_max / vehicle.weight_n,
        "hover_servo_command_us": hover_cmd,
        "invertible_range_us": [float(lo), float(hi)],
        "air_density_at_launch_kg_m3": float(isa_density(vehicle.mission.launch_altitude_m)),
        "max_net_acceleration_up_mps2": 4.0 * t_max / vehicle.airframe.mass_kg - G0,
        "apex_m": vehicle.mission.apex_m,
        "vacuum_microgravity_limit_s": 2.0 * ((2.0 * (vehicle.mission.apex_m - vehicle.mission.park_altitude_m)
                                                / G0) ** 0.5),
    }


def vehicle_to_dict(vehicle: Vehicle) -> dict:
    """``vehicle_mapping`` and the vehicle's source (what `zgtool vehicle --json` writes)."""
    return {**vehicle_mapping(vehicle, empty_effects=True), "source": vehicle.source}


def vehicle_mapping(vehicle: Vehicle, empty_effects: bool = False) -> dict:
    """The vehicle in the TOML schema (SPEC 3): sections of keys, paths absolute, ``[effects]``
    nested; ``zgtool.vehicle.load.vehicle_from_mapping`` reads it back (the ULog writer stores it
    as parameters)."""
    out = {}
    for f in dataclasses.fields(vehicle):
        value = getattr(vehicle, f.name)
        if dataclasses.is_dataclass(value):
            out[f.name] = _section_to_dict(value)
        elif f.name == "effects" and (value or empty_effects):
            out["effects"] = {k: dict(v) for k, v in value.items()}
    return out


def _section_to_dict(section) -> dict:
    """The TOML keys of one section (not what was resolved from them, such as the fitted curve)."""
    out = {}
    for f in dataclasses.fields(section):
        v = getattr(section, f.name)
        if v is None or f.metadata.get("resolved"):
            continue
        out[f.name] = list(v) if isinstance(v, tuple) else (v if isinstance(v, int | float | bool) else str(v))
    return out
