"""The vehicle: parameters (frozen dataclasses), TOML loading, derived figures."""

from zgtool.vehicle.load import KNOWN_EFFECTS, load_vehicle, reference_vehicle_path
from zgtool.vehicle.params import (Airframe, Geofence, Imu, Mission, PayloadAccelerometer, Rotor, Servo,
                                   ThrustCurveSpec, Vehicle)

__all__ = ["Airframe", "Geofence", "Imu", "KNOWN_EFFECTS", "Mission", "PayloadAccelerometer", "Rotor", "Servo", "ThrustCurveSpec",
           "Vehicle", "load_vehicle", "reference_vehicle_path"]
